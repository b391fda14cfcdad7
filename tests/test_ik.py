"""Inverse kinematics on the synthetic pitch: exact recovery, noise, continuity, vmap, implicit gradients; the
analytic start pose, a start 1 cm off, and the Tait-Bryan angles."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxthrow import synthetic
from jaxthrow.analysis.ik import initial_pose, inverse_kinematics, tait_bryan
from jaxthrow.rbd.kinematics import marker_positions
from jaxthrow.throwing.models import hirashima2008, sample_state

RATE = 200.0
ARM = ("shoulder_FE", "shoulder_ED", "shoulder_IE", "elbow_EF", "elbow_PS", "wrist_FE", "wrist_UR")


@pytest.fixture(scope="module")
def pitch():
    return synthetic.synthetic_pitch()


@pytest.fixture(scope="module")
def truth(pitch):
    """Exact ``q (T, nq)`` at the 200 Hz marker frames."""
    n = synthetic.sample_markers(pitch, rate=RATE).markers.shape[0]
    return np.asarray(synthetic.evaluate(pitch.trajectory, pitch.t[0] + np.arange(n) / RATE)[0])


@pytest.fixture(scope="module")
def noisy(pitch):
    trial = synthetic.sample_markers(pitch, rate=RATE, noise_mm=1.0, seed=3)
    return trial, inverse_kinematics(pitch.model, trial.markers, labels=trial.labels)


def rms(e):
    return np.sqrt(np.mean(e**2, axis=0))


def _dof(pitch, x, name):
    return np.asarray(x)[:, pitch.model.dof_index(name)]


def test_noise_free_recovers_q_at_every_frame(pitch, truth):
    trial = synthetic.sample_markers(pitch, rate=RATE)
    res = inverse_kinematics(pitch.model, trial.markers, labels=trial.labels)
    assert res.q.shape == truth.shape and res.residual_mm.shape == (len(truth), 7)
    assert bool(res.converged.all()) and int(res.iterations.max()) < 20
    np.testing.assert_allclose(res.q, truth, rtol=0, atol=1e-6)
    assert float(res.residual_mm.max()) < 1e-6


def test_continuous_through_maximum_external_rotation(pitch, truth):
    """shoulder_IE reaches ~-170 deg; the warm start keeps every angle continuous (no 2 pi jumps)."""
    res = inverse_kinematics(pitch.model, synthetic.sample_markers(pitch, rate=RATE).markers)
    ie = np.degrees(_dof(pitch, res.q, "shoulder_IE"))
    assert -175.0 < ie.min() < -165.0
    assert np.abs(np.diff(np.asarray(res.q), axis=0)).max() < 1.0  # rad per frame: far from 2 pi
    np.testing.assert_allclose(res.q, truth, rtol=0, atol=1e-6)


def test_noise_1mm_residuals_and_angles(pitch, truth, noisy):
    """1 mm noise: residuals below the noise (fit optimal: cost <= that of the true pose at every frame);
    angles near the truth. The markers cannot separate shoulder_IE from elbow_PS with the elbow nearly
    straight (~3 deg after release): there only their sum is checked."""
    trial, res = noisy
    assert bool(res.converged.all())
    mean_mm = np.asarray(res.residual_mm).mean(axis=0)
    assert (mean_mm < 2.0).all() and (mean_mm > 0.3).all()
    cost = jax.vmap(lambda q, x: jnp.sum((marker_positions(pitch.model, q) - x) ** 2))
    X = jnp.asarray(trial.markers)
    assert (np.asarray(cost(res.q, X)) <= np.asarray(cost(jnp.asarray(truth), X)) * (1 + 1e-12)).all()
    err = np.degrees(np.asarray(res.q) - truth)
    i = pitch.model.dof_index
    assert (1e3 * rms(np.asarray(res.q)[:, :3] - truth[:, :3]) < 1.5).all()  # trunk translations, mm
    assert (rms(err[:, 3:6]) < 1.0).all()  # trunk rotations
    assert (rms(err[:, [i(n) for n in ("shoulder_FE", "shoulder_ED", "elbow_EF")]]) < 1.0).all()
    flexed = np.degrees(truth[:, i("elbow_EF")]) > 20.0
    assert rms(err[flexed, i("shoulder_IE")]) < 1.0
    assert rms(err[flexed, i("elbow_PS")]) < 2.0  # WR-R/WR-U 6 cm apart: ~1.4 deg per mm of noise
    assert rms(err[:, i("shoulder_IE")] + err[:, i("elbow_PS")]) < 2.0
    assert (rms(err[:, [i("wrist_FE"), i("wrist_UR")]]) < 2.0).all()  # measured 1.7 and 1.2 deg


def test_vmap_over_trials_equals_loop(pitch, truth):
    X = jnp.stack([synthetic.sample_markers(pitch, rate=RATE, noise_mm=1.0, seed=s).markers for s in (1, 2)])
    q0 = jnp.asarray(truth[0])
    batched = jax.vmap(lambda x: inverse_kinematics(pitch.model, x, q0=q0))(X)
    for k in range(2):
        one = inverse_kinematics(pitch.model, X[k], q0=q0)
        np.testing.assert_allclose(batched.q[k], one.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batched.residual_mm[k], one.residual_mm, rtol=0, atol=1e-6)
        assert bool((batched.converged[k] == one.converged).all())


def test_weights(pitch, noisy):
    """A common scale of the weights changes nothing; weights per frame are accepted; a heavy weight on
    ELB pulls the elbow onto its measurement."""
    trial, res = noisy
    w = jnp.ones(7)
    scaled = inverse_kinematics(pitch.model, trial.markers, weights=jnp.full((len(res.q), 7), 3.0))
    np.testing.assert_allclose(scaled.q, res.q, rtol=0, atol=1e-8)
    elb = pitch.model.marker_index("ELB")
    heavy = inverse_kinematics(pitch.model, trial.markers, weights=w.at[elb].set(100.0))
    assert float(res.residual_mm[:, elb].mean()) > 0.5 and float(heavy.residual_mm[:, elb].mean()) < 0.1


def test_gradient_wrt_markers_matches_finite_differences(pitch, noisy):
    """Implicit gradient (custom_root at the optimum) of a scalar of q at two frames (around maximum
    external rotation; elbow nearly straight) against central differences along random directions, on
    noisy markers (so the residual's curvature counts)."""
    trial, res = noisy
    X, q0 = jnp.asarray(trial.markers), res.q[0]
    c = jnp.asarray(np.random.default_rng(0).standard_normal((2, 13)))

    def scalar(X):
        q = inverse_kinematics(pitch.model, X, q0=q0).q
        return c[0] @ q[73] + c[1] @ jnp.sin(q[86])

    g = jax.grad(scalar)(X)
    assert float(jnp.abs(g[:73]).max()) == 0.0 and float(jnp.abs(g[74:86]).max()) == 0.0  # per frame
    h = 2e-6  # central differences: error ~ h^2 (1e-7 here)
    for v in np.random.default_rng(1).standard_normal((3, *X.shape)):
        fd = (scalar(X + h * v) - scalar(X - h * v)) / (2 * h)
        assert float(jnp.sum(g * v)) == pytest.approx(float(fd), rel=1e-5)


def test_bad_inputs(pitch, noisy):
    trial, _ = noisy
    model, X = pitch.model, np.asarray(trial.markers)
    with pytest.raises(ValueError, match="expected \\(T, n_markers, 3\\)"):
        inverse_kinematics(model, X[0])
    with pytest.raises(ValueError, match="expected \\(T >= 1, 7, 3\\)"):
        inverse_kinematics(model, X[:, :6])
    with pytest.raises(ValueError, match="weights have shape"):
        inverse_kinematics(model, X, weights=np.ones(6))
    with pytest.raises(ValueError, match="q0 has shape"):
        inverse_kinematics(model, X, q0=np.zeros(12))
    with pytest.raises(ValueError, match="missing \\['MP'\\]"):
        inverse_kinematics(model, X, labels=(*model.marker_names[:6], "HAND"))
    with pytest.raises(ValueError, match="q0 is needed"):
        jax.vmap(lambda x: inverse_kinematics(model, x))(jnp.stack([X, X]))
    with pytest.raises(Exception, match="markers contain NaN"):
        inverse_kinematics(model, np.where(np.arange(len(X))[:, None, None] == 5, np.nan, X))


def test_initial_pose_inverts_marker_positions():
    model = hirashima2008()
    q = sample_state(model)[0]
    x = np.asarray(marker_positions(model, q))
    np.testing.assert_allclose(initial_pose(model, dict(zip(model.marker_names, x))), q, atol=1e-9)


def test_fit_recovers_known_poses_from_a_start_1cm_off():
    model = hirashima2008()
    q = sample_state(model)[0]
    Q = q + np.linspace(0.0, 0.05, 5)[:, None]
    X = np.stack([np.asarray(marker_positions(model, qi)) for qi in Q])
    q0 = initial_pose(model, dict(zip(model.marker_names, X[0] + 0.01)))
    res = inverse_kinematics(model, X, q0=q0)
    assert bool(res.converged.all()) and float(res.residual_mm.max()) < 1e-6
    np.testing.assert_allclose(res.q, Q, atol=1e-8)


def test_tait_bryan_round_trip(rng):
    def R(axis, a):
        c, s = np.cos(a), np.sin(a)
        j, k = (axis + 1) % 3, (axis + 2) % 3
        M = np.eye(3)
        M[j, j], M[j, k], M[k, j], M[k, k] = c, -s, s, c
        return M

    for axes in itertools.permutations(range(3)):
        a = rng.uniform(-3.0, 3.0, 3) * np.array([1.0, 0.5, 1.0])
        M = R(axes[0], a[0]) @ R(axes[1], a[1]) @ R(axes[2], a[2])
        np.testing.assert_allclose(tait_bryan(M, axes), a, atol=1e-12)
