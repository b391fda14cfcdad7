"""Sensitivity studies: every gradient against central finite differences, the torque-amplitude gradient
against re-running the simulation, and a zero-spread Monte-Carlo against the nominal result."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import sensitivity as S
from jaxthrow.throwing.models import ELBOW_VARUS
from jaxthrow.throwing.synthetic import evaluate, sample_markers, synthetic_pitch

T_START = -0.02  # a short window keeps the forward simulations cheap
WIDTH, CENTRE = 0.01, -0.01


@pytest.fixture(scope="module")
def pitch():
    return synthetic_pitch()


@pytest.fixture(scope="module")
def inputs(pitch):
    return S.simulation_inputs(pitch.model, np.asarray(pitch.t), pitch.q, t_start=T_START)


@pytest.fixture(scope="module")
def grads(pitch, inputs):
    return S.release_speed_gradients(pitch.model, inputs, width_s=WIDTH, centre_s=CENTRE)


def speed(model, inputs, factors=None, amplitude=0.0, shift=0.0, dof=0):
    m = model if factors is None else S.scale_model(model, factors)
    tau = S.perturb_torques(inputs.t, inputs.tau, dof, amplitude, shift, WIDTH, CENTRE)
    return float(S.release_speed(m, inputs.t, tau, inputs.q0, inputs.qd0, t_start=T_START))


def central(f, h):
    return (f(h) - f(-h)) / (2 * h)


def test_zero_perturbation_is_exact(inputs):
    tau = S.perturb_torques(inputs.t, inputs.tau, np.arange(13), 0.0, 0.0, WIDTH, CENTRE)
    assert jnp.array_equal(tau, inputs.tau)
    assert jnp.array_equal(
        S.scale_model(synthetic_pitch().model, S.Factors.ones()).segment_inertia,
        synthetic_pitch().model.segment_inertia,
    )


def test_resimulated_speed_matches_pitch(pitch, grads):
    # the synthetic hand speed at release (forces from the spline of the 2000 Hz samples: to ~1e-7)
    q, qd, _ = evaluate(pitch.trajectory, jnp.zeros(1))
    assert float(grads.speed) == pytest.approx(float(S.hand_speed(pitch.model, q[0], qd[0])), rel=1e-6)


@pytest.mark.parametrize("field,seg", [("mass", 2), ("com", 3), ("inertia", 1), ("length", 2)])
def test_factor_gradients_vs_fd(pitch, inputs, grads, field, seg):
    def f(h):
        fac = S.Factors.ones()._asdict()
        fac[field] = fac[field].at[seg].add(h)
        return speed(pitch.model, inputs, S.Factors(**fac))

    fd = central(f, 1e-5)
    assert getattr(grads.factors, field)[seg] == pytest.approx(fd, rel=1e-5)


def test_model_array_gradient_vs_fd(pitch, inputs, grads):
    k = pitch.model.segment_index("forearm")

    def f(h):
        m = pitch.model
        return speed(eqx.tree_at(lambda m: m.segment_mass, m, m.segment_mass.at[k].add(h)), inputs)

    assert grads.segment_mass[k] == pytest.approx(central(f, 1e-6), rel=1e-5)
    # chain rule: the mass factor's gradient is the mass gradient times the mass
    assert float(grads.factors.mass[2]) == pytest.approx(
        float(grads.segment_mass[k] * pitch.model.segment_mass[k]), rel=1e-12
    )


def test_zero_and_asymmetric_entries_vs_fd(pitch, inputs, grads):
    """The model's entries that are 0 (folded in the forward pass) and an asymmetric change of an inertia tensor:
    the gradient along them against central differences (one direction through all of them)."""
    m = pitch.model
    fa, ua = m.segment_index("forearm"), m.segment_index("upper_arm")
    arrays = ("segment_com", "segment_inertia", "joint_position")
    zero = (
        jnp.zeros_like(m.segment_com).at[fa, 0].set(0.3).at[ua, 2].set(-0.2),  # 0 in the model
        jnp.zeros_like(m.segment_inertia).at[fa, 0, 1].set(0.02).at[ua, 2, 0].set(-0.01),  # asymmetric
        jnp.zeros_like(m.joint_position).at[m.dof_index("wrist_FE"), 2].set(0.4),
    )
    for a, d in zip(arrays[::2], zero[::2]):
        assert jnp.all(getattr(m, a)[jnp.nonzero(d)] == 0)

    def f(h):
        return speed(
            eqx.tree_at(
                lambda m: [getattr(m, a) for a in arrays],
                m,
                [getattr(m, a) + h * d for a, d in zip(arrays, zero)],
            ),
            inputs,
        )

    g = sum(float(jnp.sum(getattr(grads, a) * d)) for a, d in zip(arrays, zero))
    assert g == pytest.approx(central(f, 1e-6), rel=1e-6)


@pytest.mark.parametrize("dof", ["shoulder_IE", "elbow_EF"])
def test_torque_gradients_vs_fd_and_rerun(pitch, inputs, grads, dof):
    i = pitch.model.dof_index(dof)
    fa = central(lambda h: speed(pitch.model, inputs, amplitude=h, dof=i), 1e-5)
    fs = central(lambda h: speed(pitch.model, inputs, shift=h, dof=i), 1e-7)
    assert grads.amplitude[i] == pytest.approx(fa, rel=1e-5)
    assert grads.shift[i] == pytest.approx(fs, rel=1e-5)
    # a 1 % amplitude change re-simulated: the change is the gradient's prediction to second order (measured on
    # the fastball: 5.3 % above it for shoulder_IE, 2.9 % below for elbow_EF)
    dv = speed(pitch.model, inputs, amplitude=0.01, dof=i) - float(grads.speed)
    assert dv == pytest.approx(0.01 * float(grads.amplitude[i]), rel=7e-2)


@pytest.mark.slow  # ~35 s: IK's implicit gradients compile slowly
def test_front_end_gradients_vs_fd(pitch):
    tr = sample_markers(pitch, rate=500.0)
    tm = tr.time - 0.4
    sel = (tm > -0.06) & (tm < 0.03)
    tm, X = tm[sel], jnp.asarray(tr.markers[sel])
    tg = np.arange(-40, 1) / 2000.0
    q0 = evaluate(pitch.trajectory, tg[:1])[0][0]
    el = pitch.model.dof_index("elbow_EF")

    def peak(X, fc):
        return jnp.max(jnp.abs(S.front_end(pitch.model, tm, X, fc, tg, q0).tau[:, el]))

    f = jax.jit(peak)
    gX, gf = jax.jit(jax.grad(peak, argnums=(0, 1)))(X, 30.0)
    assert gf == pytest.approx(float(central(lambda h: f(X, 30.0 + h), 1e-3)), rel=1e-5)
    d = jax.random.normal(jax.random.key(0), X.shape) * 1e-3
    fd = central(lambda h: f(X + h * d, 30.0), 1e-3)
    assert float(jnp.sum(gX * d)) == pytest.approx(float(fd), rel=1e-5)


@pytest.mark.slow  # ~110 s: the Monte-Carlo's vmapped induced accelerations and their Jacobian compile slowly
def test_monte_carlo_zero_spread_is_nominal(pitch):
    t = np.asarray(pitch.t)
    sel = (t >= -0.02 - 1e-9) & (t <= 1e-9)
    args = (t[sel], pitch.q[sel], pitch.qd[sel], pitch.qdd[sel])
    u = S.bsip_uncertainty(pitch.model, *args, jax.random.key(0), n=3, spread=(0.0, 0.0, 0.0), batch=3)
    for s, n in zip(u.samples, u.nominal):
        assert jnp.array_equal(s, jnp.broadcast_to(n, s.shape))
    for s in u.linear_std:
        assert jnp.all(s == 0)
    for s, n in zip(u.std, u.nominal):  # the std of equal numbers, to round-off
        assert jnp.all(s <= 1e-14 * jnp.maximum(jnp.abs(n), 1.0))
    nominal = S.outcome(pitch.model, *args)  # unscaled, unbatched
    for a, b in zip(u.nominal, nominal):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


@pytest.mark.slow  # ~40 s: compiles the outcome's 15-component decomposition
def test_outcome_matches_induced_accelerations(pitch):
    from jaxthrow import induced_accelerations

    t = np.asarray(pitch.t)
    k = int(np.argmin(np.abs(t + 0.01)))
    out = S.outcome(
        pitch.model,
        t[k - 1 : k + 1],
        pitch.q[k - 1 : k + 1],
        pitch.qd[k - 1 : k + 1],
        pitch.qdd[k - 1 : k + 1],
    )
    ia = jax.vmap(lambda q, qd, tau: induced_accelerations(pitch.model, q, qd, tau))(
        pitch.q[k - 1 : k + 1], pitch.qd[k - 1 : k + 1], pitch.tau[k - 1 : k + 1]
    )
    np.testing.assert_allclose(out.contribution, S.trapezoid(t[k - 1 : k + 1], ia), rtol=1e-10, atol=1e-12)


@pytest.mark.slow  # ~15 s
def test_outcome_jacobian_vs_fd(pitch):
    t = np.asarray(pitch.t)
    sel = (t >= -0.01 - 1e-9) & (t <= -0.005 + 1e-9)
    args = (t[sel], pitch.q[sel], pitch.qd[sel], pitch.qdd[sel])
    d = S.Factors(*(jnp.array([0.3, -0.5, 1.0, 0.7]) for _ in range(3)), jnp.zeros(4))

    def f(h):
        fac = jax.tree.map(lambda o, v: o + h * v, S.Factors.ones(), d)
        o = S.outcome(S.scale_model(pitch.model, fac), *args)
        return jnp.concatenate([o.peak_torque, o.peak_varus[None], o.contribution[8]])

    _, jv = jax.jvp(f, (0.0,), (1.0,))
    np.testing.assert_allclose(jv, central(f, 1e-6), rtol=1e-5, atol=1e-8 * float(jnp.max(jnp.abs(jv))))


@pytest.mark.slow  # ~50 s: compiles the 14-DOF outcome
def test_outcome_prescribes_elbow_varus_as_the_pipeline_does(pitch):
    """On the 14-DOF model the outcome's induced accelerations move elbow_VV as measured (the pipeline's stage 7,
    ``iaa.prescribed_accelerations``), not by its torque: all sources still sum to the change of velocity, and
    elbow_VV's row holds only its own motion."""
    from jaxthrow.analysis.iaa import prescribed_accelerations

    model = jt.models.hirashima2008(elbow_varus=True)
    iv = model.dof_index(ELBOW_VARUS)
    t = np.asarray(pitch.t)
    k = int(np.argmin(np.abs(t + 0.01)))
    t = t[k - 1 : k + 2]
    w, a = 40.0, 0.05  # a varus of 0.05 rad at 40 rad/s
    q, qd, qdd = (
        np.insert(np.asarray(x)[k - 1 : k + 2], iv, v, axis=1)
        for x, v in zip(
            (pitch.q, pitch.qd, pitch.qdd),
            (a * np.sin(w * t), a * w * np.cos(w * t), -a * w**2 * np.sin(w * t)),
        )
    )
    out = S.outcome(model, t, q, qd, qdd)

    def ref(q, qd, qdd):
        tau = jt.rnea(model, q, qd, qdd)
        return prescribed_accelerations(model, q, qd, qdd, tau, None, (iv,))[0]

    ia = jax.vmap(ref)(q, qd, qdd)
    np.testing.assert_allclose(out.contribution, S.trapezoid(t, ia), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(out.contribution.sum(axis=1), S.trapezoid(t, qdd), rtol=1e-9, atol=1e-9)
    others = np.delete(np.asarray(out.contribution[iv]), iv)
    assert np.all(others == 0) and out.contribution[iv, iv] != 0
