"""Inverse and forward dynamics of one frame: RNEA, CRBA, the seed-convention terms, joint loads.

Sign convention (Hirashima 2008, Eq. 2): ``M(q) qdd = tau + V(q, qd) + g(q)``, so
``rnea(q, qd, qdd) = M qdd - V - g``, ``V = -rnea(q, qd, 0)`` without gravity,
``g = -rnea(q, 0, 0)`` with gravity only. With a prescribed base motion, ``V`` holds the
base-velocity products and ``g`` gravity together with the base's acceleration (see
:func:`bias_terms`).

The algorithms are Featherstone's (RBDA Tables 5.1 and 6.2, 6.3), in body coordinates, with his two
loops over the static tree unrolled: outward, ``v_i = Xup_i v_parent + S_i qd_i``,
``a_i = Xup_i a_parent + S_i qdd_i + v_i x S_i qd_i``, ``f_i = I_i a_i + v_i x* I_i v_i``; inward,
``tau_i = S_i . f_i``, ``f_parent += Xup_i^T f_i`` (and ``IC_parent += Xup_i^T IC_i Xup_i`` for the
mass matrix). Every quantity is a tuple of scalars (:mod:`jaxthrow._scalar`), so under ``vmap`` each
operation is elementwise over the frames, and each algorithm's outputs are fused into one loop: its
inputs are lifted (:func:`_lifted`) and its outputs packed once (:func:`_stack`).

The public functions take their derivatives from the world-frame path (:func:`differentiated_as`). A caller
that integrates many frames in sequence (the re-simulation's adjoint, :mod:`jaxthrow.simulate`) takes the
forward dynamics' vector-Jacobian product from the scalar algorithms instead (:func:`_forward_vjp_scalars`:
reverse mode through the RNEA, on lifted scalars, fused with the caller's own arithmetic).

Body ``i``'s coordinates: its frame at ``q_i``, ``Xup_i = (R_i, p_i)`` its placement in the parent's
(``R_i`` its axes, ``p_i`` its origin, in the parent's coordinates; model docstring). Motion vectors
``(w, v)``: angular velocity and the linear velocity of the body point at the frame's origin; forces
``(n, f)``: moment about the origin and force.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import functools
import inspect
import weakref

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _guards, _world
from . import _scalar as s
from ._world import FRAMES, JointLoads, check_fext
from .kinematics import BaseMotion, check_vector
from .model import PRISMATIC, Model


def differentiated_as(slow):
    """Decorator: the function computes its values itself, compiled (``jax.jit``), and takes its derivatives
    (``jvp``, hence ``grad``, ``vjp``, ``jacfwd``) from ``slow``, a function of the same signature and value.

    The scalar algorithms below are fast forward; their derivatives, traced through the unrolled loops, make
    graphs that XLA takes minutes and gigabytes to compile. ``slow`` (:mod:`jaxthrow._world`) computes the
    same quantities vectorized over the joints, which XLA differentiates well. Run op by op, the thousands of
    scalar operations would take seconds per call; under an outer ``jit`` this one is inlined. ``str``,
    ``bool`` and None arguments are static, and so is the model's :func:`structure` where its numbers are
    known (not traced): the fast function is traced with them at hand (:class:`_Numbers`).
    """

    def wrap(fast):
        signature = inspect.signature(fast)

        @functools.partial(jax.jit, static_argnames=("static", "known", "check"))
        def run(dynamic, static, known, check):
            keys, static = list(dynamic), dict(static)

            def call(fn, *xs):
                return fn(**dict(zip(keys, xs)), **static)

            def fast_call(*xs):
                with _setting(_KNOWN, known):
                    return call(fast, *xs)

            g = jax.custom_jvp(fast_call)
            g.defjvp(lambda xs, ts: (fast_call(*xs), jax.jvp(lambda *ys: call(slow, *ys), xs, ts)[1]))
            return _checked(g(*dynamic.values()), dynamic["model"], known, check, fast.__name__)

        @functools.wraps(fast)
        def f(*args, **kwargs):
            bound = signature.bind(*args, **kwargs).arguments
            static = tuple((k, v) for k, v in bound.items() if v is None or isinstance(v, (str, bool)))
            names = {k for k, _ in static}
            known, check = _structure_for(bound["model"])
            return run({k: v for k, v in bound.items() if k not in names}, static, known, check)

        return f

    return wrap


def _numbers(model: Model) -> dict:
    """The model's numbers that the scalar algorithms use, as arrays: the joint axes, placements and the
    q-independent parts of each joint's rotation (:func:`_Xup`), the body inertias and gravity."""
    a, R0 = model.joint_axis, model.joint_rotation
    C = R0 @ (a[:, :, None] * a[:, None, :])
    m, h, I = model.body_inertias()
    return {
        "axis": a,
        "p0": model.joint_position,
        "R0": R0,
        "R0a": (R0 @ a[:, :, None])[..., 0],
        "C": C,
        "D": R0 - C,
        "Ra": jnp.cross(R0, a[:, None, :]),  # R0 [a]x, row by row: (R0 [a]x)_r = R0_r x a
        "m": m,
        "h": h,
        "I": I,
        "gravity": model.gravity,
    }


_numbers_jit = jax.jit(_numbers)  # for structure(): one call per model, not dozens of eager operations
_KNOWN = contextvars.ContextVar("known", default=None)
_ASSUMED = contextvars.ContextVar("assumed", default=None)
_STRUCTURES: dict = {}
_DISAGREES = (
    "{}: the model's numbers differ from the structure assumed for it (dynamics.assume_structure): an entry "
    "assumed to be 0, 1 or -1 is not"
)


def structure(model: Model):
    """Which of the model's numbers (:func:`_numbers`) are exactly 0, 1 or -1: for each array, a tuple over
    its entries of that value or None; None for a traced model (inside ``jit`` with the model an argument,
    under ``vmap`` over models, under differentiation with respect to it).

    Static (a compilation key), so the scalar algorithms are traced with those entries as Python floats,
    which :mod:`jaxthrow._scalar` folds: the throwing model's joint axes are coordinate axes, its placements
    and centres of mass mostly on one axis, its inertias diagonal: of its 757 entries, 599 are 0 and 130
    are ±1. Models that share the structure (subjects scaled from one template) share the compiled code.
    """
    leaves = jax.tree_util.tree_leaves(model)
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        return None
    cached = _STRUCTURES.get(id(model))
    if cached is not None and cached[0]() is model:
        return cached[1]
    with jax.ensure_compile_time_eval():
        arrays = jax.device_get(_numbers_jit(model))
    known = tuple(
        (name, tuple(x if x in (0.0, 1.0, -1.0) else None for x in v.ravel().tolist()))
        for name, v in arrays.items()
    )
    key = id(model)
    _STRUCTURES[key] = (weakref.ref(model, lambda _: _STRUCTURES.pop(key, None)), known)
    return known


def common_structure(models) -> tuple | None:
    """The :func:`structure` all of ``models`` share: an entry known where it has the same value in all, ``-0.0``
    written as ``0.0`` (equal, but another ``repr``: the structure keys compiled programs, and a subject whose
    calibrated rotations held ``-0.0`` where another's held ``0.0`` compiled a program of its own)."""
    known = [structure(m) for m in models]
    if not known or any(k is None for k in known):
        return None
    merged = []
    for parts in zip(*known):
        name, first = parts[0]
        if any(n != name or len(c) != len(first) for n, c in parts):
            return None
        same = tuple(
            x + 0.0 if x is not None and all(c[i] == x for _, c in parts) else None
            for i, x in enumerate(first)
        )
        merged.append((name, same))
    return tuple(merged)


@contextlib.contextmanager
def _setting(var: contextvars.ContextVar, value):
    token = var.set(value)
    try:
        yield
    finally:
        var.reset(token)


@contextlib.contextmanager
def assume_structure(known, models=()):
    """Within, the dynamics functions traced with a traced model (for example under ``vmap`` over subjects'
    models, whose :func:`common_structure` is ``known``) fold its entries as if it were known, where it has
    the shape of ``known``; each call then checks at run time that the model's numbers agree
    (``eqx.error_if``: an error, not a wrong result, where they do not). None assumes nothing.

    ``models``: the models the functions within are called with (traced; e.g. a subject's model, and the same
    with the ball released). Where run-time checks are collected (:func:`jaxthrow._guards.collect`, as the
    pipeline's compiled stages do, so that their programs hold no host callback), they are checked here, once,
    as collected checks (flags that the host raises with the same message), and a call within on a model that
    disagrees all the same returns NaN instead of raising. Elsewhere they are ignored and every call checks."""
    mode = "raise"
    if known is not None and models and _guards.collecting():
        for m in models:
            if _fits(m, known):
                _guards.error_if(None, _disagrees(m, known), _DISAGREES.format("assume_structure"))
        mode = "nan"
    with _setting(_ASSUMED, None if known is None else (known, mode)):
        yield


def _contextual() -> bool:
    """Whether a context changes how the functions here are traced (:func:`assume_structure`, or checks collected
    by :func:`jaxthrow._guards.collect`): a jitted function that calls them must then be traced in its caller's
    program, its own cache of traces does not know the context."""
    return _ASSUMED.get() is not None or _guards.collecting()


def _fits(model: Model, known) -> bool:
    """Whether ``model``'s numbers (:func:`_numbers`) have the shape of the structure ``known``."""
    sizes = {k: int(np.prod(v.shape)) for k, v in jax.eval_shape(_numbers, model).items()}
    return sizes == {k: len(c) for k, c in known}


def _structure_for(model: Model):
    """The structure a function is traced with, and how it is checked: ``None`` (known, or nothing assumed),
    ``"raise"`` (assumed: ``eqx.error_if`` at every call) or ``"nan"`` (assumed, the models checked once by
    :func:`assume_structure`)."""
    known = structure(model)
    assumed = _ASSUMED.get()
    if known is not None or assumed is None:
        return known, None
    assumed, mode = assumed
    if not _fits(model, assumed):
        return None, None
    return assumed, mode


def _checked(out, model: Model, known, check, fn: str):
    """``out`` of the function ``fn`` traced with the assumed structure ``known``, checked as ``check`` says
    (:func:`_structure_for`): an error (``"raise"``) or NaN (``"nan"``) where the model's numbers disagree."""
    if check == "raise":
        return eqx.error_if(out, _disagrees(model, known), _DISAGREES.format(fn))
    if check == "nan":  # checked once by assume_structure(known, models): NaN, not a wrong number
        bad = _disagrees(model, known)
        return jax.tree_util.tree_map(lambda y: jnp.where(bad, jnp.nan, y), out)
    return out


def _disagrees(model: Model, known) -> jax.Array:
    """Whether any of the model's numbers differs from the value ``known`` gives it."""
    bad, known = jnp.zeros((), bool), dict(known)
    for name, x in _numbers(model).items():
        index = [i for i, c in enumerate(known[name]) if c is not None]
        if index:
            value = np.array([known[name][i] for i in index])
            bad = bad | jnp.any(x.ravel()[np.array(index)] != value)
    return bad


class _Numbers:
    """The model's numbers (:func:`_numbers`) as the scalar algorithms take them: an entry that the traced
    function's :func:`structure` knows is a Python float, any other a traced scalar. ``given``: entries given
    instead, ``{name: {flat index: scalar}}`` (lifted inputs of a derivative, :func:`_forward_vjp_numbers`)."""

    def __init__(self, model: Model, given: dict | None = None):
        self.arrays = _numbers(model)
        self.known = dict(_KNOWN.get() or ())
        self.given = given or {}

    def __call__(self, name: str, *index):
        x = self.arrays[name]
        given = self.given.get(name, {}).get(int(np.ravel_multi_index(index, x.shape)))
        if given is not None:
            return given
        known = self.known.get(name)
        value = None if known is None else known[np.ravel_multi_index(index, x.shape)]
        return x[index] if value is None else value

    def replace(self, given: dict) -> _Numbers:
        """These numbers with the entries ``given`` instead."""
        out = copy.copy(self)
        out.given = given
        return out

    def vector(self, name: str, *index):
        return tuple(self(name, *index, r) for r in range(3))

    def matrix(self, name: str, *index):
        return tuple(self.vector(name, *index, r) for r in range(3))


def _vectors(fn, model: Model, **vectors):
    """Each one-frame argument ``(nq,)`` checked (:func:`check_vector`), in the order given."""
    return tuple(check_vector(fn, name, x, model.nq) for name, x in vectors.items())


def _lifted(*xs):
    """Each argument (an array, a :class:`BaseMotion` or None) lifted (:func:`jaxthrow._scalar.lift`)."""
    return tuple(None if x is None else jax.tree_util.tree_map(s.lift, x) for x in xs)


def _Xup(model: Model, num: _Numbers, q):
    """Placement ``(R_i, p_i)`` of every body in its parent's coordinates at ``q`` (lifted, indexable by DOF;
    each joint's sine and cosine are computed in the algorithm's fused loop).

    Revolute: ``R = R0 Rot(a, q) = c (R0 - C) + s R0 [a]x + C`` with ``C = R0 a a^T`` (Rodrigues; the
    q-independent products formed once per model, :func:`_numbers`), ``p = p0``; prismatic: ``R = R0``,
    ``p = p0 + R0 a q``.
    """
    Xup = []
    for i, kind in enumerate(model.joint_types):
        if kind == PRISMATIC:
            p = s.vadd(num.vector("p0", i), s.vscale(num.vector("R0a", i), q[i]))
            Xup.append((num.matrix("R0", i), p))
        else:
            c, sn = jnp.cos(q[i]), jnp.sin(q[i])
            D, Ra, C = num.matrix("D", i), num.matrix("Ra", i), num.matrix("C", i)
            R = tuple(
                tuple(s.add(s.add(s.mul(c, D[r][j]), s.mul(sn, Ra[r][j])), C[r][j]) for j in range(3))
                for r in range(3)
            )
            Xup.append((R, num.vector("p0", i)))
    return Xup


def _placed(model: Model, q):
    """The model's numbers (:class:`_Numbers`) and every body's placement at ``q`` (:func:`_Xup`)."""
    num = _Numbers(model)
    (q,) = _lifted(q)
    return num, _Xup(model, num, q)


def _ancestors(model: Model, i: int) -> list[int]:
    """The joints on the path from joint ``i``'s parent to the base, nearest first."""
    out, j = [], model.parents[i]
    while j >= 0:
        out.append(j)
        j = model.parents[j]
    return out


def _S(model: Model, num: _Numbers, i: int):
    """Motion subspace of joint ``i`` in body ``i``'s coordinates, ``(angular, linear)``."""
    a = num.vector("axis", i)
    return (s.ZEROS, a) if model.joint_types[i] == PRISMATIC else (a, s.ZEROS)


def _base(base: BaseMotion | None, velocity: bool, accel: bool, gravity):
    """The base's velocity and spatial acceleration in its own coordinates; gravity enters as an upward
    acceleration of the base, ``a_0 - g``. ``gravity`` is the world-frame vector or None."""
    v0, a0 = (s.ZEROS, s.ZEROS), (s.ZEROS, s.ZEROS)
    Rb = None if base is None else s.matrix(base.rotation)
    if base is not None and velocity:
        v0 = (s.rmatvec(Rb, s.vector(base.angular_velocity)), s.rmatvec(Rb, s.vector(base.linear_velocity)))
    if base is not None and accel:
        w, vb = s.vector(base.angular_velocity), s.vector(base.linear_velocity)
        dv = s.vsub(s.vector(base.linear_acceleration), s.cross(w, vb))  # spatial: classical minus w x v
        a0 = (s.rmatvec(Rb, s.vector(base.angular_acceleration)), s.rmatvec(Rb, dv))
    if gravity is not None:
        g = s.vector(gravity) if Rb is None else s.rmatvec(Rb, s.vector(gravity))
        a0 = (a0[0], s.vsub(a0[1], g))
    return v0, a0


def _inverse(
    model: Model, num: _Numbers, Xup, qd, qdd, base, *, velocity=True, accel=True, gravity=True, f_ext=None
):
    """RNEA in body coordinates. Returns ``tau`` (a list of nq scalars) and the subtree force ``(n, f)``
    across each joint, about the joint centre in the distal body's coordinates. ``qd``, ``qdd``,
    ``f_ext``, ``base`` lifted; ``qd``, ``qdd`` may be None (zero); ``velocity``, ``accel`` keep the
    base's velocity and acceleration."""
    (w0, v0), (dw0, dv0) = _base(base, velocity, accel, num.vector("gravity") if gravity else None)
    S = [_S(model, num, i) for i in range(model.nq)]
    v, a, f = [], [], []
    for i, k in enumerate(model.parents):
        R, p = Xup[i]
        (wp, vp), (dwp, dvp) = ((w0, v0), (dw0, dv0)) if k < 0 else (v[k], a[k])
        w, vi = s.xmotion(R, p, wp, vp)
        dw, dv = s.xmotion(R, p, dwp, dvp)
        Sw, Sv = S[i]
        if qd is not None:
            jw, jv = s.vscale(Sw, qd[i]), s.vscale(Sv, qd[i])
            w, vi = s.vadd(w, jw), s.vadd(vi, jv)
            cw, cv = s.crm(w, vi, jw, jv)
            dw, dv = s.vadd(dw, cw), s.vadd(dv, cv)
        if qdd is not None:
            dw, dv = s.vadd(dw, s.vscale(Sw, qdd[i])), s.vadd(dv, s.vscale(Sv, qdd[i]))
        v.append((w, vi))
        a.append((dw, dv))
        mi, hi, Ii = num("m", i), num.vector("h", i), num.matrix("I", i)
        Ia = s.inertia_apply(mi, hi, Ii, dw, dv)
        n, fi = s.crf(w, vi, *s.inertia_apply(mi, hi, Ii, w, vi))
        n, fi = s.vadd(Ia[0], n), s.vadd(Ia[1], fi)
        if f_ext is not None:
            n, fi = s.vsub(n, s.vector(f_ext[i, :3])), s.vsub(fi, s.vector(f_ext[i, 3:]))
        f.append((n, fi))
    tau = [None] * model.nq
    for i in reversed(range(model.nq)):
        Sw, Sv = S[i]
        tau[i] = s.add(s.dot(Sw, f[i][0]), s.dot(Sv, f[i][1]))
        k = model.parents[i]
        if k >= 0:
            n, fp = s.xforce(*Xup[i], *f[i])
            f[k] = (s.vadd(f[k][0], n), s.vadd(f[k][1], fp))
    return tau, f


def _stack(xs, shape=None):
    """The scalars ``xs`` as one array, packed together (:func:`jaxthrow._scalar.pack`): a function's
    outputs all go through one call, or each call's loop recomputes what they share."""
    x = jnp.stack(s.pack(*xs))
    return x if shape is None else x.reshape(shape)


@differentiated_as(_world.rnea)
def rnea(model: Model, q, qd, qdd, f_ext=None, base: BaseMotion | None = None, gravity: bool = True):
    """Inverse dynamics ``tau = M(q) qdd - V(q, qd) - g(q) - J^T f_ext``, shape ``(nq,)``.

    ``q, qd, qdd (nq,)`` one frame. ``f_ext (nq, 6)``: external wrench on each body, ``[moment about
    the body origin; force]`` in the body's frame (Pinocchio's ``fext`` convention). ``base``: a
    prescribed base motion (default: fixed world). ``gravity=False`` drops ``model.gravity``.
    """
    q, qd, qdd = _vectors("rnea", model, q=q, qd=qd, qdd=qdd)
    qd, qdd, f_ext, base = _lifted(qd, qdd, check_fext("rnea", f_ext, model.nq), base)
    num, Xup = _placed(model, q)
    return _stack(_inverse(model, num, Xup, qd, qdd, base, gravity=gravity, f_ext=f_ext)[0])


@differentiated_as(_world.joint_loads)
def joint_loads(
    model: Model, q, qd, qdd, f_ext=None, base: BaseMotion | None = None, frame: str = "distal"
) -> JointLoads:
    """The full force and moment transmitted at each joint, about the joint centre.

    For joint i, the load the parent body exerts on the subtree of body i (gravity included). With
    ``frame="distal"`` it is resolved in body i's axes, ``"proximal"`` in the parent body's axes
    (the base's for a root joint), ``"world"`` in world axes. For an anatomical joint split into
    1-DOF joints, the load at its first DOF (e.g. ``elbow_EF``) in the proximal frame gives the
    clinical moments (elbow varus as a moment about the upper arm's axes).
    """
    if frame not in FRAMES:
        raise ValueError(f"joint_loads: argument 'frame' is {frame!r}, expected one of {FRAMES}")
    q, qd, qdd = _vectors("joint_loads", model, q=q, qd=qd, qdd=qdd)
    qd, qdd, f_ext, base = _lifted(qd, qdd, check_fext("joint_loads", f_ext, model.nq), base)
    num, Xup = _placed(model, q)
    _, F = _inverse(model, num, Xup, qd, qdd, base, f_ext=f_ext)
    if frame == "proximal":
        F = [(s.matvec(R, n), s.matvec(R, f)) for (R, _), (n, f) in zip(Xup, F)]
    elif frame == "world":
        Rw = []
        for i, k in enumerate(model.parents):
            Rp = (None if base is None else s.matrix(base.rotation)) if k < 0 else Rw[k]
            Rw.append(Xup[i][0] if Rp is None else s.matmul(Rp, Xup[i][0]))
        F = [(s.matvec(R, n), s.matvec(R, f)) for R, (n, f) in zip(Rw, F)]
    x = _stack([c for n, f in F for c in f + n], (model.nq, 2, 3))
    return JointLoads(x[:, 0], x[:, 1])


def _crba(model: Model, num: _Numbers, Xup):
    """Mass-matrix entries ``{(i, j): M_ij}`` for j on the path from the base to i (j <= i).

    ``IC_i = I_i + sum_children Xup_c^T IC_c Xup_c`` (body coordinates), ``F_i = IC_i S_i``,
    ``M_ii = S_i . F_i``; ``M_ij = S_j . F_i`` for the ancestors j, both in the base's coordinates (one
    transform of ``F_i`` instead of one per ancestor).
    """
    IC = [(num("m", i), num.vector("h", i), num.matrix("I", i)) for i in range(model.nq)]
    S = [_S(model, num, i) for i in range(model.nq)]
    Rb, pb, Sb = [None] * model.nq, [None] * model.nq, [None] * model.nq
    for i, k in enumerate(model.parents):  # each body's pose and motion axis in the base's coordinates
        R, p = Xup[i]
        if k >= 0:
            R, p = s.matmul(Rb[k], R), s.vadd(pb[k], s.matvec(Rb[k], p))
        Rb[i], pb[i] = R, p
        a = s.matvec(R, S[i][0] if model.joint_types[i] != PRISMATIC else S[i][1])
        Sb[i] = (s.ZEROS, a) if model.joint_types[i] == PRISMATIC else (a, s.cross(p, a))
    H = {}
    for i in reversed(range(model.nq)):
        k = model.parents[i]
        if k >= 0:
            IC[k] = jax.tree_util.tree_map(s.add, IC[k], _xinertia(*Xup[i], *IC[i]))
        n, f = s.inertia_apply(*IC[i], *S[i])
        H[i, i] = s.add(s.dot(S[i][0], n), s.dot(S[i][1], f))
        n, f = s.xforce(Rb[i], pb[i], n, f)
        for j in _ancestors(model, i):
            H[i, j] = s.add(s.dot(Sb[j][0], n), s.dot(Sb[j][1], f))
    return H


def _xinertia(R, p, m, h, I):
    """Inertia ``(m, h, I)`` of a child placed at ``(R, p)``, from its coordinates to its parent's.

    ``h' = R h + m p``; ``I' = R I R^T - ([p]x [R h]x + [R h]x [p]x) - m [p]x^2``, with
    ``[a]x [b]x = b a^T - (a . b) 1``.
    """
    hR = s.matvec(R, h)
    RIRt = s.matmul(s.matmul(R, I), tuple(zip(*R)))
    trace = s.add(s.mul(2.0, s.dot(p, hR)), s.mul(m, s.dot(p, p)))  # (2 p.Rh + m p.p) on the diagonal

    def shift(r, c):
        x = s.add(s.add(s.mul(hR[r], p[c]), s.mul(p[r], hR[c])), s.mul(m, s.mul(p[r], p[c])))
        return s.sub(x, trace) if r == c else x

    Ip = tuple(tuple(s.sub(RIRt[r][c], shift(r, c)) for c in range(3)) for r in range(3))
    return m, s.vadd(hR, s.vscale(p, m)), Ip


def _matrix(model: Model, H):
    """The symmetric ``(nq, nq)`` array of the entries ``H[i, j]`` (zero off the tree's paths)."""
    nq = model.nq
    vals = dict(zip(H, s.pack(*H.values())))
    zero = jnp.zeros_like(vals[0, 0])
    return jnp.stack(
        [vals.get((i, j), vals.get((j, i), zero)) for i in range(nq) for j in range(nq)]
    ).reshape(nq, nq)


@differentiated_as(_world.crba)
def crba(model: Model, q):
    """Joint-space mass matrix ``M(q) (nq, nq)`` by the composite-rigid-body algorithm.

    ``IC_i = sum_{j >= i} I_j``; ``M_ij = S_j . IC_i S_i`` for j on the path from the base to i, and
    ``M_ji = M_ij``; zero elsewhere (branch-induced sparsity).
    """
    q = check_vector("crba", "q", q, model.nq)
    return _matrix(model, _crba(model, *_placed(model, q)))


def _ltdl(model: Model, H):
    """Featherstone's ``M = L^T D L`` factorization (RBDA Table 6.3): L unit lower triangular with the
    sparsity of the tree (``L_ij`` for j an ancestor of i). Returns ``L`` (a dict) and ``1 / D`` (a list).
    """
    H = dict(H)
    Dinv = [None] * model.nq
    for k in reversed(range(model.nq)):
        anc = _ancestors(model, k)
        Dinv[k] = s.recip(H[k, k])
        for i in anc:
            H[k, i] = s.mul(H[k, i], Dinv[k])
        for n, i in enumerate(anc):  # H_ij -= L_ki D_k L_kj for j = i and its ancestors
            aD = s.mul(H[k, i], H[k, k])
            for j in anc[n:]:
                H[i, j] = s.sub(H[i, j], s.mul(aD, H[k, j]))
    return H, Dinv


def _solve(model: Model, L, Dinv, b):
    """``x = M^-1 b`` from the factors of :func:`_ltdl`: ``L^T y = b``, ``z = y / D``, ``L x = z``.
    ``b`` a list of nq scalars (structural zeros skipped)."""
    x = list(b)
    for i in reversed(range(model.nq)):
        for j in _ancestors(model, i):
            x[j] = s.sub(x[j], s.mul(L[i, j], x[i]))
    x = [s.mul(xi, d) for xi, d in zip(x, Dinv)]
    for i in range(model.nq):
        for j in _ancestors(model, i):
            x[i] = s.sub(x[i], s.mul(L[i, j], x[j]))
    return x


@differentiated_as(_world.mass_matrix_solve)
def mass_matrix_solve(model: Model, q, rhs):
    """``M(q)^-1 rhs`` for ``rhs (nq,)`` or ``(nq, k)``, by the tree-sparse ``L^T D L`` factorization."""
    q = check_vector("mass_matrix_solve", "q", q, model.nq)
    rhs = jnp.asarray(rhs)
    if rhs.ndim not in (1, 2) or rhs.shape[0] != model.nq:
        raise ValueError(
            f"mass_matrix_solve: argument 'rhs' has shape {rhs.shape}, expected ({model.nq},) or ({model.nq}, k)"
        )
    (B,) = _lifted(rhs.reshape(model.nq, -1))
    columns = [[B[i, c] for i in range(model.nq)] for c in range(B.shape[1])]
    x = _solve_columns(model, _crba(model, *_placed(model, q)), columns)
    return x.reshape(rhs.shape)


def _solve_columns(model: Model, H, columns):
    """``M^-1 [b_1 .. b_k]`` as an ``(nq, k)`` array, ``H`` from :func:`_crba`, each ``b`` a list of nq
    scalars (lifted); one factorization, all outputs in one fused loop."""
    L, Dinv = _ltdl(model, H)
    X = [_solve(model, L, Dinv, b) for b in columns]
    return _stack([xi for x in X for xi in x], (len(columns), model.nq)).T


@differentiated_as(_world.bias_terms)
def bias_terms(model: Model, q, qd, base: BaseMotion | None = None):
    """The seed-convention terms ``V(q, qd)`` and ``g(q)``, each ``(nq,)``.

    ``V = -rnea(q, qd, 0)`` without gravity (with a base motion: its velocity products, not its
    acceleration); ``g = -rnea(q, 0, 0)`` with gravity and the base's spatial acceleration (which
    acts on the tree exactly as a uniform field does). RNEA is affine in the accelerations, so
    ``M qdd = tau + V + g`` holds exactly.
    """
    q, qd = _vectors("bias_terms", model, q=q, qd=qd)
    qd, base = _lifted(qd, base)
    V, g = _bias(model, *_placed(model, q), qd, base)
    x = _stack(V + g, (2, model.nq))
    return x[0], x[1]


def _bias(model: Model, num: _Numbers, Xup, qd, base):
    """``V`` and ``g`` as lists of nq scalars (``qd``, ``base`` lifted)."""
    V = _inverse(model, num, Xup, qd, None, base, accel=False, gravity=False)[0]
    g = _inverse(model, num, Xup, None, None, base, velocity=False)[0]
    return [s.neg(t) for t in V], [s.neg(t) for t in g]


@differentiated_as(_world.forward_dynamics)
def forward_dynamics(model: Model, q, qd, tau, base: BaseMotion | None = None):
    """``qdd = M^-1 (tau + V + g)`` by the tree-sparse ``L^T D L`` factorization of ``M``."""
    q, qd, tau = _vectors("forward_dynamics", model, q=q, qd=qd, tau=tau)
    q, qd, tau, base = _lifted(q, qd, tau, base)
    return _stack(_forward(model, _Numbers(model), q, qd, tau, base))


def _forward(model: Model, num: _Numbers, q, qd, tau, base=None):
    """``M^-1 (tau - rnea(q, qd, 0))`` as a list of nq scalars; ``q``, ``qd``, ``tau`` lifted (indexable by DOF),
    ``base`` lifted or None."""
    Xup = _Xup(model, num, q)
    C = _inverse(model, num, Xup, qd, None, base)[0]  # -(V + g) = rnea(q, qd, 0) in one pass
    L, Dinv = _ltdl(model, _crba(model, num, Xup))
    return _solve(model, L, Dinv, [s.sub(tau[i], C[i]) for i in range(model.nq)])


# Forward dynamics for a caller that writes its own derivative rule (the re-simulation's adjoint,
# :mod:`jaxthrow.simulate`): the scalar algorithm traced with a given structure, and its vector-Jacobian product
# by reverse mode through the same scalars, each on lifted scalars so that a caller can put it, with its own
# arithmetic, in one fused loop (:func:`_stack`). The world-frame path's derivatives cost ~50 times the scalar
# forward dynamics per frame, unbatched.


def _fast_numbers(model: Model, known) -> _Numbers:
    """The model's numbers (:class:`_Numbers`) with the structure ``known`` (:func:`structure`; None: nothing
    folded)."""
    with _setting(_KNOWN, known):
        return _Numbers(model)


def _forward_folded(model: Model, known, q, qd, tau):
    """:func:`forward_dynamics` (no base) traced with the structure ``known`` (:func:`structure`; None: nothing
    folded), without a derivative rule: differentiating it goes through the scalar algorithm."""
    q, qd, tau = _lifted(q, qd, tau)
    return _stack(_forward(model, _fast_numbers(model, known), q, qd, tau))


def _forward_vjp_scalars(model: Model, num: _Numbers, q, qd, qdd, ct):
    """The vector-Jacobian product of ``qdd = forward_dynamics(model, q, qd, tau)`` (no base) at its solution
    ``qdd`` with the cotangent ``ct``, with respect to the state and the forces: ``(ct_q, ct_qd, ct_tau)``, lists
    of lifted scalars.

    ``M qdd = tau - C(q, qd)`` and ``rnea(q, qd, qdd) = M qdd + C``, so ``d qdd = M^-1 (d tau - d rnea)`` at fixed
    ``qdd``: ``ct_tau = mu = M^-1 ct`` (``M`` symmetric) and ``(ct_q, ct_qd) = -(d rnea / d(q, qd))^T mu``, by reverse
    mode through the scalar RNEA (the CRBA's and the RNEA's mass matrices are the same function of ``q``)."""
    Xup = _Xup(model, num, q)
    L, Dinv = _ltdl(model, _crba(model, num, Xup))
    mu = _solve(model, L, Dinv, ct)
    tau = lambda q, qd: _inverse(model, num, _Xup(model, num, q), qd, qdd, None)[0]
    _, vjp = jax.vjp(tau, q, qd)
    cq, cqd = vjp([s.neg(m) for m in mu])
    return cq, cqd, mu


def _forward_vjp_numbers(model: Model, known, numbers: dict, values, q, qd, qdd, mu):
    """The cotangents of the model's numbers in the vector-Jacobian product of one frame's forward dynamics (no
    base), at its solution ``qdd``, with ``mu = M^-1 ct`` (the forces' cotangent, :func:`_forward_vjp_scalars`):
    ``-d(mu^T (M qdd + C)) / d theta`` at fixed ``mu``, ``qdd``, for the entries ``theta`` of ``numbers``
    (``{name: flat indices}``, :func:`_numbers_of`) whose values are ``values (n,)``, in that order, ``(n,)``.

    ``M`` is the CRBA's and ``C = rnea(q, qd, 0)`` the RNEA's, as the forward dynamics computes them, so the
    cotangents are exact in every direction (an asymmetric inertia, axes off unit length); reverse mode through
    the scalar algorithms, the entries inputs (lifted, never folded), the other numbers with the structure
    ``known``. One frame of arrays; ``values`` batched with the frames under ``vmap`` (their cotangents then are
    per frame, to be summed)."""
    num = _fast_numbers(model, known)
    q, qd, qdd, mu, values = ([x[i] for i in range(x.shape[0])] for x in _lifted(q, qd, qdd, mu, values))
    keys = [(n, i) for n, index in numbers.items() for i in index]
    given: dict = {}
    for (n, i), x in zip(keys, values):
        given.setdefault(n, {})[i] = x

    def work(given):  # mu^T (M qdd + C)
        nm = num.replace(given)
        Xup = _Xup(model, nm, q)
        C = _inverse(model, nm, Xup, qd, None, None)[0]
        H = _crba(model, nm, Xup)
        out = s.ZERO
        for i in range(model.nq):
            out = s.add(out, s.mul(mu[i], C[i]))
            out = s.add(out, s.mul(H[i, i], s.mul(mu[i], qdd[i])))
            for j in _ancestors(model, i):  # M_ij = M_ji
                out = s.add(out, s.mul(H[i, j], s.add(s.mul(mu[i], qdd[j]), s.mul(mu[j], qdd[i]))))
        return out

    _, vjp = jax.vjp(work, given)
    (cn,) = vjp(s.neg(s.lift(jnp.ones(()))))
    return _stack([cn[n][i] for n, i in keys])


def _number_values(model: Model, numbers: dict):
    """The entries ``numbers`` (``{name: flat indices}``) of the model's numbers, in that order, ``(n,)``."""
    arrays = _numbers(model)
    return jnp.concatenate([jnp.zeros(0)] + [arrays[n].ravel()[np.asarray(i)] for n, i in numbers.items()])


def _scattered(model: Model, numbers: dict, values) -> dict:
    """``values (n,)``, the entries ``{name: flat indices}`` in that order, as a dict of arrays of the numbers'
    shapes (of all numbers, zero elsewhere)."""
    out = {n: jnp.zeros_like(x) for n, x in _numbers(model).items()}
    k = 0
    for n, index in numbers.items():
        out[n] = out[n].ravel().at[np.asarray(index)].set(values[k : k + len(index)]).reshape(out[n].shape)
        k += len(index)
    return out


def _numbers_of(model: Model, leaves) -> dict[str, tuple[int, ...]]:
    """Which of the model's numbers (:func:`_numbers`) depend on its array leaves flagged in ``leaves`` (a pytree
    of bools of the model's structure): for each array of numbers, the flat indices of the entries that do (none:
    absent). The nonzero pattern of the Jacobian at generic values (random, of the model's shapes), so the
    structural zeros (the massless bodies' inertias) are not taken for dependencies, nor an accidental zero."""
    flat, tree = jax.tree_util.tree_flatten(model)
    flags = tuple(bool(f) for f in jax.tree_util.tree_leaves(leaves))
    key = (tree, tuple(np.shape(x) for x in flat), flags)
    if key not in _DEPENDENCIES:
        rng = np.random.default_rng(0)
        wrt = [i for i, f in enumerate(flags) if f]

        def numbers_at(*x):
            leaves = list(generic)
            for i, xi in zip(wrt, x):
                leaves[i] = xi
            return _numbers(tree.unflatten(leaves))

        dep = {}
        with jax.ensure_compile_time_eval():
            generic = [jnp.asarray(rng.uniform(0.5, 1.5, np.shape(x))) for x in flat]
            if wrt:
                J = jax.jacfwd(numbers_at, argnums=tuple(range(len(wrt))))(*(generic[i] for i in wrt))
                for name, parts in J.items():
                    size = int(np.prod(jnp.shape(_numbers(model)[name])))
                    hit = sum(np.abs(np.asarray(j)).reshape(size, -1).sum(axis=1) for j in parts)
                    if np.any(hit):
                        dep[name] = tuple(int(k) for k in np.flatnonzero(hit))
        _DEPENDENCIES[key] = dep
    return _DEPENDENCIES[key]


_DEPENDENCIES: dict = {}
