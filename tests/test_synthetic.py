"""The synthetic fastball: realistic peaks, sequence and loads, exact derivatives and torques, sampled markers."""

import jax
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import synthetic
from jaxthrow.io import Gap

# The generalized forces of the three bundled real pitches (jt.analyze_many on jaxthrow/data/driveline/*.c3d,
# default configuration, -250..+50 ms): the lowest and the highest of the three, per DOF (N, N m).
REAL_TAU = {
    "trunk_FB": (-2965, 2391),
    "trunk_UD": (-1544, 2184),
    "trunk_RL": (-1856, 2133),
    "trunk_PA": (-542, 233),
    "trunk_LM": (-570, 603),
    "trunk_LR": (-546, 369),
    "shoulder_FE": (-362, 300),
    "shoulder_ED": (-265, 349),
    "shoulder_IE": (-120, 142),
    "elbow_EF": (-62, 124),
    "elbow_PS": (-53, 64),
    "wrist_FE": (-41, 10),
    "wrist_UR": (-21, 10),
}


@pytest.fixture(scope="module")
def pitch():
    return synthetic.synthetic_pitch()


def _dof(pitch, name, x):
    return np.asarray(x)[:, pitch.model.dof_index(name)]


def _peak(pitch, name, sign=1.0):
    """(peak of sign * qd in deg/s, its time in s)."""
    v = sign * np.degrees(_dof(pitch, name, pitch.qd))
    k = int(np.argmax(v))
    return v[k], float(pitch.t[k])


def _release(pitch):
    k = int(np.argmin(np.abs(np.asarray(pitch.t))))
    assert pitch.t[k] == pytest.approx(0.0, abs=1e-12)
    return k


def test_time_axis_zero_at_release(pitch):
    t = np.asarray(pitch.t)
    assert t[0] == pytest.approx(-0.4) and t[-1] == pytest.approx(0.1)
    np.testing.assert_allclose(np.diff(t), 1 / 2000.0, rtol=1e-9)
    assert pitch.q.shape == pitch.qd.shape == pitch.qdd.shape == pitch.tau.shape == (len(t), 13)


@pytest.mark.parametrize("seed", [0, 1])
def test_peaks_are_realistic(seed):
    """Issue 18's fastball: shoulder IR 4000-7500 deg/s near release, elbow extension 2000-2800 deg/s before it,
    maximum external rotation 160-180 deg some 30 ms before release."""
    p = synthetic.synthetic_pitch(seed=seed)
    ir, t_ir = _peak(p, "shoulder_IE")
    ext, t_ext = _peak(p, "elbow_EF", -1.0)
    assert 4000 < ir < 7500 and abs(t_ir) <= 0.005
    assert 2000 < ext < 2800 and -0.025 <= t_ext <= -0.003
    ie = np.degrees(_dof(p, "shoulder_IE", p.q))
    k = int(np.argmin(ie))
    assert 160 < -ie[k] < 180
    assert -0.040 <= p.t[k] <= -0.020
    fb = _dof(p, "trunk_FB", p.qd)[_release(p)]
    assert 1.0 < fb < 2.0
    assert np.degrees(np.abs(_dof(p, "shoulder_ED", p.q))).max() < 30
    assert np.degrees(np.abs(_dof(p, "trunk_LM", p.q))).max() < 40


@pytest.mark.parametrize("seed", [0, 1])
def test_proximal_to_distal_sequence(seed):
    p = synthetic.synthetic_pitch(seed=seed)
    _, t_trunk = _peak(p, "trunk_LR")
    _, t_ir = _peak(p, "shoulder_IE")
    _, t_ext = _peak(p, "elbow_EF", -1.0)
    _, t_wrist = _peak(p, "wrist_FE")
    assert t_trunk < t_ext < t_ir and t_ext < t_wrist


@pytest.mark.parametrize("seed", [0, 1])
def test_loads_are_realistic(seed):
    """On the lab thrower (:func:`synthetic.lab_model`, the demo's), elbow varus and shoulder IR moment peaks of
    80-150 N m, and every generalized force, over the whole pitch, within the range of the bundled real pitches
    (REAL_TAU)."""
    p = synthetic.synthetic_pitch(synthetic.lab_model(), seed=seed)
    moments = jax.jit(
        jax.vmap(lambda s, *a: jt.clinical_moments(jt.models.release_ball(p.model, s >= 0), *a))
    )
    m = np.asarray(moments(p.t, p.q, p.qd, p.qdd))
    assert 80 < m[:, 0].max() < 150 and 80 < m[:, 1].max() < 150, m.max(0)
    tau = np.asarray(p.tau)
    for name, (lo, hi) in REAL_TAU.items():
        x = _dof(p, name, tau)
        assert lo < x.min() and x.max() < hi, (name, x.min(), x.max())


def test_narrow_profile_is_the_first_pitch():
    """``profile="narrow"``, the first synthetic pitch, unchanged: its steep release steps and kN m loads."""
    p = synthetic.synthetic_pitch(profile="narrow")
    ir, t_ir = _peak(p, "shoulder_IE")
    ext, t_ext = _peak(p, "elbow_EF", -1.0)
    assert ir == pytest.approx(6037, abs=1) and t_ir == pytest.approx(-0.003)
    assert ext == pytest.approx(2418, abs=1) and t_ext == pytest.approx(-0.0075)
    assert np.abs(np.asarray(p.tau)).max() > 1000
    with pytest.raises(ValueError, match="profile = 'steep', expected one of 'fastball', 'narrow'"):
        synthetic.synthetic_pitch(profile="steep")


def test_hand_speed_at_release(pitch):
    k = _release(pitch)
    m = pitch.model
    mp = m.marker_index("MP")
    J = jax.jit(jt.point_jacobian, static_argnums=2)(m, pitch.q[k], m.marker_body[mp], m.marker_offset[mp])
    v = np.asarray(J @ pitch.qd[k])
    ad = jax.jit(lambda q, qd: jax.jvp(lambda u: jt.marker_positions(m, u)[mp], (q,), (qd,))[1])(
        pitch.q[k], pitch.qd[k]
    )
    np.testing.assert_allclose(v, ad, rtol=1e-10, atol=1e-10)
    assert 29.0 < np.linalg.norm(v) < 34.0  # default model (lab_model: ~27 m/s)
    assert v[0] > 10.0  # toward the target
    # the hand's speed peaks at release (default model: 0.5 ms before, 0.07 % above) or just after it
    speed = np.linalg.norm(
        np.gradient(np.asarray(synthetic._markers(m, pitch.q))[:, mp], pitch.t, axis=0), axis=1
    )
    assert -0.001 <= pitch.t[np.argmax(speed)] <= 0.005


def test_derivatives_are_exact(pitch):
    """qd, qdd against central differences of q(t) (O(h^2) error), and the grid against state()."""
    h = 1e-5
    t = np.array([-0.2, -0.033, -0.005, 0.0, 0.02])
    q0, qd0, qdd0 = pitch.state(t)
    qm, qp = pitch.state(t - h)[0], pitch.state(t + h)[0]
    np.testing.assert_allclose((qp - qm) / (2 * h), qd0, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose((qp - 2 * q0 + qm) / h**2, qdd0, rtol=1e-4, atol=2e-1)
    k = _release(pitch)
    np.testing.assert_allclose(pitch.state(pitch.t[k : k + 1])[1][0], pitch.qd[k], rtol=1e-14, atol=1e-14)


def test_torques_are_inverse_dynamics(pitch):
    m = pitch.model
    released = jt.models.release_ball(m)
    rnea, bias_terms, crba = jax.jit(jt.rnea), jax.jit(jt.bias_terms), jax.jit(jt.crba)
    k0 = _release(pitch)
    for k in (0, 500, 734, k0 - 1, k0, k0 + 50):
        model = released if pitch.t[k] >= 0 else m
        q, qd, qdd, tau = pitch.q[k], pitch.qd[k], pitch.qdd[k], pitch.tau[k]
        np.testing.assert_allclose(tau, rnea(model, q, qd, qdd), rtol=1e-12, atol=1e-9)
        V, g = bias_terms(model, q, qd)
        lhs = crba(model, q) @ qdd
        np.testing.assert_allclose(lhs, tau + V + g, rtol=1e-9, atol=1e-7 * np.abs(lhs).max())
    # the ball matters: just before release, the torques differ from those without it
    k = k0 - 1
    assert not np.allclose(pitch.tau[k], rnea(released, pitch.q[k], pitch.qd[k], pitch.qdd[k]))


def test_markers_without_noise_are_exact(pitch):
    trial = synthetic.sample_markers(pitch, rate=200.0)
    assert isinstance(trial, jt.Trial)
    assert trial.labels == ("T-LOW", "T-UP", "SHO", "ELB", "WR-R", "WR-U", "MP")
    assert trial.rate == 200.0 and trial.n_frames == 101
    assert float(trial.metadata["release_time_s"]) == pytest.approx(0.4)
    k = 80  # the frame at release
    q = pitch.q[_release(pitch)]
    exact = {"rtol": 0, "atol": 1e-12}  # m: equal but for the round-off of differently compiled code
    np.testing.assert_allclose(trial.markers[k], jt.marker_positions(pitch.model, q), **exact)
    t = pitch.t[0] + np.arange(trial.n_frames) / trial.rate
    qs = pitch.state(t)[0]
    x = jax.jit(jax.vmap(lambda q: jt.marker_positions(pitch.model, q)))(qs)
    np.testing.assert_allclose(trial.markers, x, **exact)
    assert trial.gaps() == ()


def test_noise_has_the_requested_std(pitch):
    exact = synthetic.sample_markers(pitch, rate=360.0).markers
    noisy = synthetic.sample_markers(pitch, rate=360.0, noise_mm=2.0, seed=3).markers
    e = (noisy - exact) * 1e3
    assert abs(e.std() - 2.0) < 0.2
    assert abs(e.mean()) < 0.1
    other = synthetic.sample_markers(pitch, rate=360.0, noise_mm=2.0, seed=4).markers
    assert not np.allclose(noisy, other)


def test_gaps_are_nan_exactly_where_asked(pitch):
    gaps = (("MP", 10, 20), ("ELB", 0, 0), ("MP", 90, 100))
    trial = synthetic.sample_markers(pitch, gaps=gaps)
    nan = np.isnan(trial.markers)
    expected = np.zeros_like(nan)
    for name, a, b in gaps:
        expected[a : b + 1, trial.labels.index(name)] = True
    np.testing.assert_array_equal(nan, expected)
    assert trial.gaps() == (Gap("ELB", 0, 0), Gap("MP", 10, 20), Gap("MP", 90, 100))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gaps": (("XX", 0, 1),)}, "unknown marker"),
        ({"gaps": (("MP", 5, 200),)}, "first <= last"),
        ({"gaps": (("MP", 5, 4),)}, "first <= last"),
        ({"noise_mm": -1.0}, "noise_mm"),
        ({"rate": 0.0}, "rate"),
    ],
)
def test_sample_markers_rejects_bad_arguments(pitch, kwargs, match):
    with pytest.raises(ValueError, match=match):
        synthetic.sample_markers(pitch, **kwargs)


def test_synthetic_pitch_rejects_bad_arguments():
    with pytest.raises(ValueError, match="release_time"):
        synthetic.synthetic_pitch(release_time=0.6)
    with pytest.raises(ValueError, match="ball"):
        synthetic.synthetic_pitch(jt.models.hirashima2008(ball_mass=None))
    with pytest.raises(ValueError, match="13-DOF"):
        synthetic.synthetic_pitch(jt.models.liu_gao())
