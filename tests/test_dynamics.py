"""The dynamics core against Pinocchio (via the URDF export), MuJoCo (via MJCF), and identities."""

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest
from jax.test_util import check_grads
from trees import random_rotation, random_tree

import jaxthrow as jt
from jaxthrow.rbd import _scalar as sc
from jaxthrow.rbd import _world
from jaxthrow.rbd import dynamics as dyn

N_TREES, N_STATES = 10, 20
N_TREES_CI = 2  # trees of test_against_pinocchio in CI (3-8 DOFs, branching); the slow tier runs N_TREES more


def pin_model(model):
    """Pinocchio's model of the URDF export. Serial chains keep the DOF order; in branching trees
    Pinocchio orders sibling subtrees by joint name, so the tests map DOFs by name."""
    pm = pin.buildModelFromXML(jt.to_urdf(model))
    pm.gravity.linear = np.asarray(model.gravity)
    assert sorted(pm.names[i] for i in range(1, pm.njoints)) == sorted(model.dof_names)
    return PinView(pm, model)


class PinView:
    """Pinocchio in jaxthrow's DOF order."""

    def __init__(self, pm, model):
        self.pm, self.pd = pm, pm.createData()
        self.jid = [pm.getJointId(n) for n in model.dof_names]
        self.idx = np.array([pm.joints[j].idx_q for j in self.jid])

    def to_pin(self, *xs):
        out = []
        for x in xs:
            if isinstance(x, np.ndarray):
                y = np.empty_like(x)
                y[self.idx] = x
                x = y
            out.append(x)
        return out

    def mass_matrix(self, q):
        """Pinocchio fills the upper triangle of M (in its own order)."""
        Mp = pin.crba(self.pm, self.pd, *self.to_pin(q))
        return (np.triu(Mp) + np.triu(Mp, 1).T)[np.ix_(self.idx, self.idx)]

    def __getattr__(self, name):  # pin.<name>(pm, pd, *vectors) -> in jaxthrow order
        fn = getattr(pin, name)

        def call(*xs, **kw):
            r = fn(self.pm, self.pd, *self.to_pin(*xs), **kw)
            n = len(self.idx)
            if isinstance(r, np.ndarray) and r.shape == (n,):
                return r[self.idx]
            if isinstance(r, np.ndarray) and r.shape == (n, n):
                return r[np.ix_(self.idx, self.idx)]
            return r

        return call


def states(rng, nq, n):
    for _ in range(n):
        yield (
            rng.uniform(-np.pi, np.pi, nq),
            rng.normal(scale=3.0, size=nq),
            rng.normal(scale=20.0, size=nq),
        )


def models(rng, n_trees=N_TREES):
    yield "13-dof", jt.models.hirashima2008()
    for k in range(n_trees):  # 3 to 8 DOFs: the 13-DOF chain covers size, the trees branching
        yield f"tree{k}", random_tree(rng, int(rng.integers(3, 9)))


def _everything(model, q, qd, qdd, f):
    """Every algorithm at one state, so each model structure compiles once."""
    tau = jt.rnea(model, q, qd, qdd)
    V, g = jt.bias_terms(model, q, qd)
    loads = jt.joint_loads(model, q, qd, qdd)
    return dict(
        tau=tau,
        M=jt.crba(model, q),
        V=V,
        g=g,
        loads=jnp.concatenate([loads.force, loads.moment], 1),
        fext=jt.rnea(model, q, qd, qdd, f_ext=f),
        fd=jt.forward_dynamics(model, q, qd, tau),
        k=jt.forward_kinematics(model, q, qd, qdd),
        x=jt.marker_positions(model, q),
    )


def everything(model):
    """:func:`_everything` vmapped over states, compiled with the model a constant: its numbers are known when
    it is traced, so the algorithms run with their 0 and +-1 entries folded (``dynamics.structure``), as in
    users' code. :func:`test_derivative_path_matches` checks the path for a traced model."""
    return jax.jit(jax.vmap(functools.partial(_everything, model)))


def test_against_pinocchio(rng):
    """RNEA (with and without external forces), M, V, g, forward dynamics and joint loads on the
    13-DOF chain and N_TREES_CI random trees, N_STATES random states each."""
    _against_pinocchio(rng, models(rng, N_TREES_CI))


@pytest.mark.slow  # ~150 s: each tree compiles
def test_against_pinocchio_more_trees():
    """:func:`test_against_pinocchio` on N_TREES other random trees."""
    rng = np.random.default_rng(2024)
    _against_pinocchio(rng, list(models(rng))[1:])


def _against_pinocchio(rng, named_models):
    worst = dict(tau=0.0, M=0.0, V=0.0, g=0.0, fext=0.0, aba=0.0, loads=0.0)
    for _, model in named_models:
        P = pin_model(model)
        nq = model.nq
        Q, Qd, Qdd = (np.stack(x) for x in zip(*states(rng, nq, N_STATES)))
        F = rng.normal(size=(N_STATES, nq, 6))
        out = {k: np.asarray(v) for k, v in everything(model)(Q, Qd, Qdd, F).items() if k != "k"}
        for s in range(N_STATES):
            q, qd, qdd, f = Q[s], Qd[s], Qdd[s], F[s]
            err = lambda key, ref, out=out, s=s: max(worst[key], np.abs(out[key][s] - ref).max())
            worst["tau"] = err("tau", P.rnea(q, qd, qdd))
            worst["loads"] = err("loads", [np.r_[P.pd.f[j].linear, P.pd.f[j].angular] for j in P.jid])
            worst["M"] = err("M", P.mass_matrix(q))
            gp = P.computeGeneralizedGravity(q)
            worst["g"] = err("g", -gp)
            worst["V"] = err("V", -(P.nonLinearEffects(q, qd) - gp))
            fext = [pin.Force.Zero()] * P.pm.njoints
            for i, j in enumerate(P.jid):
                fext[j] = pin.Force(f[i, 3:], f[i, :3])
            worst["fext"] = err("fext", P.rnea(q, qd, qdd, fext))
            # ABA: qdd can be large where M is ill-conditioned; compare relative to its size.
            aba = P.aba(q, qd, out["tau"][s])
            worst["aba"] = max(worst["aba"], np.abs(out["fd"][s] - aba).max() / (1 + np.abs(aba).max()))
    print("max abs differences vs Pinocchio:", worst)
    assert worst["tau"] <= 1e-9 and worst["fext"] <= 1e-9 and worst["V"] <= 1e-9 and worst["g"] <= 1e-9
    assert worst["M"] <= 1e-10
    assert worst["loads"] <= 1e-9
    assert worst["aba"] <= 1e-9


def test_kinematics_against_pinocchio(rng):
    """Poses, body spatial velocities/accelerations, named points and Jacobians."""
    for _, model in list(models(rng))[:5]:
        P = pin_model(model)
        pm, pd = P.pm, P.pd
        for q, qd, qdd in states(rng, model.nq, 3):
            k = jt.forward_kinematics(model, q, qd, qdd)
            P.forwardKinematics(q, qd, qdd)
            P.computeJointJacobians(q)
            pin.updateFramePlacements(pm, pd)
            for i, ji in enumerate(P.jid):
                o = pd.oMi[ji]
                np.testing.assert_allclose(k.R[i], o.rotation, atol=1e-12)
                np.testing.assert_allclose(k.p[i], o.translation, atol=1e-12)
                np.testing.assert_allclose(
                    np.r_[k.w[i], k.v[i]], np.r_[pd.v[i + 1].angular, pd.v[i + 1].linear], atol=1e-10
                )
                np.testing.assert_allclose(
                    np.r_[k.dw[i], k.dv[i]], np.r_[pd.a[i + 1].angular, pd.a[i + 1].linear], atol=1e-9
                )
                J = pin.getJointJacobian(pm, pd, ji, pin.LOCAL_WORLD_ALIGNED)[:, P.idx]
                np.testing.assert_allclose(jt.segment_jacobian(model, q, i), np.r_[J[3:], J[:3]], atol=1e-12)
            x = jt.marker_positions(model, q)
            for m, (pname, b) in enumerate(zip(model.marker_names, model.marker_body)):
                fid = pm.getFrameId(pname)
                np.testing.assert_allclose(x[m], pd.oMf[fid].translation, atol=1e-12)
                Jf = pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)[:, P.idx]
                np.testing.assert_allclose(
                    jt.point_jacobian(model, q, b, model.marker_offset[m]), Jf[:3], atol=1e-12
                )


def test_mjcf_matches_mujoco(rng):
    mujoco = pytest.importorskip("mujoco")
    for _, model in list(models(rng))[:4]:
        mm = mujoco.MjModel.from_xml_string(jt.to_mjcf(model))
        md = mujoco.MjData(mm)
        assert [mm.joint(i).name for i in range(mm.njnt)] == list(model.dof_names)
        for q, qd, qdd in states(rng, model.nq, 5):
            md.qpos[:], md.qvel[:], md.qacc[:] = q, qd, qdd
            mujoco.mj_inverse(mm, md)
            tau = np.asarray(jt.rnea(model, q, qd, qdd))
            # Massless frames carry 1e-12 kg in MJCF; MuJoCo's inertia is diagonalized: relative 1e-9.
            np.testing.assert_allclose(md.qfrc_inverse, tau, rtol=0, atol=1e-9 * (1 + np.abs(tau).max()))
            M = np.zeros((model.nq, model.nq))
            mujoco.mj_fullM(mm, md, M)
            np.testing.assert_allclose(M, jt.crba(model, q), atol=1e-9)
            mujoco.mj_kinematics(mm, md)
            np.testing.assert_allclose(md.site_xpos, jt.marker_positions(model, q), atol=1e-12)


def test_mass_matrix_identities(rng):
    """M is symmetric positive definite; column i is rnea(q, 0, e_i) - rnea(q, 0, 0) without gravity."""
    for _, model in list(models(rng))[:4]:
        nq = model.nq
        zero = jnp.zeros(nq)
        cols = jax.jit(
            jax.vmap(
                lambda q, e, model=model, zero=zero: jt.rnea(model, q, zero, e, gravity=False),
                in_axes=(None, 0),
            )
        )
        for q, _, _ in states(rng, nq, 5):
            M = np.asarray(jt.crba(model, q))
            np.testing.assert_array_equal(M, M.T)
            assert np.linalg.eigvalsh(M).min() > 0
            np.testing.assert_allclose(np.asarray(cols(q, jnp.eye(nq))).T, M, atol=1e-12)
            np.testing.assert_allclose(jt.rnea(model, q, zero, zero, gravity=False), 0.0, atol=1e-15)


def test_seed_convention(rng):
    """M qdd = tau + V + g, and rnea(q, qd, 0) = -V - g."""
    model = jt.models.hirashima2008()
    Q, Qd, Qdd = (np.stack(x) for x in zip(*states(rng, model.nq, N_STATES)))
    run = everything(model)
    out = run(Q, Qd, Qdd, np.zeros((N_STATES, 13, 6)))
    zero = run(Q, Qd, 0 * Qdd, np.zeros((N_STATES, 13, 6)))
    np.testing.assert_allclose(
        jnp.einsum("sij,sj->si", out["M"], Qdd), out["tau"] + out["V"] + out["g"], atol=1e-9
    )
    np.testing.assert_allclose(zero["tau"], -out["V"] - out["g"], atol=1e-10)


def _with_root(model, rng):
    """The same tree hung from 3 prismatic + 3 revolute world joints (the base made explicit)."""
    J = jt.Joint
    root = [
        J("bx", None, jt.model.PRISMATIC, (1, 0, 0)),
        J("by", "bx", jt.model.PRISMATIC, (0, 1, 0)),
        J("bz", "by", jt.model.PRISMATIC, (0, 0, 1)),
        J("rz", "bz", jt.model.REVOLUTE, (0, 0, 1)),
        J("ry", "rz", jt.model.REVOLUTE, (0, 1, 0)),
        J("rx", "ry", jt.model.REVOLUTE, (1, 0, 0)),
    ]
    joints = root + [
        J(n, "rx" if p < 0 else model.dof_names[p], t, a, x, R)
        for n, p, t, a, x, R in zip(
            model.dof_names,
            model.parents,
            model.joint_types,
            np.asarray(model.joint_axis),
            np.asarray(model.joint_position),
            np.asarray(model.joint_rotation),
        )
    ]
    segs = [
        jt.Segment(n, model.dof_names[b], m, c, I)
        for n, b, m, c, I in zip(
            model.segment_names,
            model.segment_body,
            np.asarray(model.segment_mass),
            np.asarray(model.segment_com),
            np.asarray(model.segment_inertia),
        )
    ]
    return jt.Model.build(joints, segs, gravity=np.asarray(model.gravity))


def test_prescribed_base_motion(rng):
    """RNEA on a moving base equals RNEA of the tree with its base made six explicit joints."""
    for _, model in list(models(rng))[:4]:
        big = _with_root(model, rng)
        P = pin_model(big)
        nq = model.nq
        for q, qd, qdd in states(rng, nq, 5):
            qb, qdb, qddb = rng.normal(size=6), rng.normal(size=6) * 2, rng.normal(size=6) * 10
            Q, Qd, Qdd = np.r_[qb, q], np.r_[qdb, qd], np.r_[qddb, qdd]
            k = jt.forward_kinematics(big, Q, Qd, Qdd)
            R, w, v, dw, dv = k.R[5], k.w[5], k.v[5], k.dw[5], k.dv[5]
            base = jt.BaseMotion(R, k.p[5], R @ w, R @ v, R @ dw, R @ (dv + jnp.cross(w, v)))
            tau = jt.rnea(model, q, qd, qdd, base=base)
            np.testing.assert_allclose(tau, P.rnea(Q, Qd, Qdd)[6:], atol=1e-9)
            V, g = jt.bias_terms(model, q, qd, base=base)
            np.testing.assert_allclose(jt.crba(model, q) @ qdd, tau + V + g, atol=1e-9)
            np.testing.assert_allclose(
                jt.marker_positions(model, q, base),
                jt.marker_positions(_with_points(big, model), Q),
                atol=1e-12,
            )


def _with_points(big, model):
    """``big`` carrying ``model``'s markers on the same bodies."""
    return big.with_markers(
        [
            jt.Point(n, model.dof_names[b], o)
            for n, b, o in zip(model.marker_names, model.marker_body, model.marker_offset)
        ]
    )


def test_joint_loads_frames(rng):
    model = jt.models.hirashima2008()
    q, qd, qdd = jt.models.sample_state(model)
    d, p, w = (jt.joint_loads(model, q, qd, qdd, frame=f) for f in ("distal", "proximal", "world"))
    tau = jt.rnea(model, q, qd, qdd)
    # The joint's own axis picks the generalized force out of the distal-frame load.
    prismatic = np.array([t == jt.model.PRISMATIC for t in model.joint_types])[:, None]
    a = np.asarray(model.joint_axis)
    np.testing.assert_allclose(np.sum(a * np.where(prismatic, d.force, d.moment), axis=1), tau, atol=1e-9)
    k = jt.forward_kinematics(model, q)
    for i in range(13):
        np.testing.assert_allclose(w.moment[i], k.R[i] @ d.moment[i], atol=1e-9)
        Rp = np.eye(3) if model.parents[i] < 0 else k.R[model.parents[i]]
        np.testing.assert_allclose(w.force[i], Rp @ p.force[i], atol=1e-9)
    # Newton: the load at the root joint supports the whole body's momentum rate against gravity.
    m_tot = float(jnp.sum(model.segment_mass))
    com_acc = sum(
        model.segment_mass[s] * _com_acc(model, q, qd, qdd, s) for s in range(len(model.segment_names))
    )
    np.testing.assert_allclose(w.force[0], com_acc - m_tot * np.asarray(model.gravity), atol=1e-8)


def _com_acc(model, q, qd, qdd, s):
    """World acceleration of segment s's CoM, from second derivatives of its position."""
    b, c = model.segment_body[s], model.segment_com[s]

    def x(q):
        k = jt.forward_kinematics(model, q)
        return k.p[b] + k.R[b] @ c

    J = jax.jacfwd(x)(q)
    H = jax.jacfwd(jax.jacfwd(x))(q)
    return J @ qdd + jnp.einsum("kij,i,j->k", H, qd, qd)


def test_energy_conservation():
    """No torque, no gravity: RK4 at 0.1 ms conserves kinetic energy over 1 s on the spinning chain."""
    model = jt.models.hirashima2008(gravity=(0.0, 0.0, 0.0))
    q0, _, _ = jt.models.sample_state(model)
    qd0 = np.array([0.5, 0.2, -0.3, 2.0, -1.5, 6.0, 8.0, 4.0, 20.0, -15.0, 10.0, 12.0, 5.0])
    dt, n = 1e-4, 10_000
    zero = jnp.zeros(13)
    f = lambda x: jnp.concatenate([x[13:], jt.forward_dynamics(model, x[:13], x[13:], zero)])

    a = jnp.array([0.0, 0.5, 0.5, 1.0]) * dt
    b = jnp.array([1.0, 2.0, 2.0, 1.0]) * dt / 6

    def stage(carry, ab):  # the four RK4 stages as a scan, so forward dynamics compiles once
        x, k, dx = carry
        k = f(x + ab[0] * k)
        return (x, k, dx + ab[1] * k), None

    def step(x, _):
        (_, _, dx), _ = jax.lax.scan(stage, (x, jnp.zeros_like(x), jnp.zeros_like(x)), jnp.stack([a, b], 1))
        return x + dx, None

    ke = jax.jit(lambda x: 0.5 * x[13:] @ jt.crba(model, x[:13]) @ x[13:])
    x1, _ = jax.jit(lambda x: jax.lax.scan(step, x, None, length=n))(jnp.r_[q0, qd0])
    e0, e1 = float(ke(jnp.r_[q0, qd0])), float(ke(x1))
    print(f"kinetic energy {e0:.6f} J -> {e1:.6f} J, relative drift {abs(e1 - e0) / e0:.2e}")
    assert e0 > 10.0  # spinning fast
    assert abs(e1 - e0) / e0 < 1e-8


def _length_model(L, m):
    """The 13-DOF model with its segment lengths and masses replaced by traced arrays."""
    model = jt.models.hirashima2008()
    pos = model.joint_position
    pos = pos.at[9, 1].set(-L[0]).at[11, 1].set(-L[1])
    return eqx_replace(model, joint_position=pos, segment_mass=m)


def eqx_replace(model, **kw):
    return eqx.tree_at(lambda mm: [getattr(mm, k) for k in kw], model, list(kw.values()))


def test_gradients(rng):
    """check_grads (forward and reverse) of RNEA in q, qd, qdd, segment masses and lengths."""
    model = jt.models.hirashima2008()
    q, qd, qdd = (jnp.asarray(x) for x in jt.models.sample_state(model))
    f = lambda q, qd, qdd: jt.rnea(model, q, qd, qdd)
    check_grads(f, (q, qd, qdd), order=1, modes=("fwd", "rev"), atol=1e-6, rtol=1e-6)
    L, m = jnp.array([0.30, 0.27]), model.segment_mass
    g = lambda L, m: jt.rnea(_length_model(L, m), q, qd, qdd)
    check_grads(g, (L, m), order=1, modes=("fwd", "rev"), atol=1e-6, rtol=1e-6)
    # Also the mass matrix and the marker positions in lengths, and a random tree's axes and offsets.
    check_grads(lambda L, m: jt.crba(_length_model(L, m), q), (L, m), order=1, modes=("rev",))
    tree = random_tree(rng, 6)
    qt = rng.normal(size=6)
    unit = lambda a: a / jnp.linalg.norm(a, axis=1, keepdims=True)
    h = lambda a, o: (
        jt.rnea(eqx_replace(tree, joint_axis=unit(a), marker_offset=o), qt, qt, qt)
        + jnp.sum(jt.marker_positions(eqx_replace(tree, joint_axis=unit(a), marker_offset=o), qt))
    )
    check_grads(h, (tree.joint_axis, tree.marker_offset), order=1, modes=("fwd", "rev"))


def test_vmap_and_jit(rng):
    model = random_tree(rng, 8)
    Q = rng.normal(size=(7, 3, 8))
    batched = jax.vmap(functools.partial(jt.rnea, model))(Q[:, 0], Q[:, 1], Q[:, 2])
    loop = np.stack([jt.rnea(model, *Q[k]) for k in range(7)])
    np.testing.assert_allclose(batched, loop, rtol=0, atol=1e-12)
    jitted = jax.jit(jt.rnea)(model, *Q[0])
    np.testing.assert_allclose(jitted, jt.rnea(model, *Q[0]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(jax.jit(jt.crba)(model, Q[0, 0]), jt.crba(model, Q[0, 0]), atol=1e-12)
    # vmap over subjects: models with different masses stacked along a batch axis.
    models = [eqx_replace(model, segment_mass=model.segment_mass * s) for s in (0.8, 1.0, 1.3)]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *models)
    per_subject = jax.vmap(jt.crba, in_axes=(0, None))(stacked, Q[0, 0])
    np.testing.assert_allclose(per_subject, np.stack([jt.crba(m, Q[0, 0]) for m in models]), atol=1e-12)


def test_mass_matrix_solve(rng):
    """M^-1 rhs by the tree-sparse L^T D L factorization equals a dense solve with crba's M."""
    for model in (jt.models.hirashima2008(), random_tree(rng, 9)):
        q, B = rng.uniform(-np.pi, np.pi, model.nq), rng.normal(size=(model.nq, 4))
        M = np.asarray(jax.jit(jt.crba)(model, q))
        X = np.asarray(jax.jit(jt.mass_matrix_solve)(model, q, B))
        np.testing.assert_allclose(X, np.linalg.solve(M, B), rtol=1e-9, atol=1e-9 * np.abs(X).max())
        np.testing.assert_allclose(jax.jit(jt.mass_matrix_solve)(model, q, B[:, 1]), X[:, 1], rtol=1e-12)
    with pytest.raises(
        ValueError, match=r"mass_matrix_solve: argument 'rhs' has shape \(12, 2\), expected \(13,\)"
    ):
        jt.mass_matrix_solve(jt.models.hirashima2008(), np.zeros(13), np.zeros((12, 2)))


def test_structure():
    """The entries of the model's numbers that are exactly 0, 1 or -1 are known, and only those; none of a
    traced model's."""
    model = jt.models.hirashima2008()
    known = dict(dyn.structure(model))
    for name, x in dyn._numbers(model).items():
        x = np.asarray(x).ravel()
        assert len(known[name]) == x.size, name
        for value, code in zip(x, known[name]):
            assert (code is None) == (value not in (0.0, 1.0, -1.0)) and (code is None or code == value), name
    assert sum(c is not None for c in known["I"]) >= 100  # diagonal inertias: most entries structural zeros
    assert dyn.structure(model) is dyn.structure(model)  # cached by identity
    jax.jit(lambda m: np.testing.assert_equal(dyn.structure(m), None) or 0.0)(model)


def test_assumed_structure(rng):
    """Under vmap over subjects' models (traced: nothing known), the structure they share folds their entries as
    a known model's would; a model that disagrees with the assumed structure raises, not a wrong result."""
    base = jt.models.hirashima2008()
    models = [eqx_replace(base, segment_mass=base.segment_mass * s) for s in (0.8, 1.0, 1.3)]
    known = dyn.common_structure(models)
    assert sum(c is not None for _, codes in known for c in codes) >= 700  # of 757
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *models)
    q, qd, qdd = rng.normal(size=(3, 13))

    def f(m):
        return jt.rnea(m, q, qd, qdd), jt.crba(m, q)

    def assuming(m, fn):
        with dyn.assume_structure(known):
            return fn(m)

    got = jax.jit(lambda m: assuming(m, jax.vmap(f)))(stacked)
    for a, b in zip(got, jax.jit(jax.vmap(f))(stacked)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    tilted = base.joint_axis.at[5].set(jnp.array([0.0, 0.6, 0.8]))
    with pytest.raises(Exception, match="differ from the structure assumed"):
        jax.block_until_ready(jax.jit(lambda m: assuming(m, f))(eqx_replace(base, joint_axis=tilted)))


def test_derivative_path_matches(rng):
    """The world-frame functions whose derivatives the scalar ones take (``_world``) compute the same values,
    and so do the scalar ones with the model traced (its numbers not known: no entries folded) and constant."""
    model = random_tree(rng, 7)
    q, qd, qdd = rng.normal(size=(3, 7))
    f, B = rng.normal(size=(7, 6)), rng.normal(size=(7, 3))
    base = jt.BaseMotion(random_rotation(rng), *rng.normal(size=(5, 3)))
    pairs = [
        (jt.rnea, (model, q, qd, qdd), dict(f_ext=f, base=base)),
        (jt.crba, (model, q), {}),
        (jt.bias_terms, (model, q, qd), dict(base=base)),
        (jt.forward_dynamics, (model, q, qd, qdd), dict(base=base)),
        (jt.mass_matrix_solve, (model, q, B), {}),
        (jt.joint_loads, (model, q, qd, qdd), dict(base=base, frame="world")),
        (jt.induced_accelerations, (model, q, qd, qdd), dict(base=base)),
    ]
    for fast, args, kw in pairs:
        slow = getattr(_world, fast.__name__)
        traced = jax.jit(functools.partial(fast, **kw))(*args)
        known = jax.jit(lambda *xs, fast=fast, kw=kw: fast(model, *xs, **kw))(*args[1:])
        for a, b, c in zip(*map(jax.tree.leaves, (traced, known, slow(*args, **kw)))):
            np.testing.assert_allclose(a, c, rtol=1e-9, atol=1e-9, err_msg=fast.__name__)
            np.testing.assert_allclose(b, c, rtol=1e-9, atol=1e-9, err_msg=fast.__name__)


def test_scalar_helpers():
    """The reciprocal without a division is correct to 1 ulp, NaN for x <= 0; pack undoes lift."""
    x = np.exp(np.random.default_rng(0).uniform(-600, 600, 10_000))
    y = np.asarray(jax.jit(jax.vmap(sc.recip))(x))
    assert np.abs(y * x - 1).max() <= 4.5e-16
    assert np.isnan(sc.recip(0.0)) and np.isnan(sc.recip(-2.0)) and np.isnan(sc.recip(np.nan))
    check_grads(sc.recip, (jnp.array(0.37),), order=2, modes=("fwd", "rev"))
    a, b = jnp.array([1.5, -np.inf, np.nan]), jnp.array([0.0, 2.0, -3.0])
    for out in (jax.vmap(sc.pack)(a, b), jax.vmap(lambda u, v: sc.pack(sc.lift(u), v))(a, b)):
        np.testing.assert_array_equal(out[0], a)
        np.testing.assert_array_equal(out[1], b)
    np.testing.assert_array_equal(sc.lift(a), np.stack([a, a], -1))
    check_grads(lambda u, v: jnp.stack(sc.pack(u * v, jnp.sin(u))), (jnp.array(0.3), jnp.array(1.2)), order=2)
    check_grads(lambda u, v: jnp.stack(sc.pack(sc.lift(u) * v, v)), (jnp.array(0.3), jnp.array(1.2)), order=2)
    # Numbers known at trace time fold; 0 is skipped, +-1 factors dropped.
    x = jnp.array(2.0)
    assert sc.add(1.5, 2.0) == 3.5 and sc.mul(1.5, 2.0) == 3.0 and sc.sub(1.5, 2.0) == -0.5
    assert sc.mul(x, 1.0) is x and sc.mul(-1.0, x) == -2.0 and sc.sub(0.0, x) == -2.0 and sc.add(0.0, x) is x
    assert sc.is_zero(sc.mul(x, 0.0)) and sc.is_zero(sc.add(1.0, -1.0)) and sc.is_zero(sc.neg(0.0))


def test_bad_input_shapes():
    model = jt.models.hirashima2008()
    z = jnp.zeros(13)
    with pytest.raises(ValueError, match=r"rnea: argument 'qd' has shape \(12,\), expected \(13,\)"):
        jt.rnea(model, z, jnp.zeros(12), z)
    with pytest.raises(ValueError, match=r"crba: argument 'q' has shape \(2, 13\), expected \(13,\)"):
        jt.crba(model, jnp.zeros((2, 13)))
    with pytest.raises(ValueError, match=r"argument 'f_ext' has shape \(13, 3\), expected \(13, 6\)"):
        jt.rnea(model, z, z, z, f_ext=jnp.zeros((13, 3)))
    with pytest.raises(ValueError, match=r"forward_dynamics: argument 'tau'"):
        jt.forward_dynamics(model, z, z, jnp.zeros(3))
    with pytest.raises(ValueError, match=r"joint_loads: argument 'frame'"):
        jt.joint_loads(model, z, z, z, frame="global")


@pytest.mark.parametrize(
    "joints, segments, message",
    [
        ([jt.Joint("a", "nope")], [], "joint 'a': unknown parent 'nope'"),
        ([jt.Joint("a", None, axis=(0, 0, 0))], [], "joint 'a': axis is zero"),
        ([jt.Joint("a", None, axis=(0, 0, 2))], [], "joint 'a': axis .* has norm 2, expected 1"),
        ([jt.Joint("a", None, type="spherical")], [], "joint 'a': type 'spherical'"),
        ([jt.Joint("a", None), jt.Joint("a", None)], [], "duplicate joint name"),
        ([jt.Joint("a", None)], [jt.Segment("s", "a", -1.0)], "segment 's': mass -1.0"),
        ([jt.Joint("a", None)], [jt.Segment("s", "b", 1.0)], "segment 's': unknown body 'b'"),
        (
            [jt.Joint("a", None)],
            [jt.Segment("s", "a", 1.0, inertia=[[1, 0.1, 0], [0, 1, 0], [0, 0, 1]])],
            "not symmetric",
        ),
        (
            [jt.Joint("a", None)],
            [jt.Segment("s", "a", 1.0, inertia=np.diag([1.0, -1.0, 1.0]))],
            "not positive semi-definite",
        ),
        (
            [jt.Joint("a", None)],
            [jt.Segment("s", "a", 1.0, inertia=np.diag([1.0, 1.0, 3.0]))],
            "triangle inequality",
        ),
        ([jt.Joint("a", None, position=(0, np.nan, 0))], [], "joint 'a' position: contains NaN"),
    ],
)
def test_model_validation(joints, segments, message):
    with pytest.raises(ValueError, match=message):
        jt.Model.build(joints, segments)


def test_export_is_text_with_the_dof_order():
    model = jt.models.hirashima2008()
    urdf, mjcf = jt.to_urdf(model), jt.to_mjcf(model)
    assert urdf.count("<joint") == 13 + len(model.marker_names)
    assert [line.split('"')[1] for line in mjcf.splitlines() if "<joint " in line] == list(model.dof_names)


def test_locked_dof_is_the_model_held_there(rng):
    """``Model.locked(dof, q)``: the other DOFs' markers, mass matrix and inverse dynamics are the full model's with
    that DOF held at ``q`` and still; on a random tree, a revolute and a prismatic DOF, each with children, segments
    and points on its body; and the 14-DOF thrower's ``elbow_VV`` locked at 0 is the 13-DOF one."""
    for kind in (jt.model.REVOLUTE, jt.model.PRISMATIC):
        model = random_tree(rng, 7, p_prismatic=0.0, p_massless=0.0)
        j = next(i for i in range(1, model.nq) if model.parents[i] >= 0 and i in model.parents)
        types = tuple(kind if i == j else t for i, t in enumerate(model.joint_types))
        model = dataclasses.replace(model, joint_types=types)
        qj = 0.7
        locked = model.locked(model.dof_names[j], qj)
        keep = [i for i in range(model.nq) if i != j]
        for q, qd, qdd in states(rng, locked.nq, 3):
            full = [np.insert(x, j, v) for x, v in ((q, qj), (qd, 0.0), (qdd, 0.0))]
            np.testing.assert_allclose(
                jt.marker_positions(locked, q), jt.marker_positions(model, full[0]), atol=1e-13
            )
            M = np.asarray(jt.crba(model, full[0]))
            np.testing.assert_allclose(jt.crba(locked, q), M[np.ix_(keep, keep)], atol=1e-11)
            np.testing.assert_allclose(
                jt.rnea(locked, q, qd, qdd), np.asarray(jt.rnea(model, *full))[keep], atol=1e-10
            )
    m13, m14 = jt.models.hirashima2008(), jt.models.hirashima2008(elbow_varus=True).locked("elbow_VV")
    assert m14.dof_names == m13.dof_names and m14.parents == m13.parents
    for a, b in zip(jax.tree.leaves(m14), jax.tree.leaves(m13)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="root DOF"):
        model.locked(model.dof_names[0])
