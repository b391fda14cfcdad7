"""``jaxthrow preview``: a one-frame preview of the pipeline on real pitches (the bundled Driveline trials).

For each trial: read the C3D, map the markers (:mod:`jaxthrow.mapping`), build the 13-DOF model from
them (:func:`jaxthrow.models.hirashima2008_from_markers`) and the 7-DOF arm with the same segments
(``liu_gao_from_hirashima``), take the frame ``LEAD_S`` before the peak speed of MP, and at it the
joint angles, rates and accelerations, the generalized forces of both models, and the elbow varus and
shoulder internal-rotation moments.

Provisional, until the filter and IK stages exist:

- smoothing: each virtual marker low-passed at ``CUTOFF_HZ`` (zero-lag 4th-order Butterworth, as Driveline);
- IK: :func:`jaxthrow.inverse_kinematics` (Levenberg-Marquardt) at ``2 HALF_WINDOW + 1``
  frames, started at the first from an analytic pose (trunk from T-LOW/T-UP/SHO, upper arm from the
  elbow's flexion plane, forearm twist from WR-R/WR-U, hand from MP) and warm-started frame to frame;
- the 7-DOF arm: its shoulder angles are those of the 13-DOF upper arm in the trunk (X-Y-Z), which
  fixes the twist the markers cannot see (they see only the upper arm's twist plus ``elbow_PS``);
  ``elbow_PS .. wrist_FE`` are then fitted to ELB, WR-R, WR-U, MP, on the 13-DOF trunk as the base;
- ``qd``, ``qdd``: central differences of the fitted angles at the trial's rate.
"""

from __future__ import annotations

import csv
import sys
from typing import NamedTuple, TextIO

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import kane
from .dynamics import rnea
from .ik import initial_pose, inverse_kinematics, levenberg_marquardt, tait_bryan
from .io.c3d import Trial, bundled_trials, driveline_dir, read_c3d
from .kinematics import BaseMotion, forward_kinematics
from .mapping import map_markers
from .signal import filtfilt
from .model import PRISMATIC, Model
from .models import hirashima2008_from_markers, liu_gao_from_hirashima
from .pipeline import CLINICAL_DOFS, clinical_moments

CUTOFF_HZ = 20.0
LEAD_S = 0.020
HALF_WINDOW = 2
ARM_MARKERS = ("ELB", "WR-R", "WR-U", "MP")
# (first shoulder DOF, first elbow DOF, elbow flexion DOF, forearm body) of each model


class Fit(NamedTuple):
    """A marker fit at F frames: ``q (F, nq)``, per-marker errors ``error (F, nm)`` (m), ``converged (F,)``
    (as :func:`jaxthrow.ik.levenberg_marquardt` defines it)."""

    q: jnp.ndarray
    error: jnp.ndarray
    converged: jnp.ndarray


class Preview(NamedTuple):
    """One trial's preview: inputs, fit and the dynamics at ``frame`` (all NumPy)."""

    trial: Trial
    handedness: str
    body_mass: float
    model: Model
    arm: Model
    peak_frame: int
    peak_speed: float
    frame: int
    fit: Fit  # 13-DOF, markers in model.marker_names order
    arm_fit: Fit  # 7-DOF, markers ARM_MARKERS
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    q7: np.ndarray
    qd7: np.ndarray
    qdd7: np.ndarray
    tau7: np.ndarray  # about the joint axes
    tau7_u: np.ndarray  # conjugate to Liu & Gao's pseudo-velocities
    kane_vs_rnea: float
    clinical: np.ndarray  # (2 models, 2) elbow varus, shoulder IR (N m)


def fit_model(model: Model, X, q0) -> Fit:
    """Marker fit of ``X (F, nm, 3)`` (order of ``model.marker_names``) from ``q0``, then warm-started."""
    r = inverse_kinematics(model, X, q0=q0)
    return Fit(r.q, 1e-3 * r.residual_mm, r.converged)


def _arm_markers(arm: Model, offsets, q7, base: BaseMotion):
    """ELB, WR-R, WR-U, MP ``(4, 3)`` of the 7-DOF arm; ``offsets (2, 3)`` of WR-R, WR-U on the forearm."""
    k = forward_kinematics(arm, q7, base=base)
    fa, hand = arm.dof_index("elbow_FE"), arm.dof_index("wrist_FE")
    mp = arm.marker_offset[arm.marker_index("MP")]
    wr = k.p[fa] + offsets @ k.R[fa].T
    return jnp.concatenate([k.p[fa][None], wr, (k.p[hand] + k.R[hand] @ mp)[None]])


@eqx.filter_jit
def fit_arm(model: Model, Q, X) -> tuple[Model, Fit]:
    """The 7-DOF arm on the 13-DOF trunk of ``Q (F, 13)``, fitted to ``X (F, 4, 3)`` (``ARM_MARKERS``).

    Shoulder angles from the 13-DOF upper arm (X-Y-Z in the trunk), the other four by a warm-started fit
    started at ``(0, elbow_EF, wrist_UR, wrist_FE)``. Returns the arm (``liu_gao_from_hirashima``), the fit.
    """
    z = jnp.zeros(model.nq)
    arm = liu_gao_from_hirashima(model, Q[0], z, z)[0]
    offsets = model.marker_offset[jnp.array([model.marker_index("WR-R"), model.marker_index("WR-U")])]
    i = model.dof_index
    trunk, sh, ua = i("trunk_LR"), i("shoulder_FE"), i("shoulder_IE")

    def frame(x, inputs):
        q, target = inputs
        k = forward_kinematics(model, q)  # the base pose of liu_gao_from_hirashima: the shoulder_FE frame
        R = k.R[trunk] @ model.joint_rotation[sh]
        base = BaseMotion(rotation=R, position=k.p[trunk] + k.R[trunk] @ model.joint_position[sh])
        q123 = tait_bryan(R.T @ k.R[ua], (0, 1, 2))
        error = lambda x: _arm_markers(arm, offsets, jnp.concatenate([q123, x]), base) - target  # noqa: E731
        x, _, ok = levenberg_marquardt(lambda x: error(x).ravel(), x)
        return x, Fit(jnp.concatenate([q123, x]), jnp.linalg.norm(error(x), axis=1), ok)

    x0 = jnp.stack([jnp.zeros(()), Q[0, i("elbow_EF")], Q[0, i("wrist_UR")], Q[0, i("wrist_FE")]])
    return arm, jax.lax.scan(frame, x0, (Q, X))[1]


@eqx.filter_jit
def dynamics(model: Model, q, qd, qdd, q7, qd7, qdd7):
    """Generalized forces and clinical moments of both models at one frame (the 7-DOF arm by Kane's method).

    Returns ``tau (13,)``, the arm's ``tau7 (7,)`` about its joint axes and ``tau7_u (7,)`` conjugate to the
    pseudo-velocities, ``|tau7 - rnea|_inf``, and ``(2, 2)``: elbow varus, shoulder IR of each model.
    """
    tau = rnea(model, q, qd, qdd)
    arm, base = liu_gao_from_hirashima(model, q, qd, qdd)
    k = kane.torques(arm, q7, qd7, qdd7, speeds=kane.liu_gao_speeds, base=base)
    check = jnp.max(jnp.abs(k.tau_qd - rnea(arm, q7, qd7, qdd7, base=base)))
    clinical = jnp.stack(
        [clinical_moments(model, q, qd, qdd, None, CLINICAL_DOFS[13]),
         clinical_moments(arm, q7, qd7, qdd7, base, CLINICAL_DOFS[7])]
    )  # fmt: skip
    return tau, k.tau_qd, k.tau, check, clinical


def _differences(Q: np.ndarray, types, rate: float):
    """``q, qd, qdd`` at the middle row of ``Q (F, n)`` by central differences (angles unwrapped)."""
    Q = np.where([t == PRISMATIC for t in types], Q, np.unwrap(Q, axis=0))
    c = len(Q) // 2
    return Q[c], (Q[c + 1] - Q[c - 1]) * rate / 2.0, (Q[c + 1] - 2.0 * Q[c] + Q[c - 1]) * rate**2


def _body_mass(trial: Trial, body_mass: float | None) -> float:
    """``body_mass`` if given, else the trial's; ``ValueError`` naming the file if neither is known."""
    if body_mass is None and trial.body_mass is None:
        raise ValueError(
            f"{trial.path}: body mass unknown (not in the bundled metadata); give it (--body-mass)"
        )
    return trial.body_mass if body_mass is None else body_mass


def preview(trial: Trial, handedness: str | None = None, body_mass: float | None = None) -> Preview:
    """The one-frame preview of one trial (module docstring). ``body_mass`` (kg) overrides the metadata."""
    mass = _body_mass(trial, body_mass)
    vm = map_markers(trial, handedness)
    model = hirashima2008_from_markers(vm.markers, mass)
    smooth = {n: np.asarray(filtfilt(x, CUTOFF_HZ, trial.rate)) for n, x in vm.markers.items()}
    speed = np.linalg.norm(np.gradient(smooth["MP"], 1.0 / trial.rate, axis=0), axis=1)
    peak = int(np.argmax(speed))
    t0 = peak - int(round(LEAD_S * trial.rate))
    window = np.arange(t0 - HALF_WINDOW, t0 + HALF_WINDOW + 1)
    if window[0] < 0 or window[-1] >= trial.n_frames:
        raise ValueError(
            f"{trial.path}: the preview frames {window[0]}-{window[-1]} fall outside the trial's "
            f"{trial.n_frames} frames"
        )
    X = np.stack([smooth[n][window] for n in model.marker_names], axis=1)
    fit = fit_model(model, X, initial_pose(model, {n: smooth[n][window[0]] for n in model.marker_names}))
    arm, arm_fit = fit_arm(model, fit.q, X[:, [model.marker_index(n) for n in ARM_MARKERS]])
    fit, arm_fit = (Fit(*(np.asarray(a) for a in f)) for f in (fit, arm_fit))
    for name, f in (("13-DOF", fit), ("7-DOF", arm_fit)):
        if not np.isfinite(f.q).all():
            bad = int(window[np.argmax(~np.isfinite(f.q).all(axis=1))])
            raise ValueError(f"{trial.path}: the {name} marker fit gave a non-finite pose at frame {bad}")
    q, qd, qdd = _differences(fit.q, model.joint_types, trial.rate)
    q7, qd7, qdd7 = _differences(arm_fit.q, arm.joint_types, trial.rate)
    tau, tau7, tau7_u, check, clinical = (np.asarray(a) for a in dynamics(model, q, qd, qdd, q7, qd7, qdd7))
    return Preview(
        trial, vm.handedness, mass, model, arm, peak, float(speed[peak]), int(t0), fit, arm_fit,
        q, qd, qdd, tau, q7, qd7, qdd7, tau7, tau7_u, float(check), clinical,
    )  # fmt: skip


def _reference(trial: Trial) -> dict[str, str]:
    """Driveline's own metrics for a bundled pitch (``poi_metrics.csv``), or ``{}``."""
    pitch = trial.metadata.get("session_pitch")
    with open(driveline_dir() / "poi_metrics.csv", newline="") as f:
        return next((r for r in csv.DictReader(f) if pitch and r["session_pitch"] == pitch), {})


def _units(model: Model) -> list[tuple[str, str, str, str]]:
    """Units of q, qd, qdd, tau per DOF (angles shown in degrees)."""
    return [
        ("m", "m/s", "m/s2", "N") if t == PRISMATIC else ("deg", "deg/s", "deg/s2", "N m")
        for t in model.joint_types
    ]


def _state_table(model: Model, q, qd, qdd, tau) -> list[str]:
    lines = [f"    {'DOF':<12} {'q':>9} {'qd':>10} {'qdd':>11}  {'tau':>9}"]
    for n, (uq, ud, ua, ut), a, b, c, t in zip(model.dof_names, _units(model), q, qd, qdd, tau):
        s = 1.0 if uq == "m" else np.degrees(1.0)
        lines.append(
            f"    {n:<12} {a * s:>9.3f} {b * s:>10.1f} {c * s:>11.0f}  {t:>9.1f}  {uq}, {ud}, {ua}; {ut}"
        )
    return lines


def rms_mm(fit: Fit) -> np.ndarray:
    """Per-marker RMS error over the fitted frames, mm."""
    return 1e3 * np.sqrt(np.mean(np.asarray(fit.error) ** 2, axis=0))


def format_preview(p: Preview) -> str:
    """The printed block of one preview."""
    t, m, a = p.trial, p.model, p.arm
    ms = dict(zip(m.segment_names, np.asarray(m.segment_mass)))
    ma = dict(zip(a.segment_names, np.asarray(a.segment_mass)))
    jp = np.linalg.norm(np.asarray(m.joint_position), axis=1)
    ja = np.linalg.norm(np.asarray(a.joint_position), axis=1)
    mp_m = float(np.linalg.norm(np.asarray(m.marker_offset[m.marker_index("MP")])))
    mp_a = float(np.linalg.norm(np.asarray(a.marker_offset[a.marker_index("MP")])))
    lengths = {
        "trunk": (jp[m.dof_index("shoulder_FE")], None),
        "upper_arm": (jp[m.dof_index("elbow_EF")], ja[a.dof_index("elbow_PS")]),
        "forearm": (jp[m.dof_index("wrist_FE")], ja[a.dof_index("wrist_UR")]),
        "hand": (mp_m, mp_a),
        "ball": (None, None),
    }
    f = lambda x, spec: "-" if x is None else format(x, spec)  # noqa: E731
    meta = t.metadata
    who = f"Driveline {meta['session_pitch']}, " if meta else ""
    mass = float(np.sum(np.asarray(m.segment_mass)))
    lines = [
        f"== {t.path.name}",
        f"  {who}{p.handedness}-handed{' (mirrored y -> -y)' if p.handedness == 'left' else ''}, "
        f"body mass {p.body_mass:.1f} kg, height {f(t.height, '.3f')} m; {t.n_frames} frames at "
        f"{t.rate:g} Hz, POINT:UNITS {t.units!r}{'; ' + '; '.join(t.notes) if t.notes else ''}",
        f"  {'segment':<10} {'13-DOF m':>9} {'13-DOF kg':>10} {'7-DOF m':>8} {'7-DOF kg':>9}"
        "   (7-DOF: the 13-DOF arm's segments)",
    ]
    for s, (l13, l7) in lengths.items():
        lines.append(
            f"  {s:<10} {f(l13, '9.3f'):>9} {ms[s]:>10.3f} {f(l7, '8.3f'):>8} {f(ma.get(s), '9.3f'):>9}"
        )
    offset = float(-m.joint_position[m.dof_index("shoulder_FE"), 1])
    converged = bool(p.fit.converged.all() and p.arm_fit.converged.all())
    lines += [
        f"  (trunk: T-LOW -> SHO, shoulder offset {offset:.3f} m; the model holds {mass:.1f} kg: trunk, "
        "throwing arm, ball)",
        f"  peak MP speed (smoothed) {p.peak_speed:.1f} m/s at frame {p.peak_frame}; preview frame {p.frame} "
        f"({1e3 * (p.frame - p.peak_frame) / t.rate:+.1f} ms), fitted frames "
        f"{p.frame - HALF_WINDOW}-{p.frame + HALF_WINDOW}",
        "  marker fit RMS over the fitted frames (mm), against the smoothed virtual markers"
        f"{'' if converged else ' (NOT CONVERGED at some frames)'}:",
        "    " + " ".join(f"{n:>6}" for n in ("", *m.marker_names)),
        "    " + " ".join(f"{x:>6}" for x in ("13-DOF", *(f"{v:.1f}" for v in rms_mm(p.fit)))),
    ]
    rms7 = dict(zip(ARM_MARKERS, rms_mm(p.arm_fit)))
    row7 = (f"{rms7[n]:.1f}" if n in rms7 else "-" for n in m.marker_names)
    lines += [
        "    " + " ".join(f"{x:>6}" for x in ("7-DOF", *row7)),
        "    (the 7-DOF forearm cannot pronate with the elbow flexed: its elbow_PS turns about the upper",
        "    arm's long axis, so WR-R/WR-U miss by about the 13-DOF elbow_PS, here "
        f"{np.degrees(p.q[m.dof_index('elbow_PS')]):.0f} deg)",
    ]
    lines.append(f"  13-DOF model at frame {p.frame} (tau = rnea: M qdd - V - g):")
    lines += _state_table(m, p.q, p.qd, p.qdd, p.tau)
    lines += [
        f"  7-DOF arm (Liu & Gao) on the 13-DOF trunk, Kane's method (= RNEA to {p.kane_vs_rnea:.1e} N m);",
        f"  cos(shoulder_IE) = {np.cos(p.q7[1]):.2f} (its X-Y-Z shoulder locks at 0):",
    ]
    lines += _state_table(a, p.q7, p.qd7, p.qdd7, p.tau7)
    lines.append(
        "    shoulder moment in the upper-arm frame (conjugate to u1..u3): "
        + ", ".join(f"{x:.1f}" for x in p.tau7_u[:3])
        + " N m"
    )
    ref = _reference(t)
    lines.append(f"  {'':<26} {'13-DOF':>8} {'7-DOF':>8}   Driveline peak over the pitch (Visual3D)")
    rows = (("elbow varus moment N m", "elbow_varus_moment"),
            ("shoulder IR moment N m", "shoulder_internal_rotation_moment"))  # fmt: skip
    for row, (name, col) in enumerate(rows):
        r = f"{float(ref[col]):.1f}" if col in ref else "-"
        lines.append(f"  {name:<26} {p.clinical[0, row]:>8.1f} {p.clinical[1, row]:>8.1f}   {r}")
    return "\n".join(lines)


HEADER = """\
jaxthrow preview: a ONE-FRAME PREVIEW on real pitches (the full pipeline: jaxthrow analyze).
Data: Driveline OpenBiomechanics Project, CC BY-NC-SA 4.0 (notice in {folder}/README.md).
Provisional: markers low-passed at {cutoff:g} Hz (zero-lag 4th-order Butterworth); joint angles by a small
Levenberg-Marquardt marker fit at {n} frames; qd, qdd by central differences. One frame, {lead:g} ms
before the peak hand speed: not a peak, so not comparable one-to-one with Driveline's peaks (and their
model differs: a 6-DOF upper arm, 4th-order Butterworth at 20 Hz).
"""


def run(paths=None, handedness: str | None = None, body_mass: float | None = None, out: TextIO | None = None):
    """Print the preview of each C3D file in ``paths`` (default: the bundled pitches) to ``out`` (stdout)."""
    out = sys.stdout if out is None else out
    trials = [read_c3d(p) for p in (paths or bundled_trials())]
    for t in trials:  # refuse before printing anything
        _body_mass(t, body_mass)
    print(
        HEADER.format(folder=driveline_dir(), cutoff=CUTOFF_HZ, n=2 * HALF_WINDOW + 1, lead=1e3 * LEAD_S),
        file=out,
    )
    for t in trials:
        print(format_preview(preview(t, handedness, body_mass)), file=out)
        print(file=out)
