"""The throwing models: the 13-DOF model of Hirashima et al. (2008).

Global frame: Z up, X toward the target, Y to the thrower's left. Every body frame is aligned with
the world at ``q = 0``, which is the pose: trunk upright at the origin, right arm abducted 90 deg in
the frontal plane (upper arm, forearm and hand pointing along -Y, lateral), palm forward (+X),
thumb up (+Z). Segment long axes therefore run along each body's -Y axis (proximal -> distal).

DOFs in chain order (the paper's legend names), positive direction, axis in the body frame:

=================  ===========================================  ==========================
name               positive                                     axis
=================  ===========================================  ==========================
trunk_FB           forward translation (toward the target)      prismatic, world X
trunk_UD           upward translation                           prismatic, world Z
trunk_RL           leftward translation (glove side)            prismatic, world Y
trunk_PA           anterior tilt (flexion)                      +Y (lateral)
trunk_LM           lateral tilt to the right (throwing side)    +X (forward), after PA
trunk_LR           leftward axial rotation (toward the target)  +Z (long axis), after LM
shoulder_FE        horizontal flexion (arm moves forward)       +Z of the trunk
shoulder_ED        elevation (arm moves up)                     -X, after FE
shoulder_IE        internal rotation                            +Y (humerus long axis)
elbow_EF           flexion (0 = fully extended)                 +Z of the upper arm
elbow_VV           varus (forearm toward the body); optional    +X of the flexed upper arm, after EF
elbow_PS           pronation                                    +Y (forearm long axis)
wrist_FE           flexion (toward the palm)                    +Z of the forearm
wrist_UR           ulnar deviation                              +X, after FE
=================  ===========================================  ==========================

Trunk rotation is the sequence Y-X-Z (tilt, lateral tilt, axial rotation): gimbal lock at a lateral
tilt of +-90 deg, far outside a throw (< 45 deg). The shoulder is the sequence Z-X-Y (plane of
elevation, elevation, axial rotation) with the zero at 90 deg abduction: gimbal lock at
``shoulder_ED = +-90 deg`` (the humerus along the trunk's long axis, arm at the side or straight
up), while a throw keeps abduction near 90 deg (``|shoulder_ED| < 40 deg``). The elbow and wrist
are two-axis chains with no lock; ``elbow_varus=True`` adds ``elbow_VV`` between flexion and
pronation (a 14-DOF model, for fits to lab markers: docs/architecture.md, *The elbow's third
freedom*). External rotation is ``-shoulder_IE``: at the cocked position (forearm vertical) it is
~90 deg, at maximum external rotation 150-180 deg.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd.model import PRISMATIC, REVOLUTE, Joint, Model, Point, Segment
from ._liu_gao import LIU_GAO_DOFS, liu_gao, liu_gao_from_hirashima  # noqa: F401  (re-exported: the 7-DOF arm)
from .bsip import Table, limb_segment, load_table

HIRASHIMA_DOFS = (
    "trunk_FB", "trunk_UD", "trunk_RL", "trunk_PA", "trunk_LM", "trunk_LR",
    "shoulder_FE", "shoulder_ED", "shoulder_IE", "elbow_EF", "elbow_PS", "wrist_FE", "wrist_UR",
)  # fmt: skip
HIRASHIMA_MARKERS = ("T-LOW", "T-UP", "SHO", "ELB", "WR-R", "WR-U", "MP")
# The body (joint name) that carries each segment of the 13-DOF model: where a lab marker on that segment sits.
SEGMENT_BODIES = {"trunk": "trunk_LR", "upper_arm": "shoulder_IE", "forearm": "elbow_PS", "hand": "wrist_UR"}
BALL_MASS = 0.145
ELBOW_VARUS = "elbow_VV"  # the optional third DOF of the elbow (hirashima2008's elbow_varus)


def rot_x(a):
    """The rotation ``(3, 3)`` by ``a`` rad about X (``a`` may be traced)."""
    c, s = jnp.cos(a), jnp.sin(a)
    return jnp.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def hirashima2008(
    body_mass: float = 88.0,
    trunk_length: float = 0.48,
    shoulder_offset: float = 0.19,
    upper_arm_length: float = 0.30,
    forearm_length: float = 0.27,
    hand_length: float = 0.09,
    wrist_width: float = 0.06,
    ball_mass: float | None = BALL_MASS,
    ball_offset=(0.03, -0.10, 0.0),
    gravity=(0.0, 0.0, -9.80665),
    bsip: str | os.PathLike | Table = "de_leva",
    sex: str = "male",
    shoulder_position=None,
    carrying_angle: float = 0.0,
    elbow_varus: bool = False,
) -> Model:
    """The 13-DOF throwing model (4 segments + ball) for a right-handed thrower.

    Lengths in metres: ``trunk_length`` T-LOW -> SHO, of which ``shoulder_offset`` is lateral and the rest,
    ``h = sqrt(trunk_length^2 - shoulder_offset^2)``, vertical (T-LOW -> T-UP); upper arm SHO -> ELB; forearm
    ELB -> wrist centre; hand wrist centre -> MP. Segment parameters from the body-segment table ``bsip``
    (``"de_leva"``: de Leva 1996, the default, complete for both sexes; ``"ae1992"``: Ae et al. 1992 as used
    by Hirashima et al., a transcription with gaps; a CSV path; or a :class:`jaxthrow.bsip.Table`) for
    ``sex``, scaled by :func:`jaxthrow.bsip.scale_segment` to ``body_mass`` (kg) and the lengths, with the
    endpoint definitions the markers measure (SJC->EJC, EJC->WJC, WJC->MET3, trunk SUPR->MIDH scaled to ``h``
    with its CoM measured from T-LOW up the trunk; see :data:`jaxthrow.bsip.SEGMENT_ENDPOINTS`). The ball
    (``ball_mass`` kg, ``None`` after release) is a point mass at ``ball_offset`` in the hand frame, a segment of
    its own on the hand's body.
    ``shoulder_position`` (3,): the shoulder joint centre in the trunk frame (m), in place of
    ``(0, -shoulder_offset, h)`` (a calibrated subject's, :mod:`jaxthrow.calibration`); the trunk's length
    for its segment parameters is then its vertical component. ``carrying_angle`` (rad): the forearm's long
    axis (and so its pronation axis, centre of mass and the wrist) tilted out of the plane normal to the
    flexion axis, toward the upper arm's +Z (lateral in the model's pose; 10-15 deg in adults):
    the ``elbow_PS`` joint is placed at ``Rx(-carrying_angle)`` in the flexed upper arm. ``elbow_varus``: a
    14th DOF, ``elbow_VV``, revolute about the flexed upper arm's +X between ``elbow_EF`` and ``elbow_PS``
    (positive tilts the forearm toward -Z, against the carrying angle: varus), 0 at the carrying angle.
    Defaults: a typical adult pitcher (1.88 m, 88 kg), male, de Leva.
    """
    lengths = {
        "trunk_length": trunk_length,
        "upper_arm_length": upper_arm_length,
        "forearm_length": forearm_length,
        "hand_length": hand_length,
    }
    for arg, v in lengths.items():
        if not v > 0:
            raise ValueError(f"hirashima2008: {arg} = {v}, expected a positive length in m")
    if not 0 <= shoulder_offset < trunk_length:
        raise ValueError(
            f"hirashima2008: shoulder_offset = {shoulder_offset}, expected 0 <= offset < trunk_length "
            f"= {trunk_length}"
        )
    table = bsip if isinstance(bsip, Table) else load_table(bsip)
    if shoulder_position is None:
        zs = float(np.sqrt(trunk_length**2 - shoulder_offset**2))
        sho = (0.0, -shoulder_offset, zs)
    else:
        sho = tuple(float(v) for v in np.asarray(shoulder_position, dtype=np.float64).reshape(3))
        zs = sho[2]
        if not (zs > 0 and sho[1] < 0):
            raise ValueError(
                f"hirashima2008: shoulder_position = {list(sho)}, expected above (z > 0) and to the right "
                "(y < 0) of T-LOW in the trunk frame"
            )
    down = (0.0, -1.0, 0.0)
    origin = (0.0, 0.0, 0.0)
    with jax.ensure_compile_time_eval():  # numbers at build time, also when built inside a jit
        carry = np.asarray(rot_x(-carrying_angle))
    J = Joint
    joints = [
        J("trunk_FB", None, PRISMATIC, (1, 0, 0)),
        J("trunk_UD", "trunk_FB", PRISMATIC, (0, 0, 1)),
        J("trunk_RL", "trunk_UD", PRISMATIC, (0, 1, 0)),
        J("trunk_PA", "trunk_RL", REVOLUTE, (0, 1, 0)),
        J("trunk_LM", "trunk_PA", REVOLUTE, (1, 0, 0)),
        J("trunk_LR", "trunk_LM", REVOLUTE, (0, 0, 1)),
        J("shoulder_FE", "trunk_LR", REVOLUTE, (0, 0, 1), sho),
        J("shoulder_ED", "shoulder_FE", REVOLUTE, (-1, 0, 0)),
        J("shoulder_IE", "shoulder_ED", REVOLUTE, (0, 1, 0)),
        J("elbow_EF", "shoulder_IE", REVOLUTE, (0, 0, 1), (0, -upper_arm_length, 0)),
        *([J(ELBOW_VARUS, "elbow_EF", REVOLUTE, (1, 0, 0))] if elbow_varus else []),
        J("elbow_PS", ELBOW_VARUS if elbow_varus else "elbow_EF", REVOLUTE, (0, 1, 0), rotation=carry),
        J("wrist_FE", "elbow_PS", REVOLUTE, (0, 0, 1), (0, -forearm_length, 0)),
        J("wrist_UR", "wrist_FE", REVOLUTE, (1, 0, 0)),
    ]
    segments = [
        limb_segment(table, "trunk", "trunk_LR", sex, body_mass, zs, (0.0, 0.0, zs), (0.0, 0.0, -1.0)),
        limb_segment(table, "upper_arm", "shoulder_IE", sex, body_mass, upper_arm_length, origin, down),
        limb_segment(table, "forearm", "elbow_PS", sex, body_mass, forearm_length, origin, down),
        limb_segment(table, "hand", "wrist_UR", sex, body_mass, hand_length, origin, down),
    ]
    if ball_mass is not None:
        segments.append(Segment("ball", "wrist_UR", ball_mass, ball_offset, np.zeros((3, 3))))
    points = [
        Point("T-LOW", "trunk_LR", (0, 0, 0)),
        Point("T-UP", "trunk_LR", (0, 0, zs)),
        Point("SHO", "shoulder_IE", (0, 0, 0)),
        Point("ELB", "elbow_PS", (0, 0, 0)),
        Point("WR-R", "elbow_PS", (0, -forearm_length, 0.5 * wrist_width)),
        Point("WR-U", "elbow_PS", (0, -forearm_length, -0.5 * wrist_width)),
        Point("MP", "wrist_UR", (0, -hand_length, 0)),
    ]
    return Model.build(joints, segments, points, gravity)


def hirashima2008_from_markers(
    markers: Mapping[str, object],
    body_mass: float,
    *,
    bsip: str | os.PathLike | Table = "de_leva",
    sex: str = "male",
    ball_mass: float | None = BALL_MASS,
    ball_offset=(0.03, -0.10, 0.0),
    gravity=(0.0, 0.0, -9.80665),
    elbow_varus: bool = False,
) -> Model:
    """The 13-DOF model of a subject from virtual-marker trajectories ``markers[name] (T, 3)``, metres, world.

    Lengths are medians over the T frames: upper arm ``|SHO - ELB|``; forearm ``|ELB - W|`` and hand
    ``|W - MP|`` with the wrist centre ``W = (WR-R + WR-U) / 2``; wrist width ``|WR-R - WR-U|``; trunk
    ``|SHO - T-LOW|``, and the shoulder offset the distance of SHO from the line T-LOW -> T-UP. Other
    arguments as in :func:`hirashima2008`. Raises ``ValueError`` naming a missing marker, a wrong shape, a
    frame count that differs between markers, a NaN or infinite coordinate, or T-UP coinciding with T-LOW.
    """
    fn = "hirashima2008_from_markers"
    x = {}
    for name in HIRASHIMA_MARKERS:
        if name not in markers:
            raise ValueError(f"{fn}: missing marker {name!r}; needs {', '.join(HIRASHIMA_MARKERS)}")
        a = np.asarray(markers[name], dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] == 0:
            raise ValueError(f"{fn}: marker {name!r} has shape {a.shape}, expected (T, 3) with T >= 1")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ValueError(
                f"{fn}: marker {name!r} has NaN or infinite coordinates in {int(bad.sum())} of {len(a)} "
                f"frames (first at frame {int(np.argmax(bad))}); fill or trim the gaps first"
            )
        x[name] = a
    counts = {n: len(a) for n, a in x.items()}
    if len(set(counts.values())) > 1:
        raise ValueError(f"{fn}: markers have different frame counts {counts}")

    def med(v):
        return float(np.median(np.linalg.norm(v, axis=-1)))

    axis = x["T-UP"] - x["T-LOW"]
    n = np.linalg.norm(axis, axis=-1)
    if np.any(n == 0):
        raise ValueError(f"{fn}: markers 'T-UP' and 'T-LOW' coincide, the trunk axis is undefined")
    u = axis / n[:, None]
    d = x["SHO"] - x["T-LOW"]
    lateral = d - np.sum(d * u, axis=1)[:, None] * u
    wc = 0.5 * (x["WR-R"] + x["WR-U"])
    return hirashima2008(
        body_mass,
        trunk_length=med(d),
        shoulder_offset=med(lateral),
        upper_arm_length=med(x["SHO"] - x["ELB"]),
        forearm_length=med(x["ELB"] - wc),
        hand_length=med(wc - x["MP"]),
        wrist_width=med(x["WR-R"] - x["WR-U"]),
        ball_mass=ball_mass,
        ball_offset=ball_offset,
        gravity=gravity,
        bsip=bsip,
        sex=sex,
        elbow_varus=elbow_varus,
    )


def release_ball(model: Model, released=True) -> Model:
    """The model after ball release: the ``ball`` segment's mass set to zero (``released`` may be a
    traced boolean or 0/1 weight, so one compiled analysis covers both sides of the release event
    and the structure of the model does not change)."""
    k = model.segment_index("ball")
    keep = 1.0 - jnp.asarray(released, dtype=model.segment_mass.dtype)
    return eqx.tree_at(lambda m: m.segment_mass, model, model.segment_mass.at[k].multiply(keep))


def sample_state(model: Model):
    """A mid-throw state of the 13-DOF model (arm cocked, fast internal rotation): ``q, qd, qdd``."""
    d = np.deg2rad
    q = np.array([0.4, 1.0, 0.0, d(20), d(-10), d(30), d(-10), d(5), d(-120), d(80), d(30), d(-20), d(5)])
    qd = np.array(
        [1.5, 0.0, -0.3, d(300), d(-200), d(900), d(500), d(100), d(3000), d(-2000), d(800), d(900), d(200)]
    )
    qdd = np.array(
        [-5, 1, 2, d(-2000), d(1000), d(-5000), d(2e4), d(-1e4), d(6e4), d(-5e4), d(1e4), d(3e4), d(5e3)]
    )
    return q, qd, qdd
