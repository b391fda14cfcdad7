"""Export a model to URDF (Pinocchio, ROS, OpenSim importers) and MJCF (MuJoCo).

Both keep the DOF order of ``q``: joint ``i`` of the model is the ``i``-th joint of the file in
depth-first order, which is the order Pinocchio and MuJoCo give their configuration vectors when
the model's joints are listed parents first and each subtree contiguously; ``to_urdf`` and
``to_mjcf`` write the joints in that order and return the permutation only implicitly: models built
with :meth:`Model.build` from a depth-first list (every builder in this package) map one to one.
Each body's segments are merged into one inertial (mass, CoM, inertia about the CoM). Named points
are written as frames (URDF: fixed joints and massless links appended after the movable joints;
MJCF: sites).
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from .model import PRISMATIC, Model

_LIMIT = 1e4


def _f(x) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(x))


def _rpy(R) -> np.ndarray:
    """URDF roll-pitch-yaw of ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    return np.array(
        [
            math.atan2(R[2, 1], R[2, 2]),
            math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
            math.atan2(R[1, 0], R[0, 0]),
        ]
    )


def _quat(R) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        k = int(np.argmax(np.diag(R)))
        i, j = (k + 1) % 3, (k + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[k, k] - R[i, i] - R[j, j])
        q = [0.0] * 4
        q[0] = (R[j, i] - R[i, j]) / s
        q[1 + k] = 0.25 * s
        q[1 + i] = (R[i, k] + R[k, i]) / s
        q[1 + j] = (R[j, k] + R[k, j]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _bodies(model: Model):
    """Per body: mass, CoM and inertia about the CoM (numpy), merging the body's segments."""
    m, h, Io = (np.asarray(x) for x in model.body_inertias())
    out = []
    for i in range(model.nq):
        if m[i] <= 0:
            out.append((0.0, np.zeros(3), np.zeros((3, 3))))
            continue
        c = h[i] / m[i]
        S = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        out.append((float(m[i]), c, Io[i] + m[i] * (S @ S)))
    return out


def _check_order(model: Model):
    """The file's depth-first order must equal the model's index order."""
    order, stack = [], [i for i in reversed(range(model.nq)) if model.parents[i] < 0]
    kids = model.children
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(kids[i]))
    if order != list(range(model.nq)):
        raise ValueError(
            "export: the model's joints are not in depth-first order, so the exported file would "
            "number its DOFs differently; list each subtree contiguously, parents first"
        )


def to_urdf(model: Model, name: str = "jaxthrow") -> str:
    """URDF text of the model: one link per body, named ``<dof>_link``, base link ``base``."""
    _check_order(model)
    P, R, A = (np.asarray(x) for x in (model.joint_position, model.joint_rotation, model.joint_axis))
    lines = [f"<robot name={quoteattr(name)}>", '  <link name="base"/>']
    for i, (m, c, Ic) in enumerate(_bodies(model)):
        link = f"{model.dof_names[i]}_link"
        parent = "base" if model.parents[i] < 0 else f"{model.dof_names[model.parents[i]]}_link"
        kind = "prismatic" if model.joint_types[i] == PRISMATIC else "revolute"
        lines.append(f"  <link name={quoteattr(link)}>")
        if m > 0:
            lines += [
                "    <inertial>",
                f'      <origin xyz="{_f(c)}" rpy="0 0 0"/>',
                f'      <mass value="{_f(m)}"/>',
                (
                    f'      <inertia ixx="{_f(Ic[0, 0])}" ixy="{_f(Ic[0, 1])}" ixz="{_f(Ic[0, 2])}" '
                    f'iyy="{_f(Ic[1, 1])}" iyz="{_f(Ic[1, 2])}" izz="{_f(Ic[2, 2])}"/>'
                ),
                "    </inertial>",
            ]
        lines += [
            "  </link>",
            f'  <joint name={quoteattr(model.dof_names[i])} type="{kind}">',
            f"    <parent link={quoteattr(parent)}/>",
            f"    <child link={quoteattr(link)}/>",
            f'    <origin xyz="{_f(P[i])}" rpy="{_f(_rpy(R[i]))}"/>',
            f'    <axis xyz="{_f(A[i])}"/>',
            f'    <limit lower="{-_LIMIT}" upper="{_LIMIT}" effort="{_LIMIT}" velocity="{_LIMIT}"/>',
            "  </joint>",
        ]
    for k, b in enumerate(model.marker_body):
        pname = model.marker_names[k]
        lines += [
            f"  <link name={quoteattr(pname)}/>",
            f'  <joint name={quoteattr(pname + "_fixed")} type="fixed">',
            f"    <parent link={quoteattr(model.dof_names[b] + '_link')}/>",
            f"    <child link={quoteattr(pname)}/>",
            f'    <origin xyz="{_f(model.marker_offset[k])}" rpy="0 0 0"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def to_mjcf(model: Model, name: str = "jaxthrow") -> str:
    """MJCF text of the model: nested bodies, one joint each (hinge or slide), points as sites.

    MuJoCo refuses moving bodies without mass; a massless frame is written with the smallest
    inertia MuJoCo accepts (``mjMINVAL``-sized, 1e-12 kg), which changes no printed digit of M.
    """
    _check_order(model)
    P, R, A = (np.asarray(x) for x in (model.joint_position, model.joint_rotation, model.joint_axis))
    g = np.asarray(model.gravity)
    bodies = _bodies(model)
    kids = model.children
    sites = {i: [k for k, b in enumerate(model.marker_body) if b == i] for i in range(model.nq)}
    out = [
        f"<mujoco model={quoteattr(name)}>",
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option gravity="{_f(g)}" timestep="0.0001"/>',
        "  <worldbody>",
    ]

    def body(i, depth):
        pad = "  " * depth
        m, c, Ic = bodies[i]
        if m <= 0:
            m, c, Ic = 1e-12, np.zeros(3), 1e-12 * np.eye(3)
        kind = "slide" if model.joint_types[i] == PRISMATIC else "hinge"
        out.append(
            f'{pad}<body name={quoteattr(model.dof_names[i] + "_link")} pos="{_f(P[i])}" '
            f'quat="{_f(_quat(R[i]))}">'
        )
        out.append(
            f'{pad}  <inertial pos="{_f(c)}" mass="{_f(m)}" fullinertia="{_f(Ic[0, 0])} '
            f'{_f(Ic[1, 1])} {_f(Ic[2, 2])} {_f(Ic[0, 1])} {_f(Ic[0, 2])} {_f(Ic[1, 2])}"/>'
        )
        out.append(
            f'{pad}  <joint name={quoteattr(model.dof_names[i])} type="{kind}" '
            f'pos="0 0 0" axis="{_f(A[i])}" limited="false"/>'
        )
        for k in sites[i]:
            out.append(
                f"{pad}  <site name={quoteattr(model.marker_names[k])} "
                f'pos="{_f(model.marker_offset[k])}" size="0.005"/>'
            )
        for j in kids[i]:
            body(j, depth + 1)
        out.append(f"{pad}</body>")

    for i in range(model.nq):
        if model.parents[i] < 0:
            body(i, 2)
    out += ["  </worldbody>", "</mujoco>"]
    return "\n".join(out) + "\n"
