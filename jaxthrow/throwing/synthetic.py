"""A synthetic right-handed fastball for the 13-DOF model: exact ground truth for testing the pipeline.

Each DOF is an analytic, infinitely smooth function of time, a constant plus a sum of error-function steps

    q_i(t) = q0_i + sum_k a_ik Phi((t - c_ik) / w_ik),    Phi(x) = (1 + erf(x / sqrt 2)) / 2,

so that every step's velocity is a Gaussian bump of peak ``a / (w sqrt(2 pi))`` at ``t = c``. ``qd`` and
``qdd`` are the exact derivatives (forward-mode AD of ``q(t)``), and ``tau`` the exact generalized forces by
inverse dynamics (:func:`jaxthrow.rnea`), with the ball in the hand for ``t < 0`` and released for ``t >= 0``
(:func:`jaxthrow.models.release_ball`). Time is 0 at ball release.

The throw (``profile="fastball"``, seed 0, default model): trunk forward ~1.6 m/s at release; trunk rotation
(``trunk_LR``) peaks first, ~980 deg/s at -39 ms; maximum external rotation ~170 deg (``shoulder_IE`` ~ -170
deg) at -22 ms; elbow extension ~2400 deg/s at -18 ms; shoulder internal rotation ~5400 deg/s at +3 ms; the
hand (MP) at ~31 m/s (on :func:`lab_model`: ~27 m/s), its peak, at release, and ~16 m/s 20 ms later. On
:func:`lab_model` (the thrower
the demo samples), elbow varus and shoulder internal-rotation moments peak at ~107 N m (-16 ms), and every
generalized force stays within 90 % of the range that the bundled real pitches show (default configuration,
-250..+50 ms); the default model's elbow, a plain hinge without the lab thrower's carrying angle and tilted axes,
carries the same motion with a varus peak of ~190 N m. ``|shoulder_ED| < 30 deg`` and
``|trunk_LM| < 40 deg`` throughout, away from the model's gimbal locks (+-90 deg). Its steps were fitted to
these targets by gradient on the inverse dynamics of the jittered motions of seeds 0 and 1; other seeds move
the peaks and loads by a few per cent (not guaranteed within the real range). ``profile="narrow"``: the first
synthetic pitch, whose narrow steps at release and hard deceleration after it gave kN m torques at the trunk
and shoulder and a hand speed peaking 8 ms before release.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd.dynamics import rnea
from ..rbd.kinematics import marker_positions
from ..rbd.model import Model, Point
from .models import HIRASHIMA_DOFS, HIRASHIMA_MARKERS, hirashima2008, release_ball
from .trial import Gap, Trial

_D = np.pi / 180.0
# Per DOF: the value long before release, and its steps (amplitude, centre s, width s). Angles in deg,
# translations in m; centres relative to release.
_FASTBALL = {
    "trunk_FB": (0.00, [(0.7412, -0.1077, 0.1191), (-0.0073, -0.0191, 0.0357)]),
    "trunk_UD": (1.00, [(-0.0667, -0.1978, 0.0680)]),
    "trunk_RL": (0.00, [(0.0375, -0.1495, 0.0635)]),
    "trunk_PA": (-5.0, [(2.6, -0.0324, 0.0378), (-11.5, 0.0047, 0.0210)]),
    "trunk_LM": (0.0, [(-8.2, -0.0387, 0.0245)]),
    "trunk_LR": (-85.0, [(120.6, -0.0440, 0.0556), (20.5, 0.0004, 0.0597)]),
    "shoulder_FE": (-25.0, [(28.3, -0.0295, 0.0207), (44.6, 0.0236, 0.0239), (-21.9, -0.0206, 0.0116)]),
    "shoulder_ED": (0.0, [(32.3, -0.0750, 0.0200), (-9.4, 0.0227, 0.0197), (-19.7, 0.0187, 0.0218),
                          (-30.2, -0.0218, 0.0251)]),
    "shoulder_IE": (-50.0, [(-116.1, -0.0929, 0.0424), (156.9, 0.0019, 0.0109), (-21.5, 0.0249, 0.0285),
                            (-15.0, -0.0393, 0.0297)]),
    "elbow_EF": (80.0, [(11.6, -0.1182, 0.0247), (-80.3, -0.0184, 0.0132), (27.3, 0.0277, 0.0281),
                        (-11.6, -0.0405, 0.0320)]),
    "elbow_PS": (-10.0, [(94.3, 0.0139, 0.0119), (10.2, 0.0261, 0.0281), (-60.2, -0.0652, 0.0738)]),
    "wrist_FE": (-10.0, [(-38.6, -0.0680, 0.0165), (25.5, 0.0053, 0.0112), (-10.0, 0.0252, 0.0308),
                         (-22.4, -0.0380, 0.0258)]),
    "wrist_UR": (0.0, [(11.1, 0.0091, 0.0170), (4.1, 0.0261, 0.0295), (55.4, -0.0302, 0.0168)]),
}  # fmt: skip
# The first synthetic pitch (``profile="narrow"``): narrow steps at release, the hand decelerating hard after it.
_NARROW = {
    "trunk_FB": (0.0, [(0.52, -0.10, 0.12)]),
    "trunk_UD": (1.00, [(-0.08, -0.20, 0.06)]),
    "trunk_RL": (0.0, [(0.04, -0.15, 0.06)]),
    "trunk_PA": (-5.0, [(38.0, -0.03, 0.035)]),
    "trunk_LM": (0.0, [(-22.0, -0.05, 0.04)]),
    "trunk_LR": (-85.0, [(100.0, -0.055, 0.036)]),
    "shoulder_FE": (-25.0, [(35.0, -0.04, 0.03)]),
    "shoulder_ED": (0.0, [(10.0, -0.10, 0.04), (-5.0, 0.03, 0.02)]),
    "shoulder_IE": (-50.0, [(-122.0, -0.095, 0.025), (160.0, -0.004, 0.0105)]),
    "elbow_EF": (80.0, [(20.0, -0.12, 0.03), (-95.0, -0.007, 0.016)]),
    "elbow_PS": (-10.0, [(50.0, 0.02, 0.015)]),
    "wrist_FE": (-10.0, [(-25.0, -0.08, 0.03), (60.0, 0.001, 0.011)]),
    "wrist_UR": (0.0, [(10.0, 0.01, 0.015)]),
}
PROFILES = {"fastball": _FASTBALL, "narrow": _NARROW}
_PRISMATIC = ("trunk_FB", "trunk_UD", "trunk_RL")
_JITTER = (0.02, 0.001)  # seeded relative jitter of the amplitudes, absolute jitter of the centres (s)


# A right-hander's Driveline-named lab markers (body, offset in that body at q = 0, m) on the default model (trunk:
# T-LOW at the origin, the shoulder centre at (0, -0.19, 0.441); arm abducted along -Y, palm +X, thumb +Z):
# thorax and acromions, the upper arm's lateral marker and epicondyles (on the flexion axis), the forearm's dorsal
# marker and styloids, the hand near the 2nd metacarpal head. Driveline's rules make the virtual markers of them
# (mid(STRN, T10) is 19 cm above T-LOW, mid(CLAV, C7) 3 cm above the shoulders, the rule's shoulder centre 2.7 cm
# from the true one), so a pipeline must calibrate to recover the truth.
LAB_MARKERS = {
    "C7": ("trunk_LR", (-0.08, 0.0, 0.50)),
    "CLAV": ("trunk_LR", (0.07, 0.0, 0.44)),
    "STRN": ("trunk_LR", (0.09, 0.0, 0.20)),
    "T10": ("trunk_LR", (-0.11, 0.0, 0.18)),
    "RSHO": ("trunk_LR", (-0.01, -0.19, 0.48)),
    "LSHO": ("trunk_LR", (-0.01, 0.19, 0.48)),
    "RUPA": ("shoulder_IE", (0.01, -0.16, 0.05)),
    "RELB": ("shoulder_IE", (0.0, -0.30, 0.040)),
    "RMELB": ("shoulder_IE", (0.0, -0.30, -0.042)),
    "RFRM": ("elbow_PS", (-0.035, -0.13, 0.01)),
    "RWRA": ("elbow_PS", (0.0, -0.27, 0.032)),
    "RWRB": ("elbow_PS", (0.0, -0.27, -0.030)),
    "RFIN": ("wrist_UR", (0.01, -0.085, 0.02)),
}


def lab_model(
    model: Model | None = None,
    carrying_angle: float = np.deg2rad(12.0),
    flexion_tilt: float = np.deg2rad(4.0),
    pronation_tilt: float = np.deg2rad(3.0),
) -> Model:
    """A thrower whose arm differs from the 13-DOF model as real arms do, carrying :data:`LAB_MARKERS`.

    ``model`` (default :func:`jaxthrow.models.hirashima2008` with the ``carrying_angle``) gets its elbow's
    flexion axis tilted by ``flexion_tilt`` (rad, about the upper arm's X: not normal to the humerus) and the
    pronation axis by ``pronation_tilt`` (about the forearm's Z), neither of which the model can represent,
    and the lab markers, the epicondyles on the tilted flexion axis.
    """
    model = hirashima2008(carrying_angle=carrying_angle) if model is None else model
    ef, ps = model.dof_index("elbow_EF"), model.dof_index("elbow_PS")
    fa = np.array([0.0, -np.sin(flexion_tilt), np.cos(flexion_tilt)])
    pa = np.array([np.sin(pronation_tilt), np.cos(pronation_tilt), 0.0])
    model = eqx.tree_at(lambda m: m.joint_axis, model, model.joint_axis.at[ef].set(fa).at[ps].set(pa))
    points = []
    for name, (body, offset) in LAB_MARKERS.items():
        o = np.asarray(offset)
        if name in ("RELB", "RMELB"):  # on the flexion axis through the elbow centre
            o = np.asarray(model.joint_position[ef]) + o[0] * np.eye(3)[0] + o[2] * fa
        points.append(Point(name, body, o))
    return model.with_markers(points)


def lab_mapping(path: str | Path) -> Path:
    """Write to ``path`` the bundled Driveline mapping with RFIN's place on the hand given, as this thrower's
    (:data:`LAB_MARKERS`); returns ``path``. The hand carries one marker, so its orientation about the wrist
    follows from where that marker is taken to sit, and no motion tells the two apart: the bundled mapping takes
    RFIN on the hand's long axis (Visual3D's hand points at it), this thrower's sits 22 mm off it (the 2nd
    metacarpal). A lab that knows where its hand marker sits writes it into its mapping the same way
    (docs/architecture.md, *The hand's one marker*)."""
    from .mapping import mappings_dir

    text = (mappings_dir() / "driveline.toml").read_text()
    old = '"{S}FIN" = { segment = "hand" }'
    if old not in text:
        raise ValueError(f"{mappings_dir() / 'driveline.toml'}: no line {old}")
    offset = ", ".join(repr(float(v)) for v in LAB_MARKERS["RFIN"][1])
    path = Path(path)
    path.write_text(text.replace(old, f'"{{S}}FIN" = {{ segment = "hand", offset = [{offset}] }}'))
    return path


class Trajectory(NamedTuple):
    """Coefficients of ``q(t) = q0 + sum_k amplitude[:, k] Phi((t - centre[:, k]) / width[:, k])``:
    ``q0 (nq,)``, and ``amplitude, centre, width (nq, K)`` (SI units: m or rad, s; unused steps have
    amplitude 0)."""

    q0: jnp.ndarray
    amplitude: jnp.ndarray
    centre: jnp.ndarray
    width: jnp.ndarray


def _q(traj: Trajectory, t):
    x = (t - traj.centre) / traj.width
    return traj.q0 + jnp.sum(traj.amplitude * 0.5 * (1.0 + jax.scipy.special.erf(x / jnp.sqrt(2.0))), axis=1)


@jax.jit
def evaluate(traj: Trajectory, t):
    """Exact ``q, qd, qdd`` at the times ``t (T,)`` (s), each ``(T, nq)``."""

    def one(s):
        dq = lambda s: jax.jvp(lambda u: _q(traj, u), (s,), (jnp.ones_like(s),))
        (q, qd), (_, qdd) = jax.jvp(dq, (s,), (jnp.ones_like(s),))
        return q, qd, qdd

    return jax.vmap(one)(jnp.asarray(t, dtype=jnp.float64))


def trajectory(seed: int = 0, profile: str = "fastball") -> Trajectory:
    """The pitch's coefficients; ``seed`` jitters amplitudes by ~2 % and centres by ~1 ms (seed 0 too).
    ``profile``: a key of :data:`PROFILES`, ``"fastball"`` (the module docstring) or ``"narrow"`` (the first
    synthetic pitch, kept for results computed on it)."""
    if profile not in PROFILES:
        known = ", ".join(map(repr, PROFILES))
        raise ValueError(f"trajectory: profile = {profile!r}, expected one of {known}")
    table = PROFILES[profile]
    K = max(len(s) for _, s in table.values())
    q0, c = np.zeros(len(HIRASHIMA_DOFS)), np.zeros((len(HIRASHIMA_DOFS), K, 3))
    c[:, :, 2] = 1.0
    for i, name in enumerate(HIRASHIMA_DOFS):
        scale = 1.0 if name in _PRISMATIC else _D
        start, steps = table[name]
        q0[i] = start * scale
        for k, (a, ck, wk) in enumerate(steps):
            c[i, k] = (a * scale, ck, wk)
    rng = np.random.default_rng(seed)
    c[:, :, 0] *= 1.0 + _JITTER[0] * rng.standard_normal(c.shape[:2])
    c[:, :, 1] += _JITTER[1] * rng.standard_normal(c.shape[:2])
    return Trajectory(jnp.asarray(q0), *(jnp.asarray(c[:, :, j]) for j in range(3)))


class SyntheticPitch(eqx.Module):
    """Ground truth of a synthetic pitch on a dense grid: ``t (T,)`` (s, 0 at release), ``q, qd, qdd, tau
    (T, nq)`` (SI), ``rate`` (Hz of the grid), the ``model`` (with the ball; it is released for ``t >= 0``)
    and the ``trajectory`` coefficients (exact state at any time: :meth:`state`)."""

    t: jnp.ndarray
    q: jnp.ndarray
    qd: jnp.ndarray
    qdd: jnp.ndarray
    tau: jnp.ndarray
    model: Model
    trajectory: Trajectory
    rate: float = eqx.field(static=True)

    def state(self, t):
        """Exact ``q, qd, qdd (T, nq)`` at the times ``t (T,)`` (s from release)."""
        return evaluate(self.trajectory, t)


@jax.jit
def _markers(model: Model, q):
    """``(T, n_markers, 3)``: :func:`marker_positions` per frame."""
    return jax.vmap(lambda qk: marker_positions(model, qk))(q)


@jax.jit
def _inverse_dynamics(model: Model, t, q, qd, qdd):
    """``tau (T, nq)``: RNEA per frame, the ball released (mass 0) where ``t >= 0``."""
    return jax.vmap(lambda *a: rnea(release_ball(model, a[0] >= 0.0), *a[1:]))(t, q, qd, qdd)


def synthetic_pitch(
    model: Model | None = None,
    duration: float = 0.5,
    release_time: float = 0.4,
    rate: float = 2000.0,
    seed: int = 0,
    profile: str = "fastball",
) -> SyntheticPitch:
    """A right-handed fastball (see the module docstring) for the 13-DOF ``model`` (default
    :func:`jaxthrow.models.hirashima2008`, which must carry a ``ball`` segment), sampled at ``rate`` Hz for
    ``duration`` s, ball release ``release_time`` s after the first sample: ``t = -release_time + k / rate``,
    ``k = 0 .. round(duration rate)``. ``seed``, ``profile``: see :func:`trajectory`."""
    model = hirashima2008() if model is None else model
    if tuple(model.dof_names) != HIRASHIMA_DOFS:
        raise ValueError(
            f"synthetic_pitch: model has DOFs {model.dof_names}, expected the 13-DOF {HIRASHIMA_DOFS}"
        )
    if "ball" not in model.segment_names:
        raise ValueError("synthetic_pitch: model has no 'ball' segment; build it with a ball_mass")
    if not rate > 0:
        raise ValueError(f"synthetic_pitch: rate = {rate}, expected > 0 Hz")
    if not 0 < release_time < duration:
        raise ValueError(
            f"synthetic_pitch: release_time = {release_time} s, expected 0 < release_time < duration "
            f"= {duration} s"
        )
    traj = trajectory(seed, profile)
    t = -release_time + jnp.arange(round(duration * rate) + 1) / rate
    q, qd, qdd = evaluate(traj, t)
    tau = _inverse_dynamics(model, t, q, qd, qdd)
    return SyntheticPitch(t, q, qd, qdd, tau, model, traj, float(rate))


def sample_markers(
    pitch: SyntheticPitch,
    rate: float = 200.0,
    noise_mm: float = 0.0,
    gaps=(),
    seed: int = 0,
    skin_mm: float = 0.0,
) -> Trial:
    """The model's virtual markers (``model.marker_names``, metres) at ``rate`` Hz over the pitch's span,
    as a :class:`jaxthrow.io.Trial`: exact :func:`marker_positions` at ``q(t_k)``, ``t_k = t_0 + k / rate``,
    plus independent Gaussian noise of standard deviation ``noise_mm`` (mm) per coordinate, and NaN in
    ``gaps``: ``(marker, first, last)`` frame ranges, inclusive, 0-based (as :meth:`Trial.gaps` lists them).
    ``skin_mm``: skin motion of the lab markers (those not among the seven virtual ones), a smooth displacement of
    RMS ``skin_mm`` per coordinate, each a sum of four sinusoids of 1-6 Hz with random phases, drawn per marker.
    The release time relative to the first frame is in the trial's ``notes`` and ``metadata``."""
    fn = "sample_markers"
    if not rate > 0:
        raise ValueError(f"{fn}: rate = {rate}, expected > 0 Hz")
    if not noise_mm >= 0:
        raise ValueError(f"{fn}: noise_mm = {noise_mm}, expected >= 0")
    t0, t1 = float(pitch.t[0]), float(pitch.t[-1])
    t = t0 + np.arange(int(np.floor((t1 - t0) * rate + 1e-9)) + 1) / rate
    q = evaluate(pitch.trajectory, t)[0]
    x = np.array(_markers(pitch.model, q))
    rng = np.random.default_rng(seed)
    x += rng.normal(0.0, noise_mm * 1e-3, x.shape)
    labels = tuple(pitch.model.marker_names)
    if not skin_mm >= 0:
        raise ValueError(f"{fn}: skin_mm = {skin_mm}, expected >= 0")
    lab = [k for k, n in enumerate(labels) if n not in HIRASHIMA_MARKERS]
    if skin_mm > 0 and lab:
        f = rng.uniform(1.0, 6.0, (len(lab), 3, 4))
        phase = rng.uniform(0.0, 2 * np.pi, (len(lab), 3, 4))
        wave = np.sin(2 * np.pi * f * (t - t0)[:, None, None, None] + phase).sum(-1)  # RMS sqrt(2)
        x[:, lab] += skin_mm * 1e-3 * wave / np.sqrt(2.0)
    for g in gaps:
        marker, first, last = Gap(*g)
        if marker not in labels:
            raise ValueError(
                f"{fn}: gap {tuple(g)} names unknown marker {marker!r}; markers: {', '.join(labels)}"
            )
        if not 0 <= first <= last < len(t):
            raise ValueError(f"{fn}: gap {tuple(g)}: expected 0 <= first <= last < {len(t)} frames")
        x[first : last + 1, labels.index(marker)] = np.nan
    x.flags.writeable = False
    return Trial(
        path=Path("<synthetic>"),
        labels=labels,
        markers=x,
        rate=float(rate),
        metadata={"release_time_s": repr(-t0)},
        notes=(f"synthetic pitch (jaxthrow.synthetic), ball release at {-t0:.6g} s after the first frame",),
    )


# The static pose labs record before a session (rad; translations m): standing square to the target (trunk_LR 0),
# T-LOW 1 m up, the arm abducted 90 deg (the model's q = 0), the elbow flexed 90 deg with the forearm pointing
# forward (+X), the forearm and wrist in their neutral positions.
STATIC_POSE = {"trunk_UD": 1.0, "elbow_EF": np.pi / 2}


def static_trial(
    model: Model | None = None,
    pose: dict[str, float] | None = None,
    duration_s: float = 1.0,
    rate: float = 360.0,
    noise_mm: float = 0.0,
    seed: int = 0,
    path: str | Path = "<synthetic static>",
) -> Trial:
    """A static trial of the thrower ``model`` (default :func:`lab_model`): every marker of the model
    (``model.marker_names``, metres) held at one pose for ``duration_s`` s at ``rate`` Hz, plus independent
    Gaussian noise of ``noise_mm`` (mm) per coordinate. ``pose``: DOF name -> value (rad or m), the others 0
    (default :data:`STATIC_POSE`: arm abducted, elbow flexed 90 deg, as labs record it). ``path``: the trial's
    file name, quoted in errors."""
    fn = "static_trial"
    model = lab_model() if model is None else model
    pose = STATIC_POSE if pose is None else pose
    unknown = sorted(set(pose) - set(model.dof_names))
    if unknown:
        raise ValueError(f"{fn}: pose names unknown DOF {unknown[0]!r}; DOFs: {', '.join(model.dof_names)}")
    if not rate > 0 or not duration_s > 0:
        raise ValueError(f"{fn}: rate = {rate} Hz, duration_s = {duration_s} s, expected both > 0")
    if not noise_mm >= 0:
        raise ValueError(f"{fn}: noise_mm = {noise_mm}, expected >= 0")
    q = np.zeros(model.nq)
    for name, v in pose.items():
        q[model.dof_index(name)] = v
    n = int(np.floor(duration_s * rate + 1e-9)) + 1
    x = np.array(
        _markers(model, jnp.tile(jnp.asarray(q), (n, 1)))
    )  # the frames of a pitch's program, if as many
    x += np.random.default_rng(seed).normal(0.0, noise_mm * 1e-3, x.shape)
    x.flags.writeable = False
    return Trial(
        path=Path(path),
        labels=tuple(model.marker_names),
        markers=x,
        rate=float(rate),
        notes=(f"synthetic static trial (jaxthrow.synthetic), {n} frames at one pose",),
    )
