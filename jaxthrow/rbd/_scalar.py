"""Scalar form of the spatial algebra, for the recursive dynamics algorithms, and :func:`pack`.

A 3-vector is a tuple of three scalars, a 3x3 matrix a tuple of three rows; a scalar is a JAX
array that holds one frame's value (lifted, below; ``(B, 2)`` under ``vmap``, so that every
operation is elementwise over the batch, which XLA vectorizes), a constant of the model (shape
``()``), or a Python float: a number known at trace time, folded by the helpers; ``0.0`` is a structural
zero that they skip (a base at rest, a zero right-hand side, an axis's zero component) and ``1.0`` and
``-1.0`` a factor they drop, so no operation is spent on them.

XLA on the CPU has no multi-output loop fusion: a graph of elementwise operations with many
outputs (RNEA's ``nq`` torques) becomes one fused loop per output, each recomputing every shared
value (all of the outward recursion, for each torque). :func:`pack` routes the outputs through one
variadic reduction, which XLA emits as a single loop that computes each shared value once; the
algorithms compute on :func:`lift`-ed inputs so that XLA fuses all of them, however many outputs
share a value. Measured here (jax 0.10.2, 2 cores, 13-DOF model, 100,000 states): RNEA 2.6 M
frames/s against 0.54 M unpacked; the mass matrix 0.81 M against 0.70 M packed (unlifted) in groups of
15, in ``lax.map`` over chunks of 5,000 states.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

ZERO = 0.0


def is_zero(x) -> bool:
    return isinstance(x, float) and x == 0.0


def _lax(op, a, b):
    """``op(a, b)`` by the lax primitive where both are arrays of one type (cheaper to trace than jnp's
    promotion, which the thousands of scalar operations of an unrolled algorithm would each pay)."""
    if isinstance(a, jax.Array) and isinstance(b, jax.Array) and a.dtype == b.dtype and a.shape == b.shape:
        return op(a, b)
    return {lax.add: jnp.add, lax.sub: jnp.subtract, lax.mul: jnp.multiply}[op](a, b)


def is_const(x) -> bool:
    """A Python float: a number known when the algorithm is traced (structural zero, unit, model entry)."""
    return isinstance(x, float)


def add(a, b):
    if is_zero(a):
        return b
    if is_zero(b):
        return a
    return a + b if is_const(a) and is_const(b) else _lax(lax.add, a, b)


def neg(a):
    return ZERO if is_zero(a) else -a


def sub(a, b):
    if is_zero(b):
        return a
    if is_const(a) and is_const(b):
        return a - b
    return neg(b) if is_zero(a) else _lax(lax.sub, a, b)


def mul(a, b):
    if is_zero(a) or is_zero(b):
        return ZERO
    if is_const(a) and is_const(b):
        return a * b
    for x, c in ((a, b), (b, a)):
        if is_const(c) and c in (1.0, -1.0):
            return x if c == 1.0 else neg(x)
    return _lax(lax.mul, a, b)


def vadd(x, y):
    return tuple(add(a, b) for a, b in zip(x, y))


def vsub(x, y):
    return tuple(sub(a, b) for a, b in zip(x, y))


def vscale(x, s):
    return tuple(mul(a, s) for a in x)


def dot(x, y):
    out = ZERO
    for a, b in zip(x, y):
        out = add(out, mul(a, b))
    return out


def cross(x, y):
    return (
        sub(mul(x[1], y[2]), mul(x[2], y[1])),
        sub(mul(x[2], y[0]), mul(x[0], y[2])),
        sub(mul(x[0], y[1]), mul(x[1], y[0])),
    )


def matvec(R, x):
    """``R @ x``."""
    return tuple(dot(row, x) for row in R)


def rmatvec(R, x):
    """``R.T @ x``."""
    return tuple(dot((R[0][j], R[1][j], R[2][j]), x) for j in range(3))


def matmul(A, B):
    return tuple(tuple(dot(row, (B[0][j], B[1][j], B[2][j])) for j in range(3)) for row in A)


def vector(x):
    """An array ``(3,)`` as a 3-vector."""
    return (x[0], x[1], x[2])


def matrix(A):
    """An array ``(3, 3)`` as a 3x3 matrix."""
    return tuple((A[i, 0], A[i, 1], A[i, 2]) for i in range(3))


ZEROS = (ZERO, ZERO, ZERO)


def xmotion(R, p, w, v):
    """A motion vector ``(w, v)`` from a parent's coordinates to those of a child placed at ``(R, p)``:
    ``(R^T w, R^T (v + w x p))``."""
    return rmatvec(R, w), rmatvec(R, vadd(v, cross(w, p)))


def xforce(R, p, n, f):
    """A force ``(n, f)`` (moment about the child's origin) from a child's coordinates to its parent's:
    ``(R n + p x R f, R f)``."""
    fp = matvec(R, f)
    return vadd(matvec(R, n), cross(p, fp)), fp


def crm(w, v, mw, mv):
    """``(w, v) x (mw, mv)``."""
    return cross(w, mw), vadd(cross(w, mv), cross(v, mw))


def crf(w, v, n, f):
    """``(w, v) x* (n, f)``."""
    return vadd(cross(w, n), cross(v, f)), cross(w, f)


def inertia_apply(m, h, I, w, v):
    """Spatial inertia ``(m, h = m c, I about the origin)`` times a motion: ``(I w + h x v, m v - h x w)``."""
    return vadd(matvec(I, w), cross(h, v)), vsub(vscale(v, m), cross(h, w))


_RECIP_SEED = 0x7FDE623822FC16E6


@jax.custom_jvp
def recip(x):
    """``1 / x`` for ``x > 0`` (NaN otherwise) by four Newton steps ``y (2 - x y)`` from a bit-level seed
    (relative error 5 %, then 1 ulp). XLA does not fuse a division into several consumers (it counts as
    expensive), so each division would end the fused loop and every consumer recompute all before it."""
    x = jnp.asarray(x, float)
    y = lax.bitcast_convert_type(jnp.int64(_RECIP_SEED) - lax.bitcast_convert_type(x, jnp.int64), x.dtype)
    for _ in range(4):
        y = y * (2.0 - x * y)
    return jnp.where(x > 0, y, jnp.nan)


@recip.defjvp
def _recip_jvp(primals, tangents):
    y = recip(*primals)
    return y, -y * y * tangents[0]


LANES = 2


def lift(x):
    """``x`` with a trailing lane axis of :data:`LANES` equal copies, for the scalar algorithms' inputs.

    XLA counts a value used by ``k`` outputs of a fusion through ``k`` broadcasts as ``k`` emissions and
    refuses to fuse it past 15 (``kAllowedCodeDuplication``, ``fusion_node_indexing_evaluation.cc``), so
    packing ``(B,)`` values (each broadcast to the reduced axis) splits an algorithm with many outputs
    into several loops that each recompute what they share. Computed on lifted values, every operation
    has the shape of the reduction's operands and nothing is counted twice: one loop for all outputs.
    The copies are a ``select`` on an ``iota`` that XLA does not fold (a plain broadcast it would sink
    past the arithmetic); LLVM sees them equal, hoists the arithmetic out of the lane loop and
    vectorizes over the frames, so each frame is computed once.
    """
    x = jnp.asarray(x, float)
    lane = lax.broadcasted_iota(jnp.int32, x.shape + (LANES,), x.ndim)
    return jnp.where(lane < LANES, jnp.broadcast_to(x[..., None], lane.shape), 0.0)


@jax.custom_jvp
def pack(*xs):
    """The scalars ``xs`` (lifted, :func:`lift`, or constants of shape ``()``) without their lane axis,
    computed as one variadic reduction over it, which XLA emits as a single loop: every output of an
    algorithm in one pack. Differentiates as the identity."""
    xs = jnp.broadcast_arrays(*(jnp.asarray(x, float) for x in xs))
    if xs[0].ndim == 0:
        xs = [jnp.broadcast_to(x, (LANES,)) for x in xs]
    out = lax.reduce(tuple(xs), (0.0,) * len(xs), _last, (xs[0].ndim - 1,))
    return tuple(out)


def _last(a, b):
    # The lanes are equal, so the last one is the value. A ``max`` here kept LLVM from removing the lane loop
    # (its accumulators), and the whole fused kernel ran on scalars, not vectors. Module level: lax.reduce
    # caches its compiled reduction by this function's identity.
    return b


@pack.defjvp
def _pack_jvp(primals, tangents):
    shape = jnp.broadcast_shapes(*map(jnp.shape, primals))
    unlift = (lambda t: jnp.broadcast_to(t, shape)[..., 0]) if shape else (lambda t: t)
    return pack(*primals), tuple(unlift(t).astype(float) for t in tangents)
