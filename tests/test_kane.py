"""Kane's method and the 7-DOF arm of Liu & Gao: against RNEA and an independent SymPy KanesMethod.

The SymPy derivation takes 20-50 s on two shared cores; its numeric code is generated once into
``tests/_cache/`` and regenerated whenever the derivation's source or the SymPy version changes (or
the file is missing).
"""

import hashlib
import importlib.util
import inspect
import os
import tempfile
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from trees import random_inertia, random_rotation, random_tree

import jaxthrow as jt
from jaxthrow import kane
from jaxthrow.throwing.models import LIU_GAO_DOFS, liu_gao, liu_gao_from_hirashima

CACHE = Path(__file__).parent / "_cache" / "kane_liu_gao_sympy.py"
TOL = 1e-9


@jax.jit
def kane_and_rnea(model, q, qd, qdd, speeds, base, f_ext):
    """``kane.torques`` (``speeds=None``: the paper's pseudo-velocities), ``rnea`` and the joint
    moments (body axes), one compile."""
    r = kane.torques(model, q, qd, qdd, kane.liu_gao_speeds if speeds is None else speeds, base, f_ext)
    return (
        r,
        jt.rnea(model, q, qd, qdd, f_ext, base=base),
        jt.joint_loads(model, q, qd, qdd, f_ext, base).moment,
    )


# --- The SymPy reference -------------------------------------------------------------------------


def _derive():
    """The 3-body arm (+ ball) on a moving trunk by ``sympy.physics.mechanics.KanesMethod``.

    Trunk frame A: body X-Y-Z angles ``a(t)`` in the world N; shoulder O at ``s(t)``. Upper arm
    ``B1 = A Rx(q1) Ry(q2) Rz(q3)``, forearm ``B2 = B1 Ry(q4) Rz(q5)`` about the elbow E, hand
    ``B3 = B2 Rx(q6) Rz(q7)`` about the wrist W; general CoMs, inertias and joint offsets. Speeds:
    the paper's pseudo-velocities (kinematic equations as printed), the upper arm's angular
    velocity being ``u1 B1.x + u2 B1.y + u3 B1.z``. Loads: gravity, the shoulder moment
    ``tau1..3`` in B1, joint torques ``tau4..7`` about the elbow and wrist axes.

    Returns ``{function name: (arguments [(name, symbols)], outputs [Matrix])}``.
    """
    import sympy as sm
    import sympy.physics.mechanics as me

    t = me.dynamicsymbols._t
    q, u = me.dynamicsymbols("q1:8"), me.dynamicsymbols("u1:8")
    a, s = me.dynamicsymbols("a1:4"), me.dynamicsymbols("s1:4")
    tau = sm.symbols("tau1:8")
    e, w, cb = sm.symbols("e1:4"), sm.symbols("w1:4"), sm.symbols("cb1:4")
    seg = [(sm.Symbol(f"m{i}"), sm.symbols(f"c{i}_1:4"), sm.symbols(f"I{i}_1:7")) for i in (1, 2, 3)]
    mb, g = sm.symbols("mb g")
    params = [*e, *w] + [x for m, c, I in seg for x in (m, *c, *I)] + [mb, *cb, g]

    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Body", a, "XYZ")
    F1 = A.orientnew("F1", "Axis", (q[0], A.x))
    F2 = F1.orientnew("F2", "Axis", (q[1], F1.y))
    B1 = F2.orientnew("B1", "Axis", (q[2], F2.z))
    B1.set_ang_vel(N, u[0] * B1.x + u[1] * B1.y + u[2] * B1.z)
    F3 = B1.orientnew("F3", "Axis", (q[3], B1.y))
    B2 = F3.orientnew("B2", "Axis", (q[4], F3.z))
    F4 = B2.orientnew("F4", "Axis", (q[5], B2.x))
    B3 = F4.orientnew("B3", "Axis", (q[6], F4.z))

    def vec(F, x):
        return x[0] * F.x + x[1] * F.y + x[2] * F.z

    O0 = me.Point("O0")
    O0.set_vel(N, 0)
    O = O0.locatenew("O", vec(N, s))
    O.set_vel(N, O.pos_from(O0).dt(N))
    E = O.locatenew("E", vec(B1, e))
    E.v2pt_theory(O, N, B1)
    W = E.locatenew("W", vec(B2, w))
    W.v2pt_theory(E, N, B2)
    bodies, loads = [], []
    for k, ((m, c, I), (P, B)) in enumerate(zip(seg, ((O, B1), (E, B2), (W, B3)))):
        G = P.locatenew(f"G{k}", vec(B, c))
        G.v2pt_theory(P, N, B)
        bodies.append(me.RigidBody(f"body{k}", G, B, m, (me.inertia(B, *I), G)))
        loads.append((G, -m * g * N.z))
    P = W.locatenew("P", vec(B3, cb))
    P.v2pt_theory(W, N, B3)
    bodies.append(me.Particle("ball", P, mb))
    loads.append((P, -mb * g * N.z))
    loads += [
        (B1, vec(B1, tau[:3]) - tau[3] * B1.y),
        (F3, tau[3] * B1.y - tau[4] * F3.z),
        (B2, tau[4] * F3.z - tau[5] * B2.x),
        (F4, tau[5] * B2.x - tau[6] * F4.z),
        (B3, tau[6] * F4.z),
    ]

    w0, qd = A.ang_vel_in(N), [x.diff(t) for x in q]
    c2, s2, c3, s3 = sm.cos(q[1]), sm.sin(q[1]), sm.cos(q[2]), sm.sin(q[2])
    u_of_qd = [
        w0.dot(B1.x) + qd[0] * c2 * c3 + qd[1] * s3,
        w0.dot(B1.y) - qd[0] * c2 * s3 + qd[1] * c3,
        w0.dot(B1.z) + qd[0] * s2 + qd[2],
    ] + qd[3:]
    km = me.KanesMethod(N, q, u, kd_eqs=[ui - x for ui, x in zip(u, u_of_qd)])
    fr, frstar = km.kanes_equations(bodies, loads)
    # fr + frstar = A tau + b (tau enters fr only).
    A_tau = fr.jacobian(tau)
    b = fr.subs({x: 0 for x in tau}) + frstar

    rep = {}
    for x in (*q, *u, *a, *s):
        n = x.func.__name__
        rep[x.diff(t, 2)], rep[x.diff(t)], rep[x] = sm.symbols(f"{n}_dd {n}_d {n}")
    sym = lambda xs, n=0: [rep[x.diff(t, n) if n else x] for x in xs]
    M = lambda e: me.msubs(sm.Matrix(e), rep)
    return {
        "base": (
            [("a", sym(a)), ("ad", sym(a, 1)), ("add", sym(a, 2))],
            [M(N.dcm(A)), M(w0.to_matrix(N)), M(A.ang_acc_in(N).to_matrix(N))],
        ),
        "speeds": (
            [
                ("q", sym(q)),
                ("qd", sym(q, 1)),
                ("qdd", sym(q, 2)),
                ("a", sym(a)),
                ("ad", sym(a, 1)),
                ("add", sym(a, 2)),
            ],
            [M(u_of_qd), M([x.diff(t) for x in u_of_qd])],
        ),
        "forces": (
            [
                ("q", sym(q)),
                ("u", sym(u)),
                ("ud", sym(u, 1)),
                ("a", sym(a)),
                ("sdd", sym(s, 2)),
                ("p", params),
            ],
            [M(A_tau), M(b)],
        ),
    }


def _codegen(stages, digest):
    """Python source (``math`` only) of one function per stage, each returning flat lists."""
    import sympy as sm
    from sympy.printing.pycode import pycode

    out = [
        "# Generated by tests/test_kane.py (_derive, SymPy KanesMethod). Do not edit.",
        "# ruff: noqa",
        "# fmt: off",
        "import math",
        "",
        f"HASH = {digest!r}",
        "",
    ]
    for name, (args, exprs) in stages.items():
        known = {x for _, xs in args for x in xs}
        flat = [x for e in exprs for x in e]
        extra = set().union(*(x.free_symbols for x in flat)) - known
        if extra:
            raise RuntimeError(f"stage {name!r}: symbols {extra} are not arguments")
        out.append(f"def {name}({', '.join(n for n, _ in args)}):")
        out += [f"    {', '.join(map(str, xs))}, = {n}" for n, xs in args]
        reps, red = sm.cse(flat)
        out += [f"    {k} = {pycode(v)}" for k, v in reps]
        k, parts = 0, []
        for e in exprs:
            parts.append("[" + ", ".join(pycode(x) for x in red[k : k + len(e)]) + "]")
            k += len(e)
        out += [f"    return ({', '.join(parts)},)", "", ""]
    return "\n".join(out).rstrip() + "\n"


def _digest():
    import sympy

    src = inspect.getsource(_derive) + inspect.getsource(_codegen) + sympy.__version__
    return hashlib.sha256(src.encode()).hexdigest()[:16]


def _load(path):
    spec = importlib.util.spec_from_file_location("kane_liu_gao_sympy", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def ref():
    """The generated SymPy reference module, regenerated if missing or stale."""
    digest = _digest()
    if CACHE.exists():
        mod = _load(CACHE)
        if getattr(mod, "HASH", None) == digest:
            return mod
    code = _codegen(_derive(), digest)
    CACHE.parent.mkdir(exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=CACHE.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(code)
    os.chmod(tmp, 0o644)
    os.replace(tmp, CACHE)
    return _load(CACHE)


def _params(arm):
    """The reference's parameter vector from a 7-DOF arm (elbow, wrist offsets; segments; g)."""
    seg = [arm.segment_index(s) for s in ("upper_arm", "forearm", "hand")]
    p = [*np.asarray(arm.joint_position[3]), *np.asarray(arm.joint_position[5])]
    for s in seg:
        I = np.asarray(arm.segment_inertia[s])
        p += [float(arm.segment_mass[s]), *np.asarray(arm.segment_com[s])]
        p += [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[1, 2], I[2, 0]]
    b = arm.segment_index("ball")
    assert np.all(np.asarray(arm.segment_inertia[b]) == 0.0)  # a particle in the reference
    np.testing.assert_array_equal(arm.gravity[:2], 0.0)
    return p + [float(arm.segment_mass[b]), *np.asarray(arm.segment_com[b]), -float(arm.gravity[2])]


def _reference(ref, arm, q, qd, qdd, a, ad, add, s, sd, sdd):
    """SymPy's joint forces in the u-coordinates, its ``u``, and the matching ``BaseMotion``."""
    R, w, dw = (np.reshape(x, shape) for x, shape in zip(ref.base(a, ad, add), ((3, 3), (3,), (3,))))
    u, ud = ref.speeds(q, qd, qdd, a, ad, add)
    A, b = ref.forces(q, u, ud, a, sdd, _params(arm))
    T = np.linalg.solve(np.reshape(A, (7, 7)), -np.asarray(b))
    return T, np.asarray(u), jt.BaseMotion(R, s, w, sd, dw, sdd)


def _perturbed_arm(rng):
    """The default arm with off-axis CoMs and joint offsets and full inertia tensors."""
    arm = liu_gao()
    ns = len(arm.segment_names)
    com = arm.segment_com + rng.normal(scale=0.03, size=(ns, 3))
    I = np.stack([random_inertia(rng, float(m)) * 0.1 for m in arm.segment_mass])
    I[arm.segment_index("ball")] = 0.0
    pos = arm.joint_position.at[jnp.array([3, 5])].add(rng.normal(scale=0.03, size=(2, 3)))
    fields = lambda m: (m.segment_com, m.segment_inertia, m.joint_position)
    return eqx.tree_at(fields, arm, (com, jnp.asarray(I), pos))


def _state(rng, n, q_range=np.pi):
    """Random ``q, qd, qdd (n,)``."""
    return rng.uniform(-q_range, q_range, n), rng.normal(scale=3.0, size=n), rng.normal(scale=30.0, size=n)


def _arm_states(rng, n):
    """Random arm states (|cos q2| > 0.2, away from the shoulder's lock) and trunk motions."""
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, 7)
        q[1] = rng.uniform(-1.3, 1.3) + rng.choice([0.0, np.pi])
        qd, qdd = rng.normal(scale=5.0, size=7), rng.normal(scale=50.0, size=7)
        trunk = rng.uniform(-np.pi, np.pi, 3), rng.normal(scale=3.0, size=3), rng.normal(scale=30.0, size=3)
        shoulder = rng.normal(size=3), rng.normal(scale=2.0, size=3), rng.normal(scale=10.0, size=3)
        yield (q, qd, qdd, *trunk, *shoulder)


# --- Tests ---------------------------------------------------------------------------------------


def test_arm_on_moving_trunk_kane_rnea_sympy(rng, ref):
    """7-DOF arm, paper's u, moving trunk and gravity: Kane = SymPy (u-coordinates), W^T Kane = RNEA."""
    worst = {"kane_rnea": 0.0, "kane_sympy": 0.0, "rnea_sympy": 0.0, "u": 0.0, "shoulder_moment": 0.0}
    for arm in (liu_gao(), _perturbed_arm(rng)):
        for q, qd, qdd, a, ad, add, s, sd, sdd in _arm_states(rng, 6):
            T, u, base = _reference(ref, arm, q, qd, qdd, a, ad, add, s, sd, sdd)
            r, tau, moment = kane_and_rnea(arm, q, qd, qdd, None, base, None)
            assert np.abs(tau).max() > 1.0
            # tau[:3]: the trunk's moment on the arm about the shoulder centre, in upper-arm axes.
            worst["shoulder_moment"] = max(worst["shoulder_moment"], np.abs(r.tau[:3] - moment[2]).max())
            worst["kane_rnea"] = max(worst["kane_rnea"], np.abs(np.asarray(r.tau_qd) - tau).max())
            worst["kane_sympy"] = max(worst["kane_sympy"], np.abs(np.asarray(r.tau) - T).max())
            worst["rnea_sympy"] = max(worst["rnea_sympy"], np.abs(np.asarray(r.W).T @ T - tau).max())
            worst["u"] = max(worst["u"], np.abs(np.asarray(r.u) - u).max())
    print("max abs differences (N m, rad/s):", worst)
    assert max(worst.values()) <= TOL


def test_pseudo_velocities_are_the_upper_arms_angular_velocity(rng):
    """u1..u3 = the upper arm's angular velocity in its own frame; uj = qdj; qd_from_u inverts."""
    arm = liu_gao()

    @jax.jit
    def check(q, qd, base):
        sp = kane.liu_gao_speeds(arm, q, base)
        u = sp.W @ qd + sp.w
        w_arm = jt.forward_kinematics(arm, q, qd, base=base).w[arm.dof_index("shoulder_FE")]
        return u, w_arm, kane.qd_from_u(sp, u), jnp.linalg.det(sp.W)

    for q, qd, _, _a, ad, _, s, sd, _ in _arm_states(rng, 4):
        u, w_arm, qd_back, det = check(q, qd, jt.BaseMotion(random_rotation(rng), s, ad, sd))
        np.testing.assert_allclose(u[:3], w_arm, atol=1e-12)
        np.testing.assert_array_equal(u[3:], qd[3:])
        np.testing.assert_allclose(qd_back, qd, atol=1e-12)
        np.testing.assert_allclose(det, np.cos(q[1]), atol=1e-12)


def test_kane_equals_rnea_13dof_and_random_trees(rng):
    """Generality: the 13-DOF model with u = qd (and external wrenches); random trees on a moving
    base with random speeds u = W qd + w (W^T tau does not depend on the choice of W)."""
    worst = 0.0
    m13 = jt.models.hirashima2008()
    q0, qd0, qdd0 = jt.models.sample_state(m13)
    cases = [(m13, q0, qd0, qdd0, kane.joint_rates(m13, q0), None, np.zeros((13, 6)))]
    for _ in range(3):
        q, qd, qdd = _state(rng, 13)
        cases.append((m13, q, qd, qdd, kane.joint_rates(m13, q), None, rng.normal(size=(13, 6))))
    nq = 8
    tree = random_tree(rng, nq)
    for _ in range(4):
        W = kane.Speeds(np.eye(nq) + 0.3 * rng.normal(size=(nq, nq)), rng.normal(size=nq))
        base = jt.BaseMotion(random_rotation(rng), *(rng.normal(scale=k, size=3) for k in (1, 3, 2, 30, 10)))
        cases.append((tree, *_state(rng, nq), W, base, rng.normal(size=(nq, 6))))
    for model, q, qd, qdd, s, base, f in cases:
        r, tau, _ = kane_and_rnea(model, q, qd, qdd, s, base, f)
        assert np.abs(tau).max() > 1.0
        worst = max(worst, np.abs(np.asarray(r.tau_qd) - tau).max())
        np.testing.assert_allclose(r.u, s.W @ qd + s.w, atol=1e-12)
    print(f"max abs difference Kane vs RNEA (13-DOF, random trees): {worst:.2e} N m")
    assert worst <= TOL


def _shoulder_xyz(R):
    """Body X-Y-Z angles of ``R = Rx(q1) Ry(q2) Rz(q3)``."""
    return jnp.stack([jnp.arctan2(-R[1, 2], R[2, 2]), jnp.arcsin(R[0, 2]), jnp.arctan2(-R[0, 1], R[0, 0])])


def test_from_hirashima_matches_the_13dof_arm(rng):
    """With elbow_PS = wrist_UR = 0 the 13-DOF arm is a pose of the 7-DOF arm: the same markers and
    the same joint loads (world frame) at the shoulder, elbow and wrist, on the derived trunk motion."""
    m13 = jt.models.hirashima2008()
    i = {n: m13.dof_index(n) for n in m13.dof_names}
    zero = [i["elbow_PS"], i["wrist_UR"]]

    def q7_of(q13):
        k = jt.forward_kinematics(m13, q13)
        R = k.R[i["trunk_LR"]].T @ k.R[i["shoulder_IE"]]
        z = jnp.zeros(())
        return jnp.concatenate([_shoulder_xyz(R), jnp.stack([z, q13[i["elbow_EF"]], z, q13[i["wrist_FE"]]])])

    def rate(q13, qd13):
        return jax.jvp(q7_of, (q13,), (qd13,))[1]

    @jax.jit
    def both(q, qd, qdd):
        arm, base = liu_gao_from_hirashima(m13, q, qd, qdd)
        q7, qd7 = q7_of(q), rate(q, qd)
        qdd7 = jax.jvp(lambda x: rate(x, qd), (q,), (qd,))[1] + rate(q, qdd)
        x13, x7 = jt.marker_positions(m13, q), jt.marker_positions(arm, q7, base)
        l13 = jt.joint_loads(m13, q, qd, qdd, frame="world")
        l7 = jt.joint_loads(arm, q7, qd7, qdd7, base=base, frame="world")
        return x13, x7, l13, l7, arm

    worst = 0.0
    for _ in range(4):
        q, qd, qdd = _state(rng, 13, 1.2)
        q[zero], qd[zero], qdd[zero] = 0.0, 0.0, 0.0
        x13, x7, l13, l7, arm = both(q, qd, qdd)
        for n in ("SHO", "ELB", "MP"):
            np.testing.assert_allclose(x7[arm.marker_index(n)], x13[m13.marker_index(n)], atol=1e-12)
        for j13, j7 in (("shoulder_FE", "shoulder_AA"), ("elbow_EF", "elbow_PS"), ("wrist_FE", "wrist_UR")):
            a, b = i[j13], arm.dof_index(j7)
            assert np.abs(l13.moment[a]).max() > 0.1
            worst = max(
                worst, np.abs(l7.force[b] - l13.force[a]).max(), np.abs(l7.moment[b] - l13.moment[a]).max()
            )
    print(f"max abs difference of the joint loads, 7-DOF vs 13-DOF: {worst:.2e} N, N m")
    assert worst <= TOL


def test_model_and_errors():
    arm = liu_gao()
    assert arm.dof_names == LIU_GAO_DOFS and arm.segment_names == ("upper_arm", "forearm", "hand", "ball")
    np.testing.assert_allclose(jnp.sum(arm.segment_mass), 88.0 * (0.0271 + 0.0162 + 0.0061) + 0.145)
    assert liu_gao(ball_mass=None).segment_names == ("upper_arm", "forearm", "hand")
    up = arm.segment_index("upper_arm")
    np.testing.assert_allclose(arm.segment_com[up], [0.0, -0.5772 * 0.30, 0.0])
    np.testing.assert_allclose(arm.segment_inertia[up, 1, 1], 0.0271 * 88.0 * (0.158 * 0.30) ** 2)
    with pytest.raises(ValueError, match="liu_gao: forearm_length = -0.2"):
        liu_gao(forearm_length=-0.2)
    m13 = jt.models.hirashima2008()
    z13, z7 = jnp.zeros(13), jnp.zeros(7)
    with pytest.raises(ValueError, match="liu_gao_speeds: model has DOFs"):
        kane.torques(m13, z13, z13, z13, kane.liu_gao_speeds)
    with pytest.raises(ValueError, match=r"'speeds' gives W \(7, 7\) and w \(7,\), expected \(13, 13\)"):
        kane.torques(m13, z13, z13, z13, kane.Speeds(jnp.eye(7), z7))
    with pytest.raises(ValueError, match=r"kane.torques: argument 'qdd' has shape \(7,\)"):
        kane.torques(m13, z13, z13, z7)
    with pytest.raises(ValueError, match=r"liu_gao_from_hirashima: argument 'q' has shape \(7,\)"):
        liu_gao_from_hirashima(m13, z7, z13, z13)
