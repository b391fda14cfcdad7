"""Induced acceleration analysis and the decomposition of the velocity-dependent torque (Hirashima 2008,
Eqs. 4-7), one frame each (no batch axis; ``vmap`` over frames).

Seed convention ``M(q) qdd = tau + V(q, qd) + g(q)`` (:mod:`jaxthrow.dynamics`). Every solve with ``M`` is
one tree-sparse ``L^T D L`` factorization shared by all right-hand sides; ``M^-1`` is never formed.

The decomposition groups the model's 1-DOF joints into anatomical segments and joints: the massive bodies
(those carrying a :class:`~jaxthrow.model.Segment`) of a serial chain, in chain order, are segments
``0 .. n-1``; anatomical joint ``i`` is the run of 1-DOF joints from segment ``i-1``'s body (the base for
``i = 0``) to segment ``i``'s body. Segments that share a body (the hand and the ball) are one segment: their
total mass, centre of mass and inertia about it. For the 13-DOF model: trunk (with the trunk's 3
translations and 3 rotations as joint 0), upper arm (shoulder), forearm (elbow), hand + ball (wrist).

All vectors in world axes. For segment i (body ``b_i``): angular velocity ``w_i``, centre of mass ``x_i``,
mass ``m_i``, inertia ``I_i`` about ``x_i``; ``O_i`` the origin of ``b_i`` (the joint centre),
``L_i = O_{i+1} - O_i``, ``Lg_i = x_i - O_i``; ``s_k`` the world axis of DOF k. With qdd = 0,

    A_i  = sum_{k in joint i, revolute} w_parent(k) x s_k qd_k      (the joint frame turning)
    B_i  = w_i x (w_i x L_i),  Bg_i = w_i x (w_i x Lg_i),  C_i = w_i x (I_i w_i)

and, with ``Jw_j, Jv_j (3, nq)`` the angular and centre-of-mass Jacobians of segment j,

    V_Ci  = -Jw_i^T C_i
    V_Bgi = -m_i Jv_i^T Bg_i
    V_Bi  = -sum_{j>i} m_j Jv_j^T B_i
    V_Ai  = -sum_{j>=i} [Jw_j^T I_j A_i + m_j Jv_j^T (A_i x (x_j - O_i))]
    V     =  sum_i (V_Ai + V_Bi + V_Bgi + V_Ci)

because segment j's velocity-product angular acceleration is ``sum_{i<=j} A_i`` and that of its centre of
mass ``sum_{k<j} (alpha_k x L_k + B_k) + alpha_j x Lg_j + Bg_j``. This holds exactly when each ``L_i`` is
fixed in body ``b_i``: so prismatic DOFs are allowed only before the first revolute DOF (world-fixed axes,
like the trunk's translations, which then contribute nothing), and within an anatomical joint the DOFs after
its first revolute one must have zero ``joint_position`` (the axes of the joint meet at its centre; checked
at run time with ``eqx.error_if``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..rbd import _guards, _world
from ..rbd import _scalar as sc
from ..rbd import spatial as sp
from ..rbd.dynamics import (
    _bias,
    _crba,
    _lifted,
    _Numbers,
    _placed,
    _solve_columns,
    _vectors,
    bias_terms,
    crba,
    differentiated_as,
    mass_matrix_solve,
)
from ..rbd.kinematics import BaseMotion, ancestor_matrix, outward
from ..rbd.kinematics import frame as world_frame
from ..rbd.model import PRISMATIC, Model

VELOCITY_COMPONENT_NAMES = (
    "A0", "A1", "A2", "A3", "B0", "B1", "B2", "Bg0", "Bg1", "Bg2", "Bg3", "C0", "C1", "C2", "C3",
)  # fmt: skip


def source_names(model: Model) -> tuple[str, ...]:
    """Names of the columns of :func:`induced_accelerations`: ``model.dof_names + ("V", "g")``."""
    return tuple(model.dof_names) + ("V", "g")


@differentiated_as(_world.induced_accelerations)
def induced_accelerations(model: Model, q, qd, tau, base: BaseMotion | None = None):
    """Accelerations induced by each source, ``(nq, nq + 2)`` (Eqs. 4-5).

    Column ``i < nq`` is ``M^-1 e_i tau_i`` (generalized force i), column ``nq`` is ``M^-1 V`` and column
    ``nq + 1`` is ``M^-1 g``; the columns sum to ``forward_dynamics(model, q, qd, tau)``. ``q, qd, tau (nq,)``
    one frame; column names in :func:`source_names`.
    """
    q, qd, tau = _vectors("induced_accelerations", model, q=q, qd=qd, tau=tau)
    qd, tau, base = _lifted(qd, tau, base)
    num, Xup = _placed(model, q)
    return _solve_columns(model, _crba(model, num, Xup), _sources(model, num, Xup, qd, tau, base))


def _sources(model: Model, num: _Numbers, Xup, qd, tau, base):
    """The right-hand sides ``e_i tau_i``, ``V``, ``g`` as lists of scalars (zeros structural; ``qd``,
    ``tau``, ``base`` lifted)."""
    V, g = _bias(model, num, Xup, qd, base)
    unit = [[tau[i] if k == i else sc.ZERO for k in range(model.nq)] for i in range(model.nq)]
    return unit + [V, g]


def velocity_component_names(model: Model) -> tuple[str, ...]:
    """Row names of :func:`velocity_components` for ``model``: ``A0.., B0..B{n-2}, Bg0.., C0..`` for n
    segments (:data:`VELOCITY_COMPONENT_NAMES` for the 13-DOF model's 4)."""
    n = len(_segment_bodies(model, "velocity_component_names"))
    return tuple(f"{c}{i}" for c, m in (("A", n), ("B", n - 1), ("Bg", n), ("C", n)) for i in range(m))


def velocity_components(model: Model, q, qd):
    """The generalized forces ``V_Ai, V_Bi, V_Bgi, V_Ci`` of Eqs. 6-7 (module docstring), ``(4n - 1, nq)``
    for n segments, rows in :func:`velocity_component_names` order (``(15, nq)`` in
    :data:`VELOCITY_COMPONENT_NAMES` order for the 13-DOF model); they sum over the rows to
    ``V = -rnea(q, qd, 0)`` without gravity (fixed base). ``q, qd (nq,)`` one frame. Segments on one body
    count as one: the 13-DOF model's hand segment (row index 3) is the hand together with the ball, their total
    mass, centre of mass and inertia about it (ball released: its mass 0).

    Raises ``ValueError`` for a branching tree, a model without segments or with DOFs beyond the last
    segment's body, and a prismatic DOF after a revolute one; at run time (``eqx.error_if``) where the axes
    of an anatomical joint do not meet (module docstring).
    """
    fn = "velocity_components"
    bodies = _segment_bodies(model, fn)
    q, qd = _vectors(fn, model, q=q, qd=qd)
    fr = world_frame(model, q)
    b = np.array(bodies)
    ns = len(b)

    # Segment kinematics and inertia (segments sharing a body combined by body_inertias), world axes.
    u = fr.Sw * qd[:, None]  # s_k qd_k (zero for a prismatic DOF)
    wk = outward(model, u)  # angular velocity of every body
    wpar = jnp.concatenate([jnp.zeros((1, 3)), wk[:-1]])  # of each DOF's parent (the base at rest)
    mb, hb, Iob = model.body_inertias()
    m, R, O, w = mb[b], fr.R[b], fr.p[b], wk[b]
    c = hb[b] / jnp.where(m > 0, m, 1.0)[:, None]
    Sc = sp.skew(c)
    I = sp.matmul(sp.matmul(R, Iob[b] + m[:, None, None] * sp.matmul(Sc, Sc)), jnp.swapaxes(R, -1, -2))
    x = O + sp.matvec(R, c)

    # The kinematic vectors of Eq. 7.
    joint_of = np.eye(ns)[np.searchsorted(b, np.arange(model.nq))].T  # (ns, nq): DOF k in joint i
    A = jnp.tensordot(joint_of, sp.cross(wpar, u), axes=1)
    L = O[1:] - O[:-1]
    B = sp.cross(w[:-1], sp.cross(w[:-1], L))
    Bg = sp.cross(w, sp.cross(w, x - O))
    C = sp.cross(w, sp.matvec(I, w))

    # Each component as a wrench on every segment j, rows (component, j): force f at x_j, moment n about the
    # world origin; generalized forces Jw_j^T n + Jv_j^T f = sum over the DOFs k that move j of Sw_k.n + Sv_k.f.
    eye = np.eye(ns)[..., None]
    on = np.triu(np.ones((ns, ns)))[..., None]  # j >= i
    fA = on * m[None, :, None] * sp.cross(A[:, None], x[None] - O[:, None])
    nA = on * sp.matvec(I[None], A[:, None])
    fB = (on - eye)[:-1] * m[None, :, None] * B[:, None]
    fBg = eye * (m[:, None] * Bg)[:, None]
    f = jnp.concatenate([fA, fB, fBg, jnp.zeros((ns, ns, 3))])
    n = jnp.concatenate([nA, jnp.zeros((2 * ns - 1, ns, 3)), eye * C[:, None]]) + sp.cross(x[None], f)
    P = ancestor_matrix(model)[b]  # (ns, nq): DOF k moves segment j
    V = -jnp.einsum("jk,rjk->rk", P, n @ fr.Sw.T + f @ fr.Sv.T)
    return _check_offsets(model, bodies, V)


def component_accelerations(model: Model, q, qd):
    """``M^-1 V_c`` for each row of :func:`velocity_components`, ``(4n - 1, nq)`` (one factorization);
    the rows sum to the ``V`` column of :func:`induced_accelerations`."""
    return mass_matrix_solve(model, q, velocity_components(model, q, qd).T).T


def _columns(x):
    """The rows of an array ``(k, nq)`` as lists of scalars (right-hand sides)."""
    return [[x[r, i] for i in range(x.shape[1])] for r in range(x.shape[0])]


def _segment_bodies(model: Model, fn: str) -> tuple[int, ...]:
    """The bodies that carry segments, in chain order; ``ValueError`` where the decomposition is undefined."""
    if model.parents != tuple(range(-1, model.nq - 1)):
        k = next(i for i, p in enumerate(model.parents) if p != i - 1)
        raise ValueError(
            f"{fn}: the model is a branching tree (joint {model.dof_names[k]!r} hangs from "
            f"{'the base' if model.parents[k] < 0 else repr(model.dof_names[model.parents[k]])}, not from the "
            "joint before it); the decomposition needs a serial chain of segments"
        )
    if not model.segment_body:
        raise ValueError(f"{fn}: the model has no segments")
    bodies = tuple(sorted(set(model.segment_body)))
    if bodies[-1] != model.nq - 1:
        raise ValueError(
            f"{fn}: joints after {model.dof_names[bodies[-1]]!r} move no segment (the chain must end on a "
            "segment's body)"
        )
    revolute = np.cumsum([t != PRISMATIC for t in model.joint_types])
    bad = [n for n, t, r in zip(model.dof_names, model.joint_types, revolute) if t == PRISMATIC and r > 0]
    if bad:
        raise ValueError(
            f"{fn}: prismatic joint {bad[0]!r} follows a revolute one; the decomposition allows prismatic "
            "DOFs only before the first revolute DOF (world-fixed axes)"
        )
    return bodies


def _check_offsets(model: Model, bodies, x):
    """Run-time check that the axes of each anatomical joint meet at its centre (see the module docstring)."""
    start = (0,) + tuple(k + 1 for k in bodies[:-1])
    after_first = []
    for s, e in zip(start, bodies):
        rev = [k for k in range(s, e + 1) if model.joint_types[k] != PRISMATIC]
        after_first += rev[1:]
    if not after_first:
        return x
    off = jnp.abs(model.joint_position[np.array(after_first)]).max()
    return _guards.error_if(
        x,
        off > 0.0,
        "velocity_components: a DOF after the first revolute DOF of an anatomical joint has a nonzero "
        "joint_position; the decomposition needs each joint's axes to meet at its centre",
    )


def induced_and_component_accelerations(model: Model, q, qd, tau):
    """:func:`induced_accelerations`, :func:`velocity_components` and :func:`component_accelerations` of one
    frame together, ``(nq, nq + 2)``, ``(4n - 1, nq)``, ``(4n - 1, nq)``, with one factorization and one solve
    for all ``nq + 2 + 4n - 1`` right-hand sides (fixed base).
    """
    q, qd, tau = _vectors("induced_and_component_accelerations", model, q=q, qd=qd, tau=tau)
    vc = velocity_components(model, q, qd)
    x = _induced_and_component(model, q, qd, tau, vc)
    return x[:, : model.nq + 2], vc, x[:, model.nq + 2 :].T


@differentiated_as(_world.induced_and_component_accelerations)
def _induced_and_component(model: Model, q, qd, tau, vc):
    """``M^-1 [diag(tau), V, g, vc^T]`` with one factorization (fixed base)."""
    qd, tau, vc = _lifted(qd, tau, vc)
    num, Xup = _placed(model, q)
    columns = _sources(model, num, Xup, qd, tau, None) + _columns(vc)
    return _solve_columns(model, _crba(model, num, Xup), columns)


def prescribed_accelerations(
    model: Model, q, qd, qdd, tau, vc, prescribed: tuple[int, ...], solve=jnp.linalg.solve
):
    """Induced accelerations with the DOFs ``prescribed`` moved as measured, a kinematic constraint (as a joint held
    by ligaments and bone is), not driven by their generalized forces. For the other DOFs ``a``,

        M_aa qdd_a = tau_a + V_a + g_a - M_ap qdd_p,

    so ``ia (nq, nq + 2)`` (the columns of :func:`induced_accelerations`) has in column ``p`` the acceleration the
    prescribed motion induces, ``-M_aa^-1 M_ap qdd_p``, and in row ``p`` only ``qdd_p`` (in column ``p``); and the
    velocity components' accelerations ``(4n - 1, nq)``, ``M_aa^-1 vc_a``, 0 in the prescribed rows. The columns
    still sum to ``qdd`` where ``tau`` is the inverse dynamics of ``qdd``; with no prescribed motion (``qd_p =
    qdd_p = 0``) rows ``a`` are the induced accelerations of the model with those DOFs locked. ``vc``: the
    frame's :func:`velocity_components` ``(4n - 1, nq)``, or None (no components: ``None`` in their place). ``solve(A,
    B)``: ``A^-1 B`` (a caller that differentiates may give its own rule). Returns ``(ia, component
    accelerations)``."""
    nq = model.nq
    p = np.asarray(prescribed, dtype=int)
    a = np.setdiff1d(np.arange(nq), p)
    M = crba(model, q)
    V, g = bias_terms(model, q, qd)
    Maa, Map = M[a][:, a], M[a][:, p]
    parts = [jnp.diag(tau[a]), V[a, None], g[a, None], -Map * qdd[p][None, :]]
    x = solve(Maa, jnp.concatenate(parts + ([] if vc is None else [vc[:, a].T]), axis=1))
    na, n_p = len(a), len(p)
    ia = jnp.zeros((nq, nq + 2), dtype=x.dtype)
    ia = ia.at[np.ix_(a, a)].set(x[:, :na]).at[a, nq].set(x[:, na]).at[a, nq + 1].set(x[:, na + 1])
    ia = ia.at[np.ix_(a, p)].set(x[:, na + 2 : na + 2 + n_p]).at[p, p].set(qdd[p])
    if vc is None:
        return ia, None
    return ia, jnp.zeros(vc.shape, dtype=x.dtype).at[:, a].set(x[:, na + 2 + n_p :].T)
