"""The derivatives of the dynamics: the same algorithms as :mod:`jaxthrow.dynamics`, in world coordinates and
vectorized over the joints, which XLA differentiates and compiles well.

:mod:`jaxthrow.dynamics` runs the unrolled scalar algorithms forward and takes its derivatives (forward and
reverse mode) from these: differentiating the unrolled loops gives graphs of hundreds of thousands of scalar
operations that XLA takes minutes (and gigabytes) to compile. The tests check the two against each other
(``test_derivative_path_matches``) and these derivatives against finite differences of the scalar functions.

Sign convention (Hirashima 2008, Eq. 2): ``M(q) qdd = tau + V(q, qd) + g(q)``, so
``rnea(q, qd, qdd) = M qdd - V - g``, ``V = -rnea(q, qd, 0)`` without gravity,
``g = -rnea(q, 0, 0)`` with gravity only. With a prescribed base motion, ``V`` holds the
base-velocity products and ``g`` gravity together with the base's acceleration (see
:func:`bias_terms`).

The algorithms are Featherstone's in absolute (world) coordinates (RBDA Section 5.3): velocities
and accelerations accumulate outward along the tree, forces inward over each subtree; both
accumulations are products with the tree's static ancestor matrix (``kinematics.outward`` and
``kinematics.inward``), so each algorithm is a few array operations over all joints at once.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import spatial as sp
from .kinematics import BaseMotion, Frame, ancestor_matrix, inward, motion, to_body, to_world
from .kinematics import frame as world_frame
from .model import Model

FRAMES = ("distal", "proximal", "world")


class JointLoads(NamedTuple):
    """Force and moment ``(nq, 3)`` that the parent body exerts on the subtree of each joint,
    about the joint's origin (the joint centre), in the frame asked for."""

    force: jnp.ndarray
    moment: jnp.ndarray


def check_fext(fn, f_ext, nq):
    if f_ext is None:
        return None
    f_ext = jnp.asarray(f_ext)
    if f_ext.shape != (nq, 6):
        raise ValueError(
            f"{fn}: argument 'f_ext' has shape {f_ext.shape}, expected ({nq}, 6): per body "
            "[moment about its origin; force], in the body's frame"
        )
    return f_ext


def _inverse(
    model: Model, fr: Frame, qd, qdd, base, *, base_velocity=True, base_accel=True, gravity=True, f_ext=None
):
    """World-frame RNEA on a prepared :class:`Frame`. Returns ``tau (nq,)`` and the subtree forces
    ``(n, f) (nq, 3)`` (about the world origin) transmitted across each joint.

    ``f_i = I_i a_i + v_i x* I_i v_i - f_ext_i``; ``F_i = sum_{j >= i} f_j``; ``tau_i = S_i . F_i``.
    Gravity enters as an upward acceleration of the base, ``a_0 - g``.
    """
    (w, v), (dw, dv) = motion(model, fr, qd, qdd, base, base_velocity, base_accel)
    if gravity:
        dv = dv - model.gravity
    # Each body's inertia acts in its own frame (constant there); forces go back to world coordinates.
    m, h, Io = model.body_inertias()
    (w, v), (dw, dv) = to_body(fr, w, v), to_body(fr, dw, dv)
    Iaw, Iav = sp.inertia_apply(m, h, Io, dw, dv)
    bw, bv = sp.crf(w, v, *sp.inertia_apply(m, h, Io, w, v))
    n, f = Iaw + bw, Iav + bv
    if f_ext is not None:
        n, f = n - f_ext[:, :3], f - f_ext[:, 3:]
    n, f = to_world(fr, n, f)
    n, f = inward(model, n), inward(model, f)
    return sp.dot(fr.Sw, n) + sp.dot(fr.Sv, f), n, f


def rnea(model: Model, q, qd, qdd, f_ext=None, base: BaseMotion | None = None, gravity: bool = True):
    """As :func:`jaxthrow.dynamics.rnea` (arguments checked there)."""
    return _inverse(model, world_frame(model, q, base), qd, qdd, base, gravity=gravity, f_ext=f_ext)[0]


def joint_loads(
    model: Model, q, qd, qdd, f_ext=None, base: BaseMotion | None = None, frame: str = "distal"
) -> JointLoads:
    """As :func:`jaxthrow.dynamics.joint_loads` (arguments checked there)."""
    fr = world_frame(model, q, base)
    _, n, f = _inverse(model, fr, qd, qdd, base, f_ext=f_ext)
    n = n - sp.cross(fr.p, f)  # about each joint centre
    if frame == "world":
        return JointLoads(f, n)
    if frame == "distal":
        R = fr.R
    else:
        Rb = jnp.eye(3) if base is None else base.rotation
        R = jnp.concatenate([Rb[None], fr.R])[jnp.asarray(model.parents) + 1]
    return JointLoads(sp.rmatvec(R, f), sp.rmatvec(R, n))


def _crba(model: Model, fr: Frame):
    m, h, I = sp.inertia_to_world(fr.R, fr.p, *model.body_inertias())
    m, h, I = inward(model, m), inward(model, h), inward(model, I)
    Fn, Ff = sp.inertia_apply(m, h, I, fr.Sw, fr.Sv)
    G = fr.Sw @ Fn.T + fr.Sv @ Ff.T  # G[j, i] = S_j . IC_i S_i
    L = jnp.asarray(ancestor_matrix(model)) * G.T  # M[i, j] for j on the path to i
    return L + L.T - jnp.diag(jnp.diag(L))


def crba(model: Model, q):
    """As :func:`jaxthrow.dynamics.crba` (arguments checked there)."""
    return _crba(model, world_frame(model, q))


def _bias(model, fr, qd, base):
    V = -_inverse(model, fr, qd, None, base, base_accel=False, gravity=False)[0]
    g = -_inverse(model, fr, None, None, base, base_velocity=False)[0]
    return V, g


def bias_terms(model: Model, q, qd, base: BaseMotion | None = None):
    """As :func:`jaxthrow.dynamics.bias_terms` (arguments checked there)."""
    return _bias(model, world_frame(model, q, base), qd, base)


def _solve(M, rhs):
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(M), rhs)


def _sources(model: Model, fr: Frame, qd, tau, base):
    """The right-hand sides ``[diag(tau), V, g]`` of the induced accelerations, ``(nq, nq + 2)``."""
    V, g = _bias(model, fr, qd, base)
    return jnp.concatenate([jnp.diag(tau), V[:, None], g[:, None]], axis=1)


def mass_matrix_solve(model: Model, q, rhs):
    return _solve(crba(model, q), rhs)


def induced_and_component_accelerations(model: Model, q, qd, tau, vc):
    """``M^-1 [diag(tau), V, g, vc^T]`` with one factorization (fixed base)."""
    fr = world_frame(model, q)
    return _solve(_crba(model, fr), jnp.concatenate([_sources(model, fr, qd, tau, None), vc.T], axis=1))


def induced_accelerations(model: Model, q, qd, tau, base: BaseMotion | None = None):
    fr = world_frame(model, q, base)
    return _solve(_crba(model, fr), _sources(model, fr, qd, tau, base))


def forward_dynamics(model: Model, q, qd, tau, base: BaseMotion | None = None):
    """As :func:`jaxthrow.dynamics.forward_dynamics` (arguments checked there)."""
    fr = world_frame(model, q, base)
    Vg = -_inverse(model, fr, qd, None, base)[0]  # V + g = -rnea(q, qd, 0) in one pass
    return _solve(_crba(model, fr), tau + Vg)
