"""Induced acceleration analysis and the 15-component decomposition of V: identities, a closed-form planar
arm, and an independent autodiff reference on a 3D chain."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from trees import random_inertia

import jaxthrow as jt
from jaxthrow.analysis import iaa
from jaxthrow.throwing.models import HIRASHIMA_DOFS, release_ball
from jaxthrow.throwing.synthetic import evaluate, trajectory

J, S = jt.Joint, jt.Segment
P, Rv = jt.model.PRISMATIC, jt.model.REVOLUTE


def rel(a, b):
    """Largest error relative to the reference's largest magnitude (per state where batched)."""
    a, b = np.asarray(a), np.asarray(b)
    axes = tuple(range(1, b.ndim)) if b.ndim > 1 else None
    return float(np.max(np.max(np.abs(a - b), axis=axes) / np.max(np.abs(b), axis=axes)))


def random_states(rng, n):
    """States around the mid-throw sample: angles +-0.5 rad, speeds ~10 rad/s, torques ~100 N m."""
    q0, _, _ = jt.models.sample_state(jt.models.hirashima2008())
    q = q0 + rng.uniform(-0.5, 0.5, size=(n, 13))
    return q, 10.0 * rng.normal(size=(n, 13)), 100.0 * rng.normal(size=(n, 13))


def _everything(model, released, inverse, q, qd, qdd, tau):
    """One frame of the 13-DOF model (the ball released where ``released``): the IAA, the components, and
    the dynamics they must agree with. The IAA is driven by ``tau``, or where ``inverse`` by the inverse
    dynamics of ``qdd``."""
    model = release_ball(model, released)
    tau = jnp.where(inverse, jt.rnea(model, q, qd, qdd), tau)
    V, g = jt.bias_terms(model, q, qd)
    return {
        "ia": iaa.induced_accelerations(model, q, qd, tau),
        "fd": jt.forward_dynamics(model, q, qd, tau),
        "vc": iaa.velocity_components(model, q, qd),
        "ca": iaa.component_accelerations(model, q, qd),
        "M": jt.crba(model, q),
        "V": V,
        "g": g,
        "tau": tau,
    }


@pytest.fixture(scope="module")
def results():
    """Random states (ball in hand and released, random torques) and 20 frames of the synthetic pitch from
    -200 to +100 ms (ball in hand before release; the exact state of :func:`synthetic_pitch`, torques by its
    inverse dynamics), all in one compiled batch. The model is closed over, as the pipeline's stages see theirs
    (its 0 / +-1 entries folded, so the program is smaller and compiles faster than one that takes the model as an
    argument)."""
    rng = np.random.default_rng(2008)
    q, qd, tau = random_states(rng, 20)
    t = np.r_[np.linspace(-0.2, -0.002, 14), np.linspace(0.0, 0.1, 6)]
    qp, qdp, qddp = (np.asarray(x) for x in evaluate(trajectory(0), t))
    released = np.r_[np.arange(20) % 2 == 1, t >= 0]
    inverse = np.arange(40) >= 20
    run = jax.jit(jax.vmap(functools.partial(_everything, jt.models.hirashima2008())))
    out = run(
        released,
        inverse,
        np.r_[q, qp],
        np.r_[qd, qdp],
        np.r_[qd, qddp],
        np.r_[tau, tau],
    )
    out = {key: np.asarray(v) for key, v in out.items()}
    random = {key: v[:20] for key, v in out.items()}
    pitch = {key: v[20:] for key, v in out.items()} | {"qdd": qddp}
    return random, pitch


def test_columns_sum_to_forward_dynamics(results):
    r, p = results
    assert r["ia"].shape == (20, 13, 15)
    err, err_p, err_true = (
        rel(r["ia"].sum(-1), r["fd"]),
        rel(p["ia"].sum(-1), p["fd"]),
        rel(p["ia"].sum(-1), p["qdd"]),
    )
    print(
        f"IAA columns vs forward_dynamics: random states {err:.2e}, pitch {err_p:.2e} (vs exact qdd {err_true:.2e})"
    )
    assert max(err, err_p, err_true) < 1e-9
    # Column i solves M x = e_i tau_i, the last two M x = V and M x = g.
    for x in (r, p):
        rhs = np.concatenate(
            [x["tau"][:, None, :] * np.eye(13), x["V"][..., None], x["g"][..., None]], axis=2
        )
        assert rel(np.einsum("sij,sjk->sik", x["M"], x["ia"]), rhs) < 1e-9


def test_components_sum_to_V(results):
    r, p = results
    assert r["vc"].shape == (20, 15, 13)
    err, err_p = rel(r["vc"].sum(1), r["V"]), rel(p["vc"].sum(1), p["V"])
    print(f"sum of the 15 components vs V: random states {err:.2e}, pitch {err_p:.2e}")
    assert max(err, err_p) < 1e-9
    # Each component's induced accelerations; the rows sum to the V column of the IAA.
    err_a = max(rel(x["ca"].sum(1), x["ia"][..., 13]) for x in (r, p))
    print(f"component accelerations vs the V column: {err_a:.2e}")
    assert err_a < 1e-9
    assert iaa.velocity_component_names(jt.models.hirashima2008()) == iaa.VELOCITY_COMPONENT_NAMES
    assert iaa.source_names(jt.models.hirashima2008()) == HIRASHIMA_DOFS + ("V", "g")


def planar_arm(l1=0.35, r1=0.16, r2=0.14, m1=2.1, m2=1.4, I1=0.03, I2=0.02):
    """A 2R arm in the x-y plane, hung at an offset base point; links along each body's x axis."""
    joints = [
        J("shoulder", None, Rv, (0, 0, 1), (0.1, -0.2, 0.3)),
        J("elbow", "shoulder", Rv, (0, 0, 1), (l1, 0, 0)),
    ]
    segments = [
        S("upper", "shoulder", m1, (r1, 0, 0), np.diag([0.002, I1, I1])),
        S("fore", "elbow", m2, (r2, 0, 0), np.diag([0.001, I2, I2])),
    ]
    return jt.Model.build(joints, segments)


def test_planar_two_link_closed_form(rng):
    """Each component against its closed form; also jit(vmap) equals the eager loop, for the IAA too."""
    l1, r2, m2 = 0.35, 0.14, 1.4
    model = planar_arm(l1=l1, r2=r2, m2=m2)
    names = iaa.velocity_component_names(model)
    assert names == ("A0", "A1", "B0", "Bg0", "Bg1", "C0", "C1")
    Q, Qd, Tau = (
        rng.uniform(-np.pi, np.pi, (5, 2)),
        rng.normal(scale=5.0, size=(5, 2)),
        rng.normal(size=(5, 2)),
    )
    eager = [
        (iaa.velocity_components(model, q, qd), iaa.induced_accelerations(model, q, qd, tau))
        for q, qd, tau in zip(Q, Qd, Tau)
    ]
    for (vc, _), q, qd in zip(eager, Q, Qd):
        vc = dict(zip(names, np.asarray(vc)))
        k = m2 * l1 * r2 * np.sin(q[1])
        # A: axes parallel and the base at rest; C: w along a principal axis of I; Bg0: the upper arm's
        # centripetal force passes through its own joint.
        for c in ("A0", "A1", "Bg0", "C0", "C1"):
            np.testing.assert_allclose(vc[c], 0.0, atol=1e-12)
        np.testing.assert_allclose(vc["B0"], -k * qd[0] ** 2 * np.ones(2), rtol=1e-12)
        np.testing.assert_allclose(vc["Bg1"], [k * (qd[0] + qd[1]) ** 2, 0.0], rtol=1e-12, atol=1e-12)
        h = k * np.array([2 * qd[0] * qd[1] + qd[1] ** 2, -(qd[0] ** 2)])
        np.testing.assert_allclose(sum(vc.values()), h, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(jt.bias_terms(model, q, qd)[0], h, rtol=1e-12, atol=1e-12)

    def both(q, qd, tau):
        return iaa.velocity_components(model, q, qd), iaa.induced_accelerations(model, q, qd, tau)

    batched = jax.jit(jax.vmap(both))(Q, Qd, Tau)
    for x, y in zip(batched, zip(*eager)):
        np.testing.assert_allclose(x, np.stack(y), rtol=1e-13, atol=1e-13 * np.abs(np.stack(y)).max())


def chain_3d(rng):
    """A 3D chain: a floating-translation root (3 prismatic DOFs), a 2-DOF first joint about non-parallel
    axes, a 2-DOF second joint at an offset; two segments sharing the last body (a hand and a ball)."""
    ax = lambda: (a := rng.normal(size=3)) / np.linalg.norm(a)
    Rr = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    Rr = Rr * np.sign(np.linalg.det(Rr))
    joints = [
        J("tx", None, P, (1, 0, 0), (0.1, 0.2, 0.0)),
        J("ty", "tx", P, (0, 1, 0)),
        J("tz", "ty", P, ax(), (0, 0.1, 0)),
        J("a1", "tz", Rv, ax(), (0.0, 0.0, 0.3)),
        J("a2", "a1", Rv, ax(), (0, 0, 0), Rr),
        J("b1", "a2", Rv, ax(), (0.05, -0.4, 0.1)),
        J("b2", "b1", Rv, ax(), (0, 0, 0), Rr.T),
    ]
    segments = [
        S("seg0", "a2", 3.0, rng.normal(scale=0.1, size=3), random_inertia(rng, 3.0)),
        S("seg1", "b2", 1.5, rng.normal(scale=0.1, size=3), random_inertia(rng, 1.5)),
        S("ball", "b2", 0.4, rng.normal(scale=0.1, size=3), random_inertia(rng, 0.4)),
    ]
    return jt.Model.build(joints, segments), segments, (4, 6)


def reference_components(model, segments, bodies, q, qd):
    """The components from the definitions, with every kinematic quantity by autodiff of the world poses:
    w from dR/dt R^T, the velocity-product angular accelerations alpha = d(w)/dq qd and A_i = alpha_i -
    alpha_{i-1}, Jacobians by jacfwd; segment masses combined here by the parallel-axis theorem."""
    segs = []
    for b in bodies:
        mine = [s for s in segments if model.dof_index(s.body) == b]
        m = sum(s.mass for s in mine)
        c = sum(s.mass * np.asarray(s.com) for s in mine) / m
        Ic = sum(
            np.asarray(s.inertia) + s.mass * ((d := np.asarray(s.com) - c) @ d * np.eye(3) - np.outer(d, d))
            for s in mine
        )
        segs.append((b, m, c, Ic))

    def pose(q):
        k = jt.forward_kinematics(model, q)
        return k.R, k.p

    def omega(q, qd):
        (R, _), (Rd, _) = jax.jvp(pose, (q,), (qd,))
        W = jnp.einsum("nij,nkj->nik", Rd, R)
        return jnp.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=-1)

    def com(q, j):
        R, p = pose(q)
        b, _, c, _ = segs[j]
        return p[b] + R[b] @ c

    R, p = pose(q)
    wk = omega(q, qd)
    alpha = jax.jvp(lambda q: omega(q, qd), (q,), (qd,))[1]
    Jw_all = jax.jacfwd(omega, argnums=1)(q, qd)  # (nq, 3, nq)
    n = len(segs)
    b = [s[0] for s in segs]
    m = [s[1] for s in segs]
    w = [wk[bi] for bi in b]
    Jw = [Jw_all[bi] for bi in b]
    Jv = [jax.jacfwd(com)(q, j) for j in range(n)]
    x = [com(q, j) for j in range(n)]
    O = [p[bi] for bi in b]
    I = [R[bi] @ s[3] @ R[bi].T for bi, s in zip(b, segs)]
    A = [alpha[b[0]]] + [alpha[b[i]] - alpha[b[i - 1]] for i in range(1, n)]
    B = [jnp.cross(w[i], jnp.cross(w[i], O[i + 1] - O[i])) for i in range(n - 1)]
    Bg = [jnp.cross(w[i], jnp.cross(w[i], x[i] - O[i])) for i in range(n)]
    C = [jnp.cross(w[i], I[i] @ w[i]) for i in range(n)]
    VA = [
        -sum(Jw[j].T @ I[j] @ A[i] + m[j] * Jv[j].T @ jnp.cross(A[i], x[j] - O[i]) for j in range(i, n))
        for i in range(n)
    ]
    VB = [-sum(m[j] * Jv[j].T @ B[i] for j in range(i + 1, n)) for i in range(n - 1)]
    VBg = [-m[i] * Jv[i].T @ Bg[i] for i in range(n)]
    VC = [-Jw[i].T @ C[i] for i in range(n)]
    return jnp.stack(VA + VB + VBg + VC), jnp.stack(A)


def test_3d_chain_against_autodiff_reference(rng):
    model, segments, bodies = chain_3d(rng)
    assert iaa.velocity_component_names(model) == ("A0", "A1", "B0", "Bg0", "Bg1", "C0", "C1")

    def both(q, qd):
        ref = reference_components(model, segments, bodies, q, qd)
        return iaa.velocity_components(model, q, qd), *ref, jt.bias_terms(model, q, qd)[0]

    q, qd = rng.uniform(-1.5, 1.5, (5, 7)), rng.normal(scale=4.0, size=(5, 7))
    vc, ref, A, V = (np.asarray(x) for x in jax.jit(jax.vmap(both))(q, qd))
    assert np.linalg.norm(A, axis=2).min() > 1e-2  # the A terms are really there
    assert np.abs(ref[:, :2]).max() > 1e-2 * np.abs(ref).max()
    err = rel(vc, ref)
    err_V = rel(vc.sum(1), V)
    print(f"3D chain: components vs the autodiff reference {err:.2e}; their sum vs V {err_V:.2e}")
    assert err < 1e-11 and err_V < 1e-12


def test_model_without_ball(rng):
    """The 13-DOF model built without a ball (4 segments, one per body): the components sum to V."""
    model = jt.models.hirashima2008(ball_mass=None)
    q, qd, _ = random_states(rng, 10)
    one = lambda q, qd: (iaa.velocity_components(model, q, qd), jt.bias_terms(model, q, qd)[0])
    vc, V = jax.jit(jax.vmap(one))(q, qd)
    err = rel(vc.sum(1), V)
    print(f"no ball: 15 components vs V {err:.2e}")
    assert err < 1e-9


def test_unsupported_models():
    tree = jt.Model.build(
        [J("a", None), J("b", "a", position=(1, 0, 0)), J("c", "a", position=(0, 1, 0))],
        [S("sa", "a", 1.0), S("sb", "b", 1.0), S("sc", "c", 1.0)],
    )
    with pytest.raises(ValueError, match="branching tree .*'c' hangs from 'a'"):
        iaa.velocity_components(tree, jnp.zeros(3), jnp.zeros(3))
    tail = jt.Model.build([J("a", None), J("b", "a", position=(1, 0, 0))], [S("sa", "a", 1.0)])
    with pytest.raises(ValueError, match="joints after 'a' move no segment"):
        iaa.velocity_components(tail, jnp.zeros(2), jnp.zeros(2))
    slider = jt.Model.build([J("a", None), J("b", "a", P, (1, 0, 0))], [S("sa", "a", 1.0), S("sb", "b", 1.0)])
    with pytest.raises(ValueError, match="prismatic joint 'b' follows a revolute one"):
        iaa.velocity_components(slider, jnp.zeros(2), jnp.zeros(2))
    offset = jt.Model.build(
        [J("a", None), J("b", "a", axis=(1, 0, 0), position=(0.1, 0, 0))], [S("sb", "b", 1.0, (1, 0, 0))]
    )
    with pytest.raises(RuntimeError, match="axes to meet at its centre"):
        jax.block_until_ready(jax.jit(iaa.velocity_components)(offset, jnp.zeros(2), jnp.ones(2)))
    model = jt.models.hirashima2008()
    with pytest.raises(ValueError, match=r"induced_accelerations: argument 'tau' has shape \(12,\)"):
        iaa.induced_accelerations(model, jnp.zeros(13), jnp.zeros(13), jnp.zeros(12))


def test_prescribed_dof_is_a_kinematic_source_and_locked_is_the_smaller_model():
    """``iaa.prescribed_accelerations`` on the 14-DOF model (``elbow_VV`` prescribed): the columns sum to
    ``qdd`` and the components to the V column; with VV still (at 0, no velocity or acceleration) the other rows
    are the 13-DOF model's own induced accelerations and component accelerations (its main path), and VV's
    column is 0."""
    m13 = jt.models.hirashima2008(carrying_angle=0.2)
    m14 = jt.models.hirashima2008(carrying_angle=0.2, elbow_varus=True)
    vv = m14.dof_index(jt.models.ELBOW_VARUS)
    a = np.array([k for k in range(14) if k != vv])
    q, qd, qdd = jt.models.sample_state(m13)
    moving = [np.insert(x, vv, v) for x, v in zip((q, qd, qdd), (0.1, 3.0, -500.0))]
    for q14, qd14, qdd14 in (moving, [np.insert(x, vv, 0.0) for x in (q, qd, qdd)]):
        tau = jt.rnea(m14, q14, qd14, qdd14)
        vc = iaa.velocity_components(m14, q14, qd14)
        ia, ca = iaa.prescribed_accelerations(m14, q14, qd14, qdd14, tau, vc, (vv,))
        ia, ca = np.asarray(ia), np.asarray(ca)
        np.testing.assert_allclose(ia.sum(1), qdd14, rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(ca.sum(0), ia[:, 14], rtol=1e-9, atol=1e-6)
        assert ia[vv, vv] == qdd14[vv] and not ia[vv, np.arange(16) != vv].any() and not ca[:, vv].any()
    ia13, vc13, ca13 = iaa.induced_and_component_accelerations(m13, q, qd, jt.rnea(m13, q, qd, qdd))
    np.testing.assert_allclose(ia[np.ix_(a, a)], ia13[:, :13], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(ia[a, 14:], ia13[:, 13:], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(ca[:, a], ca13, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(ia[a, vv], 0.0, atol=1e-9)
