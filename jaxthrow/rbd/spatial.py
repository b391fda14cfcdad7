"""Spatial algebra in world (absolute) coordinates, on arrays with any leading axes.

Notation, used by every algorithm of the package (Featherstone, *Rigid Body Dynamics Algorithms*,
Sections 2 and 5.3, "RNEA in absolute coordinates"):

- A pose ``(R, p)``: ``R`` (3, 3) the frame's orientation (columns are its axes in world
  coordinates), ``p`` (3,) its origin. A point with body coordinates ``x`` is at ``R x + p``.
- A spatial motion vector ``(w, v)``: angular velocity and the linear velocity of the body point
  that is at the world origin at this instant (Plücker coordinates at the world origin). The velocity
  of the body point at ``x`` is ``v + w x x``.
- A spatial force ``(n, f)``: moment about the world origin, and force.
- A body's spatial inertia ``(m, h, I)``: mass, first moment ``h = m c`` and rotational inertia
  about the world origin, ``I = Ic - m [c]x^2``.

Vectors are arrays whose last axis has length 3; the helpers broadcast over leading axes (the
joints of a tree), so each algorithm is a handful of array operations rather than a loop over
joints. Written with products and sums instead of ``dot_general`` so that XLA fuses them.
"""

from __future__ import annotations

import jax.numpy as jnp


def cross(a, b):
    """``a x b`` over the last axis."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return jnp.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def dot(a, b):
    return jnp.sum(a * b, axis=-1)


def matvec(R, x):
    """``R @ x`` for stacks of 3x3 matrices and 3-vectors."""
    return jnp.sum(R * x[..., None, :], axis=-1)


def rmatvec(R, x):
    """``R.T @ x``."""
    return jnp.sum(R * x[..., :, None], axis=-2)


def matmul(A, B):
    """``A @ B`` for stacks of 3x3 matrices."""
    return jnp.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


def skew(x):
    """``[x]x`` with ``skew(x) @ y == cross(x, y)``."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    z = jnp.zeros_like(x0)
    return jnp.stack(
        [jnp.stack([z, -x2, x1], -1), jnp.stack([x2, z, -x0], -1), jnp.stack([-x1, x0, z], -1)], -2
    )


def rotation(axis, angle):
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues): ``c I + s [a]x + (1 - c) a a^T``."""
    c, s = jnp.cos(angle)[..., None, None], jnp.sin(angle)[..., None, None]
    return c * jnp.eye(3) + s * skew(axis) + (1.0 - c) * (axis[..., :, None] * axis[..., None, :])


def crm(w, v, mw, mv):
    """Spatial cross product for motion, ``(w, v) x (mw, mv)``."""
    return cross(w, mw), cross(w, mv) + cross(v, mw)


def crf(w, v, n, f):
    """Spatial cross product for force, ``(w, v) x* (n, f)``."""
    return cross(w, n) + cross(v, f), cross(w, f)


def inertia_apply(m, h, I, w, v):
    """Spatial inertia times motion: ``(I w + h x v, m v - h x w)``."""
    return matvec(I, w) + cross(h, v), m[..., None] * v - cross(h, w)


def inertia_to_world(R, p, m, h, Io):
    """Inertia ``(m, h, Io)`` about a body frame's origin, in body axes -> about the world origin.

    ``h' = R h + m p``; ``I' = R Io R^T - ([p]x [R h]x + [R h]x [p]x) - m [p]x^2`` (parallel axes),
    with ``[a]x [b]x = b a^T - (a . b) 1``.
    """
    hR = matvec(R, h)
    outer = lambda a, b: a[..., :, None] * b[..., None, :]
    eye = jnp.eye(3)
    mm = m[..., None, None]
    shift = outer(hR, p) + outer(p, hR) - 2.0 * dot(p, hR)[..., None, None] * eye
    shift = shift + mm * (outer(p, p) - dot(p, p)[..., None, None] * eye)
    return m, hR + m[..., None] * p, matmul(matmul(R, Io), jnp.swapaxes(R, -1, -2)) - shift


def point_velocity(w, v, x):
    """Velocity of the body point at world position ``x``: ``v + w x x``."""
    return v + cross(w, x)
