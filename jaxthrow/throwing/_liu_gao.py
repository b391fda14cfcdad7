"""The 7-DOF arm of Liu & Gao (upper arm, forearm, hand) on a moving trunk.

Frames. The base (parent ``-1``) is the trunk frame O0X0Y0Z0 placed at the shoulder centre; its
motion is a :class:`~jaxthrow.kinematics.BaseMotion`. Its axes are those of the trunk of
:func:`jaxthrow.models.hirashima2008`: X0 forward (toward the target), Y0 to the thrower's left,
Z0 up along the trunk. Every body frame is aligned with the trunk frame at ``q = 0``, which is the
pose: right arm abducted 90 deg in the frontal plane, elbow and wrist straight (upper arm, forearm
and hand along -Y0, lateral), palm forward (+X0), thumb up (+Z0) — the zero pose of the 13-DOF
model. So Y is the long axis of every segment (proximal -> distal along -Y), Z the flexion axis and
X the ab/adduction axis, which is what the paper's Table 1 assigns: internal/external rotation
about Y1 and Y2, flexion/extension about Z1, Z2 and Z3, ab/adduction about X1 and X3.

DOFs in chain order q1..q7 (Table 1), each a rotation about an axis of the frame that carries it:

=====  ============  ==========================================  ==================================
q      name          positive                                    axis
=====  ============  ==========================================  ==================================
q1     shoulder_AA   adduction (arm moves down)                  X of the trunk
q2     shoulder_IE   internal rotation                           Y, after q1
q3     shoulder_FE   horizontal flexion (arm moves forward)      Z1 of the upper arm, after q2
q4     elbow_PS      pronation (forearm rotation)                Y1 of the upper arm, at the elbow
q5     elbow_FE      flexion                                     Z2 of the forearm, after q4
q6     wrist_UR      ulnar deviation (hand ab/adduction)         X of the forearm, at the wrist
q7     wrist_FE      flexion (toward the palm)                   Z3 of the hand, after q6
=====  ============  ==========================================  ==================================

The shoulder is the body-fixed X-Y-Z sequence ``R1 = Rx(q1) Ry(q2) Rz(q3)``: it is the sequence
whose upper-arm angular velocity in the upper-arm frame is the paper's pseudo-velocities
``u1..u3 - w0(1)``, ``Omega_1(1) = (qd1 c2 c3 + qd2 s3, -qd1 c2 s3 + qd2 c3, qd1 s2 + qd3)``
(:func:`jaxthrow.kane.liu_gao_speeds`). It locks at ``cos q2 = 0``: ``q2 = +-90 deg`` of (Euler)
internal rotation, which a throw passes through; ``qd`` from ``u`` is singular there, the torques
in the u-coordinates are not. The DOF order q4 before q5 (and q6 before q7) makes the elbow
``Ry(q4) Rz(q5)``: q4 turns the forearm about the upper arm's long axis, which is the forearm's
long axis while the elbow is straight (``q5 = 0``); the wrist is ``Rx(q6) Rz(q7)``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..rbd import spatial as sp
from ..rbd.kinematics import BaseMotion, check_vector, forward_kinematics
from ..rbd.model import REVOLUTE, Joint, Model, Point, Segment
from .bsip import Table, limb_segment, load_table

LIU_GAO_DOFS = ("shoulder_AA", "shoulder_IE", "shoulder_FE", "elbow_PS", "elbow_FE", "wrist_UR", "wrist_FE")
BALL_MASS = 0.145


def liu_gao(
    body_mass: float = 88.0,
    upper_arm_length: float = 0.30,
    forearm_length: float = 0.27,
    hand_length: float = 0.09,
    ball_mass: float | None = BALL_MASS,
    ball_offset=(0.03, -0.10, 0.0),
    gravity=(0.0, 0.0, -9.80665),
    bsip="de_leva",
    sex: str = "male",
) -> Model:
    """The 7-DOF arm of Liu & Gao for a right-handed thrower (frames in the module docstring).

    Lengths in metres: upper arm shoulder -> elbow, forearm elbow -> wrist centre, hand wrist centre
    -> MP (third metacarpophalangeal). ``ball_mass=None`` leaves the ball (a point mass at
    ``ball_offset`` in the hand frame) out. Defaults: the arm of ``hirashima2008()`` (88 kg adult
    pitcher). Segment parameters from the body-segment table ``bsip`` for ``sex``, scaled exactly as in
    :func:`jaxthrow.models.hirashima2008` (same endpoint definitions). Named points ``SHO, ELB, WR, MP``. The
    trunk's motion is given at run time by a ``BaseMotion``.
    """
    for name, x in (
        ("upper_arm_length", upper_arm_length),
        ("forearm_length", forearm_length),
        ("hand_length", hand_length),
        ("body_mass", body_mass),
    ):
        if not np.isfinite(x) or x <= 0:
            raise ValueError(f"liu_gao: {name} = {x}, expected a finite value > 0")
    X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
    n = LIU_GAO_DOFS
    joints = [
        Joint(n[0], None, REVOLUTE, X),
        Joint(n[1], n[0], REVOLUTE, Y),
        Joint(n[2], n[1], REVOLUTE, Z),
        Joint(n[3], n[2], REVOLUTE, Y, (0.0, -upper_arm_length, 0.0)),
        Joint(n[4], n[3], REVOLUTE, Z),
        Joint(n[5], n[4], REVOLUTE, X, (0.0, -forearm_length, 0.0)),
        Joint(n[6], n[5], REVOLUTE, Z),
    ]
    table = bsip if isinstance(bsip, Table) else load_table(bsip)
    lengths = {"upper_arm": upper_arm_length, "forearm": forearm_length, "hand": hand_length}
    segments = [
        limb_segment(table, s, b, sex, body_mass, lengths[s], (0.0, 0.0, 0.0), (0.0, -1.0, 0.0))
        for s, b in (("upper_arm", n[2]), ("forearm", n[4]), ("hand", n[6]))
    ]
    if ball_mass is not None:
        segments.append(Segment("ball", n[6], ball_mass, ball_offset, np.zeros((3, 3))))
    points = [
        Point("SHO", n[2]),
        Point("ELB", n[4]),
        Point("WR", n[6]),
        Point("MP", n[6], (0.0, -hand_length, 0.0)),
    ]
    return Model.build(joints, segments, points, gravity)


def liu_gao_from_hirashima(model13: Model, q, qd, qdd) -> tuple[Model, BaseMotion]:
    """The 7-DOF arm with the geometry and segments of a ``hirashima2008()`` model, and the trunk's
    motion at the shoulder in the 13-DOF state ``q, qd, qdd (13,)``.

    The arm copies, as arrays (differentiable): the elbow and wrist joint placements, the masses,
    CoMs and inertias of ``upper_arm``, ``forearm``, ``hand`` (and ``ball`` if present), the MP
    offset and gravity. The base is the ``shoulder_FE`` joint frame on the trunk body (``trunk_LR``):
    ``R = R_t R_s``, ``p = p_t + R_t s``, ``w = R_t w_t``, ``v = R_t (v_t + w_t x s)``,
    ``dw = R_t dw_t`` and the classical acceleration ``a = R_t (dv_t + dw_t x s + w_t x (v_t + w_t x s))``
    from the body-frame spatial motion ``(w_t, v_t, dw_t, dv_t)`` of the trunk, with ``(R_s, s)`` the
    shoulder joint's placement. Both models put the arm frames at the same zero pose when the 13-DOF
    arm joints have identity joint rotations, as in ``hirashima2008()``.

    There is no joint-angle map between the two: the 13-DOF elbow ``Rz(EF) Ry(PS)`` and wrist
    ``Rz(FE) Rx(UR)`` reach other orientations than ``Ry(q4) Rz(q5)`` and ``Rx(q6) Rz(q7)``, so a
    13-DOF arm pose is a 7-DOF one only where ``elbow_PS = wrist_UR = 0`` (then ``q4 = q6 = 0``,
    ``q5 = elbow_EF``, ``q7 = wrist_FE``, and q1..q3 are the X-Y-Z angles of the upper arm in the trunk).
    """
    fn = "liu_gao_from_hirashima"
    q, qd, qdd = (check_vector(fn, a, x, model13.nq) for a, x in (("q", q), ("qd", qd), ("qdd", qdd)))
    t, sh = model13.dof_index("trunk_LR"), model13.dof_index("shoulder_FE")
    el, wr = model13.dof_index("elbow_EF"), model13.dof_index("wrist_FE")
    segs = ("upper_arm", "forearm", "hand") + (("ball",) if "ball" in model13.segment_names else ())
    idx = jnp.array([model13.segment_index(s) for s in segs])
    mp = model13.marker_offset[model13.marker_index("MP")]
    arm = liu_gao(ball_mass=BALL_MASS if "ball" in segs else None)
    i7 = jnp.array([arm.dof_index("elbow_PS"), arm.dof_index("wrist_UR")])
    arm = eqx.tree_at(
        lambda m: (
            m.joint_position,
            m.joint_rotation,
            m.segment_mass,
            m.segment_com,
            m.segment_inertia,
            m.marker_offset,
            m.gravity,
        ),
        arm,
        (
            arm.joint_position.at[i7].set(model13.joint_position[jnp.array([el, wr])]),
            arm.joint_rotation.at[i7].set(model13.joint_rotation[jnp.array([el, wr])]),
            model13.segment_mass[idx],
            model13.segment_com[idx],
            model13.segment_inertia[idx],
            arm.marker_offset.at[arm.marker_index("MP")].set(mp),
            model13.gravity,
        ),
    )
    k = forward_kinematics(model13, q, qd, qdd)
    Rt, Rs, s = k.R[t], model13.joint_rotation[sh], model13.joint_position[sh]
    w, dw = k.w[t], k.dw[t]
    v = k.v[t] + sp.cross(w, s)
    a = k.dv[t] + sp.cross(dw, s) + sp.cross(w, v)
    base = BaseMotion(
        rotation=sp.matmul(Rt, Rs),
        position=k.p[t] + sp.matvec(Rt, s),
        angular_velocity=sp.matvec(Rt, w),
        linear_velocity=sp.matvec(Rt, v),
        angular_acceleration=sp.matvec(Rt, dw),
        linear_acceleration=sp.matvec(Rt, a),
    )
    return arm, base
