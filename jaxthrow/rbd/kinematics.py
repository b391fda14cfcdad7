"""Forward kinematics of one frame: poses, spatial velocities and accelerations, points, Jacobians.

All functions take one frame (no batch axis); ``jax.vmap`` them over frames and trials. The
outward composition of poses is the only sequential step (unrolled for a serial chain, a
``lax.scan`` over the joints of a tree); everything after it is vectorized over the joints with
the tree's static ancestor matrix: ``v_i = sum_{j <= i} S_j qd_j`` (``j <= i``: j on the path from
the base to i). The dynamics unroll Featherstone's loops on scalars instead (:mod:`jaxthrow.dynamics`)
and take their derivatives from this vectorized form (:mod:`jaxthrow._world`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import spatial as sp
from .model import PRISMATIC, Model


class BaseMotion(eqx.Module):
    """Prescribed motion of the base (the frame that joints with parent ``-1`` hang from).

    All in world coordinates: ``rotation`` (3, 3) and ``position`` (3,) of the base frame,
    ``angular_velocity``, ``linear_velocity`` (of the base origin), ``angular_acceleration`` and
    ``linear_acceleration`` (classical, of the base origin). The default is the fixed world.
    For the 7-DOF arm the base is the trunk, placed at the shoulder.
    """

    rotation: jnp.ndarray = eqx.field(default_factory=lambda: jnp.eye(3), converter=jnp.asarray)
    position: jnp.ndarray = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    angular_velocity: jnp.ndarray = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    linear_velocity: jnp.ndarray = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    angular_acceleration: jnp.ndarray = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)
    linear_acceleration: jnp.ndarray = eqx.field(default_factory=lambda: jnp.zeros(3), converter=jnp.asarray)

    def spatial(self):
        """Base velocity ``(w, v)`` and spatial acceleration ``(dw, dv)`` in world Plücker coordinates.

        ``v = v_b - w x p_b`` (the base point at the world origin); ``dv = a_b - dw x p_b - w x v_b``.
        """
        w, dw, p = self.angular_velocity, self.angular_acceleration, self.position
        v = self.linear_velocity - sp.cross(w, p)
        dv = self.linear_acceleration - sp.cross(dw, p) - sp.cross(w, self.linear_velocity)
        return (w, v), (dw, dv)


class Kinematics(NamedTuple):
    """World poses of every body frame and their body-frame spatial motion.

    ``R (nq, 3, 3)``, ``p (nq, 3)``: orientation and origin of body i in the world.
    ``w, v (nq, 3)``: spatial velocity of body i in its own coordinates (angular; linear at its origin).
    ``dw, dv (nq, 3)``: spatial acceleration, same frame (``dv`` is Featherstone's spatial
    acceleration; the classical acceleration of the body origin is ``dv + w x v``).
    """

    R: jnp.ndarray
    p: jnp.ndarray
    w: jnp.ndarray
    v: jnp.ndarray
    dw: jnp.ndarray
    dv: jnp.ndarray


class Frame(NamedTuple):
    """World-frame quantities of one configuration, shared by the dynamics algorithms.

    ``R, p``: body poses; ``Sw, Sv (nq, 3)``: joint motion axes in world Plücker coordinates.
    """

    R: jnp.ndarray
    p: jnp.ndarray
    Sw: jnp.ndarray
    Sv: jnp.ndarray


def check_vector(fn: str, arg: str, x, n: int):
    """Trace-time shape check of one frame's argument; a ``ValueError`` that names it."""
    x = jnp.asarray(x)
    if x.shape != (n,):
        raise ValueError(
            f"{fn}: argument {arg!r} has shape {x.shape}, expected ({n},) (one frame; vmap over frames)"
        )
    return x


@functools.lru_cache(maxsize=256)
def _ancestors(parents: tuple[int, ...]) -> np.ndarray:
    A = np.zeros((len(parents), len(parents)))
    for i in range(len(parents)):
        j = i
        while j >= 0:
            A[i, j] = 1.0
            j = parents[j]
    return A


def ancestor_matrix(model: Model) -> np.ndarray:
    """``A[i, j] = 1`` where joint j is on the path from the base to joint i (inclusive)."""
    return _ancestors(model.parents)


def outward(model: Model, x):
    """``sum_{j <= i} x_j`` for every joint i (accumulate along the paths from the base)."""
    return jnp.tensordot(ancestor_matrix(model), x, axes=1)


def inward(model: Model, x):
    """``sum_{j >= i} x_j`` for every joint i (accumulate over each joint's subtree)."""
    return jnp.tensordot(ancestor_matrix(model).T, x, axes=1)


def _prismatic(model: Model) -> np.ndarray:
    return np.array([t == PRISMATIC for t in model.joint_types], dtype=np.float64)


def joint_transforms(model: Model, q):
    """Placement ``(R, p)`` of every body in its parent's frame at ``q``: ``(nq, 3, 3), (nq, 3)``.

    ``R = R0 Rot(a, q) = c (R0 - C) + s R0 [a]x + C`` with ``C = R0 a a^T`` (Rodrigues, with the
    q-independent products formed once per model); ``p = p0 + R0 a q`` for a prismatic joint.
    """
    P = _prismatic(model)
    a, R0, p0 = model.joint_axis, model.joint_rotation, model.joint_position
    C = sp.matmul(R0, a[:, :, None] * a[:, None, :])
    Ra = sp.matmul(R0, sp.skew(a))
    th = q * (1.0 - P)
    c, s = jnp.cos(th)[:, None, None], jnp.sin(th)[:, None, None]
    return c * (R0 - C) + s * Ra + C, p0 + sp.matvec(R0, a) * (q * P)[:, None]


def _compose(carry, x):
    """One outward step of a tree: body i's world pose from its parent's (slot k) and its placement."""
    Ra, pa = carry
    i, k, R, p = x
    return (Ra.at[i + 1].set(sp.matmul(Ra[k], R)), pa.at[i + 1].set(pa[k] + sp.matvec(Ra[k], p))), None


def world_poses(model: Model, q, base: BaseMotion | None = None):
    """World pose ``(R (nq, 3, 3), p (nq, 3))`` of every body: ``X_i = X_parent(i) X_J(q_i)``."""
    q = check_vector("world_poses", "q", q, model.nq)
    Rl, pl = joint_transforms(model, q)
    Rb = jnp.eye(3) if base is None else base.rotation
    pb = jnp.zeros(3) if base is None else base.position
    if model.parents == tuple(range(-1, model.nq - 1)):  # a serial chain: unrolled
        R, p = [Rb], [pb]
        for i in range(model.nq):
            R.append(sp.matmul(R[-1], Rl[i]))
            p.append(p[-1] + sp.matvec(R[-2], pl[i]))
        return jnp.stack(R[1:]), jnp.stack(p[1:])
    # A tree: slot 0 holds the base, slot i + 1 body i.
    slot = jnp.asarray(np.array(model.parents) + 1)
    carry = (jnp.zeros((model.nq + 1, 3, 3)).at[0].set(Rb), jnp.zeros((model.nq + 1, 3)).at[0].set(pb))
    (Ra, pa), _ = jax.lax.scan(_compose, carry, (jnp.arange(model.nq), slot, Rl, pl))
    return Ra[1:], pa[1:]


def frame(model: Model, q, base: BaseMotion | None = None) -> Frame:
    """Poses and world motion axes at ``q``."""
    R, p = world_poses(model, q, base)
    a = sp.matvec(R, model.joint_axis)
    P = _prismatic(model)[:, None]
    Sw = a * (1.0 - P)
    return Frame(R, p, Sw, a * P + sp.cross(p, Sw))


def motion(
    model: Model,
    fr: Frame,
    qd,
    qdd,
    base: BaseMotion | None,
    base_velocity: bool = True,
    base_accel: bool = True,
):
    """World spatial velocities ``(w, v)`` and accelerations ``(dw, dv)`` of every body (nq, 3) each.

    ``v_i = v_0 + sum_{j <= i} S_j qd_j``; ``a_i = a_0 + sum_{j <= i} (S_j qdd_j + v_j x S_j qd_j)``.
    ``qd`` or ``qdd`` may be None (zero); ``base_velocity=False`` and ``base_accel=False`` drop the
    base's velocity and acceleration.
    """
    z = jnp.zeros(3)
    (w0, v0), (dw0, dv0) = ((z, z), (z, z)) if base is None else base.spatial()
    if not base_velocity:
        w0, v0 = z, z
    if not base_accel:
        dw0, dv0 = z, z
    zeros = jnp.zeros((model.nq, 3))
    w, v, cw, cv = w0 + zeros, v0 + zeros, zeros, zeros
    if qd is not None:
        jw, jv = fr.Sw * qd[:, None], fr.Sv * qd[:, None]
        w, v = w + outward(model, jw), v + outward(model, jv)
        cw, cv = sp.crm(w, v, jw, jv)
    if qdd is not None:
        cw, cv = cw + fr.Sw * qdd[:, None], cv + fr.Sv * qdd[:, None]
    dw, dv = dw0 + outward(model, cw), dv0 + outward(model, cv)
    return (w, v), (dw, dv)


def forward_kinematics(model: Model, q, qd=None, qdd=None, base: BaseMotion | None = None) -> Kinematics:
    """Poses, spatial velocities and spatial accelerations of every body (no gravity term)."""
    nq = model.nq
    q = check_vector("forward_kinematics", "q", q, nq)
    qd = None if qd is None else check_vector("forward_kinematics", "qd", qd, nq)
    qdd = None if qdd is None else check_vector("forward_kinematics", "qdd", qdd, nq)
    fr = frame(model, q, base)
    (w, v), (dw, dv) = motion(model, fr, qd, qdd, base)
    w, v = to_body(fr, w, v)
    dw, dv = to_body(fr, dw, dv)
    return Kinematics(fr.R, fr.p, w, v, dw, dv)


def to_body(fr: Frame, w, v):
    """World Plücker motion vectors ``(nq, 3)`` -> each body's coordinates at its origin."""
    return sp.rmatvec(fr.R, w), sp.rmatvec(fr.R, sp.point_velocity(w, v, fr.p))


def to_world(fr: Frame, n, f):
    """Forces in each body's coordinates about its origin -> world Plücker (about the world origin)."""
    fw = sp.matvec(fr.R, f)
    return sp.matvec(fr.R, n) + sp.cross(fr.p, fw), fw


def marker_positions(model: Model, q, base: BaseMotion | None = None):
    """World positions ``(n_markers, 3)`` of the model's named points, in ``model.marker_names`` order."""
    R, p = world_poses(model, q, base)
    b = np.array(model.marker_body, dtype=int)
    return p[b] + sp.matvec(R[b], model.marker_offset)


def segment_jacobian(model: Model, q, body: int, base: BaseMotion | None = None):
    """World-frame Jacobian ``(6, nq)`` of body ``body``: rows 0-2 angular velocity, 3-5 the linear
    velocity of the body's origin, ``[w; v] = J qd`` (base at rest)."""
    return _jacobian(model, q, body, jnp.zeros(3), base)


def point_jacobian(model: Model, q, body: int, offset, base: BaseMotion | None = None):
    """World-frame Jacobian ``(3, nq)`` of the point at ``offset`` (body coordinates) on ``body``."""
    return _jacobian(model, q, body, jnp.asarray(offset), base)[3:]


def _jacobian(model, q, body, offset, base):
    q = check_vector("jacobian", "q", q, model.nq)
    fr = frame(model, q, base)
    x = fr.p[body] + sp.matvec(fr.R[body], offset)
    on_path = ancestor_matrix(model)[body][:, None]
    return jnp.concatenate([fr.Sw * on_path, sp.point_velocity(fr.Sw, fr.Sv, x) * on_path], axis=1).T
