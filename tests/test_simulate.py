"""Forward re-simulation: the synthetic pitch re-simulated to release, RK4's order, a closed form,
gradients against finite differences, argument checks."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import synthetic
from jaxthrow.analysis.signal import spline_eval, spline_fit
from jaxthrow.analysis.simulate import marker_errors_mm, resimulate
from jaxthrow.rbd.model import PRISMATIC, REVOLUTE


@pytest.fixture(scope="module")
def pitch():
    return synthetic.synthetic_pitch()


def _index(pitch, time):
    k = int(np.argmin(np.abs(np.asarray(pitch.t) - time)))
    assert pitch.t[k] == pytest.approx(time, abs=1e-12)
    return k


def _ball_in_hand_tau(pitch):
    """The pitch's forces with the sample at release recomputed with the ball in the hand: the forces of
    the model valid over [-150, 0] ms (the pitch's own sample at 0 is the released model's)."""
    k = _index(pitch, 0.0)
    tau_r = jt.rnea(pitch.model, pitch.q[k], pitch.qd[k], pitch.qdd[k])
    return pitch.tau.at[k].set(tau_r)


def _arm(gravity=(0.0, 0.0, -9.80665)):
    """A planar two-link arm (shoulder, elbow about Z) on a sliding base (along X), hand marker MP."""
    joints = [
        jt.Joint("slide", None, PRISMATIC, (1, 0, 0)),
        jt.Joint("shoulder", "slide", REVOLUTE, (0, 0, 1)),
        jt.Joint("elbow", "shoulder", REVOLUTE, (0, 0, 1), (0.3, 0, 0)),
    ]
    segments = [
        jt.Segment("base", "slide", 5.0),
        jt.Segment("upper", "shoulder", 2.0, (0.15, 0, 0), np.diag([0.001, 0.015, 0.015])),
        jt.Segment("fore", "elbow", 1.5, (0.12, 0.01, 0), np.diag([0.001, 0.01, 0.01])),
    ]
    return jt.Model.build(joints, segments, [jt.Point("MP", "elbow", (0.28, 0, 0))], gravity)


def _arm_torques(t):
    return jnp.stack([5 * jnp.sin(20 * t), 8 * jnp.cos(15 * t) + 3, -4 * jnp.sin(30 * t + 0.5)], axis=1)


ARM_Q0, ARM_QD0 = jnp.array([0.0, 0.3, 0.8]), jnp.array([0.1, 2.0, -1.0])
ARM_T = jnp.linspace(-0.2, 0.1, 301)  # the arm's force samples, 1000 Hz (tests share compiled runs)


def test_pitch_resimulated_to_release(pitch):
    """From -150 ms with the exact state and the exact 2000 Hz forces, every marker at release is within
    0.5 mm of the exact pose (measured: <= 4e-5 mm; 3.2 mm with ``interpolation="linear"``)."""
    k0, kr = _index(pitch, -0.150), _index(pitch, 0.0)
    tau = _ball_in_hand_tau(pitch)
    sim = resimulate(pitch.model, pitch.t, tau, pitch.q[k0], pitch.qd[k0])
    assert sim.q.shape == sim.qd.shape == sim.qdd.shape == sim.tau.shape == (601, 13)
    np.testing.assert_allclose(np.asarray(sim.t)[[0, -1]], [-0.150, 0.0], atol=1e-15)
    np.testing.assert_allclose(sim.tau[::2], tau[k0 : kr + 1], atol=1e-9)  # the spline passes the samples
    err = np.asarray(marker_errors_mm(pitch.model, sim.q[-1], pitch.q[kr]))
    assert err.shape == (len(pitch.model.marker_names),)
    assert err.max() < 0.5
    assert err.max() < 1e-4
    np.testing.assert_allclose(sim.q[-1], pitch.q[kr], atol=1e-6)  # rad, m
    np.testing.assert_allclose(sim.qd[-1], pitch.qd[kr], rtol=0, atol=1e-3)  # rad/s (peaks ~100 rad/s)

    # The pitch's own forces (sample at 0 from the released model) still pass the 0.5 mm bar.
    own = resimulate(pitch.model, pitch.t, pitch.tau, pitch.q[k0], pitch.qd[k0])
    assert np.asarray(marker_errors_mm(pitch.model, own.q[-1], pitch.q[kr])).max() < 0.05


def test_rk4_fourth_order():
    """Against a run at dt / 8, halving the step divides the error by ~16 (same interpolated forces)."""
    model, t = _arm(), ARM_T
    tau = _arm_torques(t)
    run = lambda dt: resimulate(model, t, tau, ARM_Q0, ARM_QD0, -0.2, 0.0, dt).q[-1]
    ref = run(1e-3 / 8)
    e1, e2 = (float(jnp.abs(run(dt) - ref).max()) for dt in (2e-3, 1e-3))
    assert 1e-12 < e2 < e1
    assert 10 < e1 / e2 < 24


def test_constant_torque_closed_form():
    """One revolute DOF, no gravity, constant tau: ``q(t) = q0 + qd0 t + tau t^2 / (2 I)`` (RK4 is exact)."""
    I, torque = 0.05, 1.7
    model = jt.Model.build(
        [jt.Joint("hinge", None, REVOLUTE, (0, 0, 1))],
        [jt.Segment("bar", "hinge", 2.0, (0, 0, 0), np.diag([0.02, 0.03, I]))],
        [jt.Point("tip", "hinge", (0.5, 0, 0))],
        (0.0, 0.0, 0.0),
    )
    t = np.linspace(0.0, 0.2, 41)
    q0, qd0 = 0.3, -2.0
    sim = resimulate(model, t, np.full((41, 1), torque), [q0], [qd0], 0.0, 0.2, 1e-3)
    s = np.asarray(sim.t)
    np.testing.assert_allclose(sim.q[:, 0], q0 + qd0 * s + 0.5 * torque / I * s**2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sim.qd[:, 0], qd0 + torque / I * s, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sim.qdd[:, 0], torque / I, rtol=1e-12)


def _fd(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


def _hand_speed(model, sim):
    k = model.marker_index("MP")
    return jnp.linalg.norm(
        jax.jvp(lambda q: jt.marker_positions(model, q)[k], (sim.q[-1],), (sim.qd[-1],))[1]
    )


def test_gradients_match_finite_differences():
    """d(final hand speed) / d(torque scale), and along a direction in (q0, qd0, segment masses), by reverse
    mode through the scan, against central differences."""
    model, t = _arm(), ARM_T
    tau = _arm_torques(t)
    dq, dqd, dm = jnp.array([0.01, -0.2, 0.3]), jnp.array([0.5, 1.0, -2.0]), jnp.array([1.0, -0.5, 0.3])

    def speed(s, x):
        m = eqx.tree_at(lambda m: m.segment_mass, model, model.segment_mass + x * dm)
        return _hand_speed(m, resimulate(m, t, s * tau, ARM_Q0 + x * dq, ARM_QD0 + x * dqd, -0.2, 0.0, 1e-3))

    g = jax.grad(speed, argnums=(0, 1))(1.0, 0.0)
    fd = (_fd(lambda s: speed(s, 0.0), 1.0, 1e-4), _fd(lambda x: speed(1.0, x), 0.0, 1e-5))
    np.testing.assert_allclose(g, fd, rtol=1e-5)


@pytest.mark.slow
def test_pitch_gradient_of_hand_speed(pitch):
    """The same on the 13-DOF pitch, -20 .. 0 ms (slow: reverse mode through 13-DOF forward dynamics
    takes ~30 s or more to compile on the CPU)."""
    k0 = _index(pitch, -0.020)
    tau = _ball_in_hand_tau(pitch)
    speed = lambda s: _hand_speed(
        pitch.model, resimulate(pitch.model, pitch.t, s * tau, pitch.q[k0], pitch.qd[k0], -0.020, 0.0)
    )
    np.testing.assert_allclose(jax.grad(speed)(1.0), _fd(speed, 1.0, 1e-5), rtol=1e-5)


def test_bad_arguments():
    model = _arm()
    t = jnp.linspace(0.0, 0.1, 11)
    tau = jnp.zeros((11, 3))
    args = (model, t, tau, ARM_Q0, ARM_QD0)
    with pytest.raises(ValueError, match="'t_start'"):
        resimulate(*args, -0.01, 0.05, 1e-3)
    with pytest.raises(ValueError, match="'t_end'"):
        resimulate(*args, 0.0, 0.11, 1e-3)
    with pytest.raises(ValueError, match="'t_end'"):
        resimulate(*args, 0.05, 0.05, 1e-3)
    with pytest.raises(ValueError, match="'dt'"):
        resimulate(*args, 0.0, 0.1, 0.3e-3)
    with pytest.raises(ValueError, match="'dt'"):
        resimulate(*args, 0.0, 0.1, -1e-3)
    with pytest.raises(ValueError, match="'tau'"):
        resimulate(model, t, tau[:, :2], ARM_Q0, ARM_QD0, 0.0, 0.1, 1e-3)
    with pytest.raises(ValueError, match="'tau'"):
        resimulate(model, t, tau[:-1], ARM_Q0, ARM_QD0, 0.0, 0.1, 1e-3)
    with pytest.raises(ValueError, match="'q0'"):
        resimulate(model, t, tau, ARM_Q0[:2], ARM_QD0, 0.0, 0.1, 1e-3)
    with pytest.raises(ValueError, match="'t'"):
        resimulate(model, t[::-1], tau, ARM_Q0, ARM_QD0, 0.0, 0.1, 1e-3)
    with pytest.raises(ValueError, match="'interpolation'"):
        resimulate(*args, 0.0, 0.1, 1e-3, interpolation="cubic")
    with pytest.raises(ValueError, match="'q_sim'"):
        marker_errors_mm(model, ARM_Q0[:2], ARM_Q0)


def _reference_resimulation(model, t, tau, q0, qd0, t_start, t_end, dt):
    """RK4 as the re-simulation computed it before its adjoint (issue 18): a checkpointed scan of steps through
    :func:`jaxthrow.forward_dynamics`, whose derivatives come from the world-frame path. Final state, and qdd at
    the start of every step."""
    n = round((t_end - t_start) / dt)
    times = t_start + 0.5 * dt * np.arange(2 * n + 1)
    tau_t = spline_eval(spline_fit(jnp.asarray(t), tau), jnp.asarray(times))
    f = lambda q, qd, tau: jt.forward_dynamics(model, q, qd, tau)

    @jax.checkpoint
    def step(state, taus):
        q, qd = state
        t1, t2, t3 = taus
        k1 = f(q, qd, t1)
        k2 = f(q + dt / 2 * qd, qd + dt / 2 * k1, t2)
        k3 = f(q + dt / 2 * (qd + dt / 2 * k1), qd + dt / 2 * k2, t2)
        k4 = f(q + dt * (qd + dt / 2 * k2), qd + dt * k3, t3)
        q = q + dt / 6 * (qd + 2 * (qd + dt / 2 * k1) + 2 * (qd + dt / 2 * k2) + (qd + dt * k3))
        return (q, qd + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)), k1

    (q, qd), qdd = jax.lax.scan(step, (q0, qd0), (tau_t[0:-1:2], tau_t[1::2], tau_t[2::2]))
    return q, qd, qdd


@pytest.mark.slow  # ~30 s: the reference's world-frame derivatives compile slowly, even on the arm
def test_adjoint_matches_the_reference_gradients():
    """The discrete adjoint's gradients (every array of the model the world-frame path differentiates exactly,
    the forces, the initial state; outputs at the end and along the way) equal those of reverse mode through
    the reference RK4 (:func:`_reference_resimulation`), to round-off."""
    model = _arm()
    sel = np.asarray(ARM_T) <= 1e-12  # the samples of the window, so that both splines pass the same ones
    t, tau = ARM_T[sel], _arm_torques(ARM_T[sel])
    w = jnp.array([0.3, -1.2, 0.7])

    def new(model, tau, q0, qd0):
        sim = resimulate(model, t, tau, q0, qd0, -0.2, 0.0, 2e-3)
        return jnp.sum(w * sim.q[-1]) + 0.1 * jnp.sum(w * sim.qd[-1]) + 1e-3 * jnp.sum(sim.qdd[:-1] * w)

    def ref(model, tau, q0, qd0):
        q, qd, qdd = _reference_resimulation(model, t, tau, q0, qd0, -0.2, 0.0, 2e-3)
        return jnp.sum(w * q) + 0.1 * jnp.sum(w * qd) + 1e-3 * jnp.sum(qdd * w)

    args = (model, tau, ARM_Q0, ARM_QD0)
    (v, g), (v_ref, g_ref) = (jax.value_and_grad(f, argnums=(0, 1, 2, 3))(*args) for f in (new, ref))
    assert float(v) == pytest.approx(float(v_ref), rel=1e-12)
    for name in ("segment_mass", "segment_com", "segment_inertia", "joint_position", "gravity"):
        a, b = getattr(g[0], name), getattr(g_ref[0], name)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(b))), err_msg=name)
    for a, b in zip(g[1:], g_ref[1:]):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(b))))


def test_axis_and_rotation_gradients_vs_fd():
    """The joints' axes and rotations: the adjoint differentiates the computed function in every direction
    (through the whole scalar forward dynamics), against central differences; also an entry that is 0."""
    model, t = _arm(), ARM_T
    tau = _arm_torques(t)
    da = jnp.array([[0.0, 0.3, -0.2], [0.1, 0.0, 0.4], [0.2, -0.1, 0.0]])  # axis (0, 0, 1)'s zero entries too
    dR = jnp.array([[0.0, 0.2, 0.0], [-0.1, 0.0, 0.3], [0.0, 0.1, 0.05]])

    def speed(x):
        m = eqx.tree_at(
            lambda m: (m.joint_axis, m.joint_rotation),
            model,
            (model.joint_axis + x[0] * da, model.joint_rotation + x[1] * dR[None]),
        )
        return _hand_speed(m, resimulate(m, t, tau, ARM_Q0, ARM_QD0, -0.2, 0.0, 1e-3))

    g = jax.jit(jax.grad(speed))(jnp.zeros(2))
    f = jax.jit(speed)
    fd = [_fd(lambda h, k=k: f(jnp.zeros(2).at[k].set(h)), 0.0, 1e-6) for k in range(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-6)
