"""Driveline's (Visual3D) throwing-arm joint angles straight from lab markers, with no model.

Input: markers of a right-handed thrower (mirror a left-hander ``y -> -y`` and swap the L/R roles of
``RSHO``/``LSHO`` first) in a lab frame with +z up and +x toward the target, each ``(T, 3)`` metres:
``C7 CLAV STRN T10 RSHO LSHO RELB RMELB RWRA RWRB``. All markers are low-passed first
(20 Hz zero-lag 4th-order Butterworth, as Driveline).

Segment frames (ISB, Wu et al. 2005; columns ``[X Y Z]`` = anterior, proximal/up, right/lateral):

- thorax: ``P = mid(CLAV, C7)``, ``D = mid(STRN, T10)``; ``Y = unit(C7 - T10)`` (``long_axis="t10_c7"``,
  the default) or ``unit(P - D)`` (``long_axis="mid"``); ``Z`` = the normal of the sagittal plane
  ``(CLAV, C7, D)``, ``n = (D - P) x (CLAV - C7)``, made orthogonal to ``Y``; ``X = Y x Z``;
- shoulder joint centre ``SJC = RSHO - 0.17 |RSHO - LSHO| Y_thorax``; elbow centre
  ``EJC = mid(RELB, RMELB)``; wrist centre ``WJC = mid(RWRA, RWRB)``;
- humerus: ``Y = unit(SJC - EJC)``; ``Z`` = the epicondyle axis ``RELB - RMELB`` made orthogonal
  to ``Y``; ``X = Y x Z``;
- forearm: ``Y = unit(EJC - WJC)``; ``Z`` = ``RWRA - RWRB`` (ulnar to radial styloid) made
  orthogonal to ``Y``; ``X = Y x Z``.

Joint rotations ``R = F_parent^T F_child`` (child axes in parent axes):

- shoulder, ISB ``Y-X-Y``: ``R = Ry(a) Rx(b) Ry(g)``, ``b = arccos R_yy in [0, pi]``
  (:func:`euler_yxy`). Driveline reports the negated angles of the other branch ``(a + pi, -b,
  g + pi)``: ``shoulder_angle_x = pi - a`` (plane of elevation, negated), ``shoulder_angle_y = b``
  (elevation, the angle between the humerus and thorax long axes), ``shoulder_angle_z = pi - g``
  (axial rotation, external rotation positive), x and z unwrapped in time so that they stay
  continuous through maximum external rotation (past 180 deg), on the branch that puts the first
  frame in ``(-180, 180]``;
- elbow: Driveline's elbow is a 2-DOF joint (flexion, pronation; no ab/adduction, their
  ``elbow_angle_y`` is identically 0), so its flexion is the angle between the long axes,
  ``elbow_angle_x = arccos(Y_humerus . Y_forearm)`` (0 = straight); pronation is not reproduced.

Metrics (:func:`driveline_metrics`), rates by central differences at ``1/rate``:
``max_shoulder_internal_rotational_velo = -min d(shoulder_angle_z)/dt`` (internal rotation is the
negative direction of Driveline's z), ``max_elbow_extension_velo = -min d(elbow_angle_x)/dt``,
``max_shoulder_external_rotation = max shoulder_angle_z``.

Against Driveline (Visual3D inverse kinematics: a 6-DOF upper arm, a 2-DOF elbow, a thorax tracked
rigidly from a static trial), on the three bundled pitches: IR velocity +7 to +10 %, max ER +2 to
+4 deg with the T10 -> C7 long axis (12 deg low with the mid-marker axis of their model file, which
gives IR +5 to +7 %); elbow extension velocity +10 to +11 %, as their own full-signal joint centres
of pitch 1031_2 give +8.5 % over their ``elbow_angle_x`` (the rigid IK forearm, not reproducible
from markers alone).
"""

from typing import NamedTuple

import jax.numpy as jnp

from . import signal

MARKERS = ("C7", "CLAV", "STRN", "T10", "RSHO", "LSHO", "RELB", "RMELB", "RWRA", "RWRB")
LONG_AXES = ("t10_c7", "mid")


def _unit(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def _frame(y, z_hint):
    """``(..., 3, 3)`` with columns ``[X Y Z]``: ``Y = unit(y)``, ``Z`` = ``z_hint`` orthogonal to ``Y``."""
    Y = _unit(y)
    Z = _unit(z_hint - jnp.sum(z_hint * Y, axis=-1, keepdims=True) * Y)
    return jnp.stack([jnp.cross(Y, Z), Y, Z], axis=-1)


def thorax_frame(C7, CLAV, STRN, T10, long_axis: str = "t10_c7"):
    """Thorax axes ``(T, 3, 3)`` (columns X anterior, Y up, Z right) from ``(T, 3)`` markers."""
    if long_axis not in LONG_AXES:
        raise ValueError(f"thorax_frame: long_axis {long_axis!r}, expected one of {LONG_AXES}")
    P, D = (CLAV + C7) / 2, (STRN + T10) / 2
    y = C7 - T10 if long_axis == "t10_c7" else P - D
    return _frame(y, jnp.cross(D - P, CLAV - C7))


def humerus_frame(SJC, RELB, RMELB):
    """Humerus axes ``(T, 3, 3)``: Y from the elbow centre to ``SJC``, Z along the epicondyle axis."""
    return _frame(SJC - (RELB + RMELB) / 2, RELB - RMELB)


def forearm_frame(EJC, RWRA, RWRB):
    """Forearm axes ``(T, 3, 3)``: Y from the wrist centre to ``EJC``, Z from ulnar to radial styloid."""
    return _frame(EJC - (RWRA + RWRB) / 2, RWRA - RWRB)


def _rot(axis: int, q):
    c, s = jnp.cos(q), jnp.sin(q)
    o, e = jnp.zeros_like(q), jnp.ones_like(q)
    rows = {
        0: [[e, o, o], [o, c, -s], [o, s, c]],
        1: [[c, o, s], [o, e, o], [-s, o, c]],
    }[axis]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def rot_yxy(a, b, g):
    """``Ry(a) Rx(b) Ry(g)``, ``(..., 3, 3)`` from angles (rad) of shape ``(...)``."""
    return _rot(1, a) @ _rot(0, b) @ _rot(1, g)


def euler_yxy(R):
    """ISB ``Y-X-Y`` angles ``(a, b, g)`` (rad) of ``R = Ry(a) Rx(b) Ry(g)``, ``R (..., 3, 3)``.

    ``b = arccos R[1,1] in [0, pi]``, ``a = atan2(R[0,1], R[2,1])``, ``g = atan2(R[1,0], -R[1,2])``;
    ``a`` and ``g`` are undefined at ``b = 0`` or ``pi`` (gimbal lock).
    """
    b = jnp.arccos(jnp.clip(R[..., 1, 1], -1.0, 1.0))
    return jnp.arctan2(R[..., 0, 1], R[..., 2, 1]), b, jnp.arctan2(R[..., 1, 0], -R[..., 1, 2])


def unwrap_from_first(q):
    """``q (T,)`` (rad) unwrapped along time, on the ``2 pi`` branch that puts ``q[0]`` in ``(-pi, pi]``."""
    q = jnp.unwrap(q)
    return q - 2 * jnp.pi * jnp.round(q[0] / (2 * jnp.pi))


class DrivelineAngles(NamedTuple):
    """Driveline's throwing-arm angles, each ``(T,)`` in degrees (see the module docstring)."""

    shoulder_angle_x: jnp.ndarray
    shoulder_angle_y: jnp.ndarray
    shoulder_angle_z: jnp.ndarray
    elbow_angle_x: jnp.ndarray


class DrivelineMetrics(NamedTuple):
    """Driveline's point-of-interest metrics: deg/s, deg/s, deg."""

    max_shoulder_internal_rotational_velo: jnp.ndarray
    max_elbow_extension_velo: jnp.ndarray
    max_shoulder_external_rotation: jnp.ndarray


def _check_markers(fn: str, markers) -> int:
    for name in MARKERS:
        if name not in markers:
            raise ValueError(f"{fn}: marker {name!r} missing; expected all of {' '.join(MARKERS)}")
    shapes = {name: jnp.shape(markers[name]) for name in MARKERS}
    T = shapes["C7"][0] if len(shapes["C7"]) == 2 else -1
    for name, s in shapes.items():
        if s != (T, 3):
            raise ValueError(f"{fn}: marker {name!r} has shape {s}, expected (T, 3) like C7 {shapes['C7']}")
    return T


def driveline_angles(markers, rate: float, cutoff_hz: float | None = 20.0, long_axis: str = "t10_c7"):
    """Driveline's shoulder and elbow angles from ``markers`` (name -> ``(T, 3)`` m, right-hander).

    Markers are low-passed at ``cutoff_hz`` (two passes of a 2nd-order Butterworth; ``None`` for
    none) before the frames of the module docstring are built. Returns :class:`DrivelineAngles`.
    """
    _check_markers("driveline_angles", markers)
    X = jnp.stack([jnp.asarray(markers[n], dtype=float) for n in MARKERS], axis=1)
    if cutoff_hz is not None:
        X = signal.filtfilt(X, cutoff_hz, rate, order=2)
    m = dict(zip(MARKERS, jnp.moveaxis(X, 1, 0)))
    Th = thorax_frame(m["C7"], m["CLAV"], m["STRN"], m["T10"], long_axis)
    SJC = m["RSHO"] - 0.17 * jnp.linalg.norm(m["RSHO"] - m["LSHO"], axis=-1, keepdims=True) * Th[..., 1]
    EJC = (m["RELB"] + m["RMELB"]) / 2
    Hu = humerus_frame(SJC, m["RELB"], m["RMELB"])
    Fa = forearm_frame(EJC, m["RWRA"], m["RWRB"])
    a, b, g = euler_yxy(jnp.swapaxes(Th, -1, -2) @ Hu)
    flexion = jnp.arccos(jnp.clip(jnp.sum(Hu[..., 1] * Fa[..., 1], axis=-1), -1.0, 1.0))
    deg = jnp.degrees
    return DrivelineAngles(
        shoulder_angle_x=deg(unwrap_from_first(jnp.pi - a)),
        shoulder_angle_y=deg(b),
        shoulder_angle_z=deg(unwrap_from_first(jnp.pi - g)),
        elbow_angle_x=deg(flexion),
    )


def release_time(hand, rate: float, lag_frames: int = 3):
    """Ball-release estimate (s from the first frame): ``lag_frames`` after the peak speed of ``hand (T, 3)``.

    Driveline's own release time falls 2-3 frames after the hand's peak speed (these C3D files have
    no ball marker).
    """
    speed = jnp.linalg.norm(jnp.gradient(jnp.asarray(hand, dtype=float), 1.0 / rate, axis=0), axis=-1)
    return (jnp.argmax(speed) + lag_frames) / rate


def driveline_metrics(
    angles: DrivelineAngles, rate: float, release: float | None = None, window=(-0.25, 0.05)
):
    """Driveline's three arm metrics from ``angles``, over ``release + window`` (s) if ``release`` is given.

    ``release`` in s from the first frame; the default window (0.25 s before to 0.05 s after ball
    release) spans foot plant, maximum external rotation, release and the peak internal-rotation
    rate just after it, and leaves out the follow-through. Without ``release`` the whole trial.
    """
    z, ex = angles.shoulder_angle_z, angles.elbow_angle_x
    t = jnp.arange(z.shape[0]) / rate
    inside = (
        jnp.ones(z.shape, bool)
        if release is None
        else (t >= release + window[0]) & (t <= release + window[1])
    )
    dt = 1.0 / rate
    return DrivelineMetrics(
        max_shoulder_internal_rotational_velo=-jnp.min(jnp.where(inside, jnp.gradient(z, dt), jnp.inf)),
        max_elbow_extension_velo=-jnp.min(jnp.where(inside, jnp.gradient(ex, dt), jnp.inf)),
        max_shoulder_external_rotation=jnp.max(jnp.where(inside, z, -jnp.inf)),
    )
