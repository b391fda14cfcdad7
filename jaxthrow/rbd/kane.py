"""Kane's method for any model on a (possibly moving) base, with generalized speeds of one's choice.

Generalized speeds ``u = W(q) qd + w (nq,)`` (``W (nq, nq)`` invertible, ``w`` from the base's
motion). All vectors in world coordinates. For body ``b`` with angular velocity ``omega_b`` and each
segment ``s`` (mass ``m_s``, inertia ``I_s`` about its CoM, on body ``b``) with CoM velocity
``v_s``, the partial angular velocities ``Omega_b,r = d omega_b / d u_r`` and partial velocities
``V_s,r = d v_s / d u_r`` are taken by ``jax.jacfwd`` through ``qd = W^-1 (u - w)``, and the
accelerations ``alpha_b``, ``a_s`` as time derivatives of the velocities by ``jax.jvp``. Then

    F_r  =  sum_s m_s g . V_s,r  +  sum_b (n_b . Omega_b,r + f_b . V_o,b,r)      (gravity, f_ext)
    F*_r = -sum_s [ m_s a_s . V_s,r + (I_s alpha_b + omega_b x I_s omega_b) . Omega_b,r ]

and the joint forces ``tau`` conjugate to ``u`` satisfy ``tau + F + F* = 0``. A torque ``tau_qd``
about the joint axes contributes ``W^-T tau_qd`` to ``F``, so ``tau_qd = W^T tau``, which equals
:func:`jaxthrow.rnea` on the same base. With the paper's pseudo-velocities
(:func:`liu_gao_speeds`) ``tau[:3]`` is the moment the trunk exerts on the arm at the shoulder, in
the upper-arm frame.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..throwing._liu_gao import LIU_GAO_DOFS
from . import spatial as sp
from .dynamics import check_fext
from .kinematics import BaseMotion, check_vector, forward_kinematics
from .model import Model


class Speeds(NamedTuple):
    """Generalized speeds ``u = W qd + w``: ``W (nq, nq)``, ``w (nq,)``, at one state."""

    W: jnp.ndarray
    w: jnp.ndarray


SpeedsFn = Callable[[Model, jnp.ndarray, BaseMotion | None], Speeds]


class KaneForces(NamedTuple):
    """Kane's terms at one state, all ``(nq,)`` in the u-coordinates unless said otherwise.

    ``u`` the generalized speeds, ``W (nq, nq)`` their matrix, ``active`` F_r (gravity and external
    wrenches, no joint forces), ``inertia`` F*_r, ``tau = -(F + F*)`` the joint forces.
    """

    u: jnp.ndarray
    W: jnp.ndarray
    active: jnp.ndarray
    inertia: jnp.ndarray
    tau: jnp.ndarray

    @property
    def tau_qd(self):
        """The joint forces in the qd-coordinates, ``W^T tau`` (what :func:`jaxthrow.rnea` returns)."""
        return self.W.T @ self.tau


def joint_rates(model: Model, q, base: BaseMotion | None = None) -> Speeds:
    """``u = qd``."""
    return Speeds(jnp.eye(model.nq), jnp.zeros(model.nq))


def liu_gao_speeds(model: Model, q, base: BaseMotion | None = None) -> Speeds:
    """The pseudo-velocities of Liu & Gao for the 7-DOF arm of :func:`jaxthrow.models.liu_gao`.

    ``u1..u3`` are the upper arm's angular velocity in the upper-arm frame, ``w0(1) + Omega_1(1)``:

        u1 = w0x* + qd1 c2 c3 + qd2 s3
        u2 = w0y* - qd1 c2 s3 + qd2 c3
        u3 = w0z* + qd1 s2 + qd3
        uj = qdj  (j = 4..7)

    with ``ci = cos qi``, ``si = sin qi`` and ``w0* = R1^T R0^T w0`` the trunk's angular velocity
    ``w0`` (world) in the upper-arm frame (``R0`` the base rotation, ``R1`` the upper arm in it).
    ``W`` is singular at ``cos q2 = 0``.
    """
    if model.dof_names != LIU_GAO_DOFS:
        raise ValueError(
            f"liu_gao_speeds: model has DOFs {model.dof_names}, expected the 7-DOF arm of "
            f"liu_gao() with DOFs {LIU_GAO_DOFS}"
        )
    q = check_vector("liu_gao_speeds", "q", q, model.nq)
    c2, s2, c3, s3 = jnp.cos(q[1]), jnp.sin(q[1]), jnp.cos(q[2]), jnp.sin(q[2])
    z, o = jnp.zeros(()), jnp.ones(())
    Ws = jnp.array([[c2 * c3, s3, z], [-c2 * s3, c3, z], [s2, z, o]])
    W = jnp.eye(7).at[:3, :3].set(Ws)
    if base is None:
        return Speeds(W, jnp.zeros(7))
    R1 = forward_kinematics(model, q).R[2]
    w0 = sp.rmatvec(R1, sp.rmatvec(base.rotation, base.angular_velocity))
    return Speeds(W, jnp.concatenate([w0, jnp.zeros(4)]))


def qd_from_u(speeds: Speeds, u):
    """The kinematic equations ``qd = W^-1 (u - w)`` (the paper's ``qd_r = qd(u_r, q_r)``)."""
    return jnp.linalg.solve(speeds.W, u - speeds.w)


def _velocities(model: Model, q, qd, base: BaseMotion):
    """World angular velocity of every body ``(nq, 3)``, velocity of every body origin ``(nq, 3)``
    and of every segment's CoM ``(ns, 3)``."""
    k = forward_kinematics(model, q, qd, base=base)
    omega = jnp.einsum("bij,bj->bi", k.R, k.w)
    v_o = jnp.einsum("bij,bj->bi", k.R, k.v)
    b = np.asarray(model.segment_body, dtype=int)
    v_c = jnp.einsum("sij,sj->si", k.R[b], k.v[b] + jnp.cross(k.w[b], model.segment_com))
    return omega, v_o, v_c


def _base_rate(base: BaseMotion) -> BaseMotion:
    """Time derivative of the base's pose and velocity: ``(w x R, v, dw, a)`` (accelerations unused)."""
    return BaseMotion(
        rotation=sp.skew(base.angular_velocity) @ base.rotation,
        position=base.linear_velocity,
        angular_velocity=base.angular_acceleration,
        linear_velocity=base.linear_acceleration,
        angular_acceleration=jnp.zeros(3),
        linear_acceleration=jnp.zeros(3),
    )


def torques(
    model: Model,
    q,
    qd,
    qdd,
    speeds: Speeds | SpeedsFn = joint_rates,
    base: BaseMotion | None = None,
    f_ext=None,
    gravity: bool = True,
) -> KaneForces:
    """Joint forces by Kane's method (module docstring), one frame: ``q, qd, qdd (nq,)``.

    ``speeds``: ``(W, w)`` at this state (a :class:`Speeds`) or a function ``(model, q, base) -> Speeds``
    (:func:`joint_rates`, :func:`liu_gao_speeds`). ``base``: the prescribed base motion (default:
    the fixed world). ``f_ext (nq, 6)``: external wrench on each body, ``[moment about the body
    origin; force]`` in the body's frame, as in :func:`jaxthrow.rnea`. ``gravity=False`` drops
    ``model.gravity``. ``result.tau_qd`` equals ``rnea(model, q, qd, qdd, f_ext, base, gravity)``.
    """
    nq = model.nq
    q, qd, qdd = (check_vector("kane.torques", a, x, nq) for a, x in (("q", q), ("qd", qd), ("qdd", qdd)))
    f_ext = check_fext("kane.torques", f_ext, nq)
    s = speeds(model, q, base) if callable(speeds) else Speeds(*speeds)
    if jnp.shape(s.W) != (nq, nq) or jnp.shape(s.w) != (nq,):
        raise ValueError(
            f"kane.torques: argument 'speeds' gives W {jnp.shape(s.W)} and w {jnp.shape(s.w)}, "
            f"expected ({nq}, {nq}) and ({nq},)"
        )
    b = BaseMotion() if base is None else base
    u = s.W @ qd + s.w

    Om, Vo, Vc = jax.jacfwd(lambda u: _velocities(model, q, qd_from_u(s, u), b))(u)
    (omega, _, _), (alpha, _, a_c) = jax.jvp(
        lambda q, qd, b: _velocities(model, q, qd, b), (q, qd, b), (qd, qdd, _base_rate(b))
    )

    Rb = forward_kinematics(model, q, base=b).R
    sb = np.asarray(model.segment_body, dtype=int)
    R = Rb[sb]
    m = model.segment_mass
    I = jnp.einsum("sij,sjk,slk->sil", R, model.segment_inertia, R)
    w_s, al_s = omega[sb], alpha[sb]
    moment = jnp.einsum("sij,sj->si", I, al_s) + jnp.cross(w_s, jnp.einsum("sij,sj->si", I, w_s))
    inertia = -(jnp.einsum("s,si,sir->r", m, a_c, Vc) + jnp.einsum("si,sir->r", moment, Om[sb]))

    active = jnp.zeros(nq)
    if gravity:
        active = active + jnp.einsum("s,i,sir->r", m, model.gravity, Vc)
    if f_ext is not None:
        n_w = jnp.einsum("bij,bj->bi", Rb, f_ext[:, :3])
        f_w = jnp.einsum("bij,bj->bi", Rb, f_ext[:, 3:])
        active = active + jnp.einsum("bi,bir->r", n_w, Om) + jnp.einsum("bi,bir->r", f_w, Vo)
    return KaneForces(u, s.W, active, inertia, -(active + inertia))
