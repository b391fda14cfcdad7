"""The kinematic-tree model: topology static, every number an array.

A model is a tree of 1-DOF joints. Joint ``i`` moves body ``i`` relative to body ``parents[i]``
(``-1``: the base, which is the world unless a prescribed base motion is given). A multi-DOF
anatomical joint is a chain of such joints whose intermediate bodies carry no mass (massless
frames). Segments (mass, centre of mass, inertia) and named points (markers, joint centres) are
attached to bodies; several segments may share a body (the hand and the ball).

Body ``i``'s frame at ``q_i`` is placed in its parent's frame at
``R_i = joint_rotation_i @ Rot(axis_i, q_i)``, ``p_i = joint_position_i`` (revolute) or
``R_i = joint_rotation_i``, ``p_i = joint_position_i + joint_rotation_i @ axis_i q_i`` (prismatic);
the axis is in body ``i``'s coordinates. This is the URDF convention (``<origin>`` then ``<axis>``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from dataclasses import field as dc_field

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .spatial import rotation

REVOLUTE = "revolute"
PRISMATIC = "prismatic"
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class Joint:
    """A 1-DOF joint, as given to :meth:`Model.build`. ``parent`` is a joint name or None (base)."""

    name: str
    parent: str | None
    type: str = REVOLUTE
    axis: Sequence[float] = (0.0, 0.0, 1.0)
    position: Sequence[float] = (0.0, 0.0, 0.0)
    rotation: Sequence[Sequence[float]] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class Segment:
    """A rigid mass on the body of joint ``body``: CoM and inertia (about the CoM) in that body's frame."""

    name: str
    body: str
    mass: float
    com: Sequence[float] = (0.0, 0.0, 0.0)
    inertia: Sequence[Sequence[float]] = dc_field(default_factory=lambda: np.zeros((3, 3)))


@dataclass(frozen=True)
class Point:
    """A named point (marker, joint centre) fixed on the body of joint ``body``."""

    name: str
    body: str
    offset: Sequence[float] = (0.0, 0.0, 0.0)


class Model(eqx.Module):
    """A kinematic tree with rigid segments and named points (see the module docstring).

    Static: ``dof_names``, ``parents``, ``joint_types``, ``segment_names``, ``segment_body``,
    ``marker_names``, ``marker_body``. Arrays (differentiable, vmappable over subjects):
    ``joint_position (nq, 3)``, ``joint_rotation (nq, 3, 3)``, ``joint_axis (nq, 3)``,
    ``segment_mass (ns,)``, ``segment_com (ns, 3)``, ``segment_inertia (ns, 3, 3)``,
    ``marker_offset (nm, 3)``, ``gravity (3,)`` (world frame, m/s^2).
    """

    joint_position: jnp.ndarray
    joint_rotation: jnp.ndarray
    joint_axis: jnp.ndarray
    segment_mass: jnp.ndarray
    segment_com: jnp.ndarray
    segment_inertia: jnp.ndarray
    marker_offset: jnp.ndarray
    gravity: jnp.ndarray
    dof_names: tuple[str, ...] = eqx.field(static=True)
    parents: tuple[int, ...] = eqx.field(static=True)
    joint_types: tuple[str, ...] = eqx.field(static=True)
    segment_names: tuple[str, ...] = eqx.field(static=True)
    segment_body: tuple[int, ...] = eqx.field(static=True)
    marker_names: tuple[str, ...] = eqx.field(static=True)
    marker_body: tuple[int, ...] = eqx.field(static=True)

    @property
    def nq(self) -> int:
        return len(self.dof_names)

    @property
    def children(self) -> tuple[tuple[int, ...], ...]:
        return tuple(tuple(j for j, p in enumerate(self.parents) if p == i) for i in range(self.nq))

    def dof_index(self, name: str) -> int:
        return _index(self.dof_names, name, "DOF")

    def segment_index(self, name: str) -> int:
        return _index(self.segment_names, name, "segment")

    def marker_index(self, name: str) -> int:
        return _index(self.marker_names, name, "marker")

    def with_markers(self, points: Sequence[Point]) -> Model:
        """This model with ``points`` appended to its markers (e.g. a lab's markers on their segments).

        ``ValueError`` naming the point for a name the model already has or an unknown body (a joint name).
        """
        names, bodies, offsets = list(self.marker_names), list(self.marker_body), [self.marker_offset]
        for p in points:
            if p.name in names:
                raise ValueError(f"point {p.name!r}: duplicate point name")
            if p.body not in self.dof_names:
                known = ", ".join(self.dof_names)
                raise ValueError(f"point {p.name!r}: unknown body {p.body!r} (a joint name: {known})")
            names.append(p.name)
            bodies.append(self.dof_names.index(p.body))
            offsets.append(jnp.asarray(_vector(p.offset, (3,), f"point {p.name!r} offset"))[None])
        return dataclasses.replace(
            self,
            marker_offset=jnp.concatenate(offsets).reshape(-1, 3),
            marker_names=tuple(names),
            marker_body=tuple(bodies),
        )

    def locked(self, dof: str, q: float = 0.0) -> Model:
        """This model with the DOF ``dof`` held at ``q`` (rad or m) and removed: its joint's placement at ``q``
        folds into its children's placements, and its body's segments and points into its parent's body. The
        other DOFs' kinematics and dynamics are those of this model with ``dof`` at ``q`` and still (e.g. the
        14-DOF thrower's ``elbow_VV`` locked at 0 is the 13-DOF one). ``ValueError`` for an unknown DOF, or a root
        DOF whose body carries segments or points (there is no body to fold them into)."""
        j = self.dof_index(dof)
        k = self.parents[j]
        on_body = [self.segment_names[s] for s, b in enumerate(self.segment_body) if b == j]
        on_body += [self.marker_names[m] for m, b in enumerate(self.marker_body) if b == j]
        if k < 0 and on_body:
            raise ValueError(f"locked: {dof!r} is a root DOF and its body carries {', '.join(on_body)}")
        R0, p0, a = self.joint_rotation[j], self.joint_position[j], self.joint_axis[j]
        if self.joint_types[j] == PRISMATIC:
            R, p = R0, p0 + R0 @ a * q
        else:
            R, p = R0 @ rotation(a, jnp.asarray(q, dtype=float)), p0
        child = jnp.array([self.parents[i] == j for i in range(self.nq)])[:, None]
        pos = jnp.where(child, self.joint_position @ R.T + p, self.joint_position)
        rot = jnp.where(child[:, :, None], R @ self.joint_rotation, self.joint_rotation)
        seg = jnp.array([b == j for b in self.segment_body])[:, None]
        mark = jnp.array([b == j for b in self.marker_body])[:, None]
        keep = [i for i in range(self.nq) if i != j]
        new = {i: n for n, i in enumerate(keep)}
        body = lambda b: new[k if b == j else b]
        return dataclasses.replace(
            self,
            joint_position=pos[np.array(keep)],
            joint_rotation=rot[np.array(keep)],
            joint_axis=self.joint_axis[np.array(keep)],
            segment_com=jnp.where(seg, self.segment_com @ R.T + p, self.segment_com),
            segment_inertia=jnp.where(seg[:, :, None], R @ self.segment_inertia @ R.T, self.segment_inertia),
            marker_offset=jnp.where(mark, self.marker_offset @ R.T + p, self.marker_offset),
            dof_names=tuple(self.dof_names[i] for i in keep),
            parents=tuple(
                -1 if P < 0 else new[P]
                for P in (k if self.parents[i] == j else self.parents[i] for i in keep)
            ),
            joint_types=tuple(self.joint_types[i] for i in keep),
            segment_body=tuple(body(b) for b in self.segment_body),
            marker_body=tuple(body(b) for b in self.marker_body),
        )

    def body_inertias(self):
        """Per-body ``(m (nq,), h (nq, 3), Io (nq, 3, 3))`` about each body origin, summing its segments."""
        m = [jnp.zeros(())] * self.nq
        h = [jnp.zeros(3)] * self.nq
        Io = [jnp.zeros((3, 3))] * self.nq
        for s, b in enumerate(self.segment_body):
            c = self.segment_com[s]
            ms = self.segment_mass[s]
            S = jnp.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
            m[b] = m[b] + ms
            h[b] = h[b] + ms * c
            Io[b] = Io[b] + self.segment_inertia[s] - ms * (S @ S)
        return jnp.stack(m), jnp.stack(h), jnp.stack(Io)

    @classmethod
    def build(
        cls,
        joints: Sequence[Joint],
        segments: Sequence[Segment] = (),
        points: Sequence[Point] = (),
        gravity: Sequence[float] = (0.0, 0.0, -STANDARD_GRAVITY),
    ) -> Model:
        """Validate and assemble a model. Joints must be listed parents first.

        Raises ``ValueError`` naming the offending joint, segment or point for: a duplicate name, an
        unknown or later-listed parent, an unknown joint type, a zero or non-unit axis, a non-finite
        number, a negative mass, and an inertia that is not symmetric positive semi-definite or
        violates the triangle inequality of principal moments.
        """
        if not joints:
            raise ValueError("a model needs at least one joint")
        names: dict[str, int] = {}
        parents, types, pos, rot, axes = [], [], [], [], []
        for i, j in enumerate(joints):
            if j.name in names:
                raise ValueError(f"joint {j.name!r}: duplicate joint name")
            if j.parent is None:
                parents.append(-1)
            elif j.parent in names:
                parents.append(names[j.parent])
            else:
                known = ", ".join(names) or "none yet"
                raise ValueError(
                    f"joint {j.name!r}: unknown parent {j.parent!r} (joints must be listed parents "
                    f"first; known so far: {known})"
                )
            if j.type not in (REVOLUTE, PRISMATIC):
                raise ValueError(f"joint {j.name!r}: type {j.type!r}, expected {REVOLUTE!r} or {PRISMATIC!r}")
            a = _vector(j.axis, (3,), f"joint {j.name!r} axis")
            na = np.linalg.norm(a)
            if na == 0.0:
                raise ValueError(f"joint {j.name!r}: axis is zero, expected a unit 3-vector")
            if abs(na - 1.0) > 1e-9:
                raise ValueError(f"joint {j.name!r}: axis {a.tolist()} has norm {na:.6g}, expected 1")
            R = _vector(j.rotation, (3, 3), f"joint {j.name!r} rotation")
            if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
                raise ValueError(f"joint {j.name!r}: rotation is not a proper rotation matrix")
            names[j.name] = i
            types.append(j.type)
            axes.append(a)
            rot.append(R)
            pos.append(_vector(j.position, (3,), f"joint {j.name!r} position"))

        seg_names, seg_body, mass, com, inertia = [], [], [], [], []
        for s in segments:
            if s.name in seg_names:
                raise ValueError(f"segment {s.name!r}: duplicate segment name")
            if s.body not in names:
                raise ValueError(f"segment {s.name!r}: unknown body {s.body!r} (a joint name)")
            m = float(s.mass)
            if not np.isfinite(m) or m < 0:
                raise ValueError(f"segment {s.name!r}: mass {m}, expected a finite value >= 0")
            Ic = _vector(s.inertia, (3, 3), f"segment {s.name!r} inertia")
            _check_inertia(Ic, f"segment {s.name!r}")
            seg_names.append(s.name)
            seg_body.append(names[s.body])
            mass.append(m)
            com.append(_vector(s.com, (3,), f"segment {s.name!r} com"))
            inertia.append(Ic)

        pt_names, pt_body, offs = [], [], []
        for p in points:
            if p.name in pt_names:
                raise ValueError(f"point {p.name!r}: duplicate point name")
            if p.body not in names:
                raise ValueError(f"point {p.name!r}: unknown body {p.body!r} (a joint name)")
            pt_names.append(p.name)
            pt_body.append(names[p.body])
            offs.append(_vector(p.offset, (3,), f"point {p.name!r} offset"))

        f = lambda xs, shape: jnp.asarray(np.array(xs, dtype=np.float64).reshape(shape))
        return cls(
            joint_position=f(pos, (-1, 3)),
            joint_rotation=f(rot, (-1, 3, 3)),
            joint_axis=f(axes, (-1, 3)),
            segment_mass=f(mass, (-1,)),
            segment_com=f(com, (-1, 3)),
            segment_inertia=f(inertia, (-1, 3, 3)),
            marker_offset=f(offs, (-1, 3)),
            gravity=f(_vector(gravity, (3,), "gravity"), (3,)),
            dof_names=tuple(names),
            parents=tuple(parents),
            joint_types=tuple(types),
            segment_names=tuple(seg_names),
            segment_body=tuple(seg_body),
            marker_names=tuple(pt_names),
            marker_body=tuple(pt_body),
        )


def _index(names, name, what):
    try:
        return names.index(name)
    except ValueError:
        raise ValueError(f"unknown {what} {name!r}; known: {', '.join(names)}") from None


def _vector(x, shape, what):
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{what}: shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: contains NaN or infinity")
    return a


def _check_inertia(Ic, what):
    if np.abs(Ic - Ic.T).max() > 1e-12 * max(1.0, np.abs(Ic).max()):
        raise ValueError(f"{what}: inertia is not symmetric")
    ev = np.linalg.eigvalsh(Ic)
    tol = 1e-12 * max(1.0, ev.max())
    if ev.min() < -tol:
        raise ValueError(f"{what}: inertia is not positive semi-definite (eigenvalues {ev})")
    a, b, c = ev
    if a + b < c - tol:
        raise ValueError(f"{what}: principal moments {ev} violate the triangle inequality (I1 + I2 >= I3)")
