"""Random kinematic trees for tests: random axes, placements, masses; massless frames; branching."""

import numpy as np

import jaxthrow as jt


def random_rotation(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def random_inertia(rng, m):
    a, b, c = rng.uniform(0.02, 0.4, size=3)
    R = random_rotation(rng)
    return R @ np.diag(m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])) @ R.T


def random_tree(rng, nq=None, p_prismatic=0.2, p_massless=0.3):
    """A random tree whose joints are in depth-first order (each subtree contiguous)."""
    nq = nq or int(rng.integers(4, 13))
    joints, segments, points, path = [], [], [], []
    for i in range(nq):
        # Parent: the base or any joint on the path to the previous joint (keeps depth-first order).
        k = int(rng.integers(-1, len(path)))
        parent = None if k < 0 else path[k]
        path = (path[: k + 1] if k >= 0 else []) + [f"j{i}"]
        a = rng.normal(size=3)
        kind = jt.model.PRISMATIC if rng.uniform() < p_prismatic else jt.model.REVOLUTE
        joints.append(
            jt.Joint(
                f"j{i}",
                parent,
                kind,
                a / np.linalg.norm(a),
                rng.normal(scale=0.3, size=3),
                random_rotation(rng),
            )
        )
        points.append(jt.Point(f"p{i}", f"j{i}", rng.normal(scale=0.2, size=3)))
    parents = [None if j.parent is None else int(j.parent[1:]) for j in joints]
    for i in range(nq):
        leaf = i not in parents  # a massless leaf would make M singular
        if leaf or rng.uniform() > p_massless:
            m = rng.uniform(0.2, 5.0)
            segments.append(
                jt.Segment(f"s{i}", f"j{i}", m, rng.normal(scale=0.2, size=3), random_inertia(rng, m))
            )
    return jt.Model.build(joints, segments, points, gravity=rng.normal(scale=5.0, size=3))


def serial_chain_13(rng=None):
    """The 13-DOF throwing model (6-DOF trunk root: 3 prismatic + 3 revolute; shoulder 3, elbow 2, wrist 2)."""
    return jt.models.hirashima2008()
