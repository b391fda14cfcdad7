"""Whole-trajectory IK: the banded solver against a dense one, the Whittaker cutoff, lam -> 0 against per-frame IK,
and accuracy on the synthetic pitch against per-frame IK and against filtering the markers first."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow.analysis._trajectory import (
    banded_cholesky_solve,
    difference_bands,
    discrepancy_weight,
    fit_trajectory,
    whittaker_cutoff,
    whittaker_weight,
)

FS = 360.0


def _dense(diag, off):
    T, d, n = off.shape[:3]
    A = np.zeros((T * n, T * n))
    for k in range(T):
        A[k * n : (k + 1) * n, k * n : (k + 1) * n] = diag[k]
        for j in range(min(d, k)):
            c = k - 1 - j
            A[k * n : (k + 1) * n, c * n : (c + 1) * n] = off[k, j]
            A[c * n : (c + 1) * n, k * n : (k + 1) * n] = off[k, j].T
    return A


@pytest.mark.parametrize("d", [1, 2, 3])
def test_banded_solve_matches_dense(rng, d):
    T, n = 9, 4
    B = np.zeros((T * n, T * n))  # block-lower with d sub-diagonals: B B^T has bandwidth d
    for k in range(T):
        for j in range(max(0, k - d), k + 1):
            B[k * n : (k + 1) * n, j * n : (j + 1) * n] = rng.normal(size=(n, n))
    A = B @ B.T + 0.1 * np.eye(T * n)
    blk = lambda k, c: A[k * n : (k + 1) * n, c * n : (c + 1) * n]
    diag = np.stack([blk(k, k) for k in range(T)])
    junk = lambda: rng.normal(size=(n, n))
    off = np.stack([[blk(k, k - 1 - j) if k > j else junk() for j in range(d)] for k in range(T)])
    np.testing.assert_allclose(_dense(diag, off), A)  # the layout; the entries before column 0 are ignored
    b = rng.normal(size=(T, n))
    x = banded_cholesky_solve(jnp.asarray(diag), jnp.asarray(off), jnp.asarray(b))
    np.testing.assert_allclose(np.asarray(x).ravel(), np.linalg.solve(A, b.ravel()), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("order", [2, 3])
def test_whittaker_gain_is_one_half_at_cutoff(order):
    T, fc = 720, 30.0
    lam = float(whittaker_weight(fc, FS, order))
    np.testing.assert_allclose(float(whittaker_cutoff(lam, FS, order)), fc, rtol=1e-12)
    Pd, Po = difference_bands(T, order)
    y = np.sin(2 * np.pi * fc * np.arange(T) / FS)
    diag, off = jnp.asarray(1.0 + lam * Pd)[:, None, None], jnp.asarray(lam * Po)[:, :, None, None]
    x = banded_cholesky_solve(diag, off, jnp.asarray(y)[:, None])[:, 0]
    mid = slice(T // 4, 3 * T // 4)
    gain = np.sum(np.asarray(x)[mid] * y[mid]) / np.sum(y[mid] ** 2)
    np.testing.assert_allclose(gain, 0.5, atol=2e-3)


@pytest.fixture(scope="module")
def pitch():
    # the first synthetic pitch (its fast release steps test the prior hardest; the figures below are its own)
    return jt.synthetic.synthetic_pitch(profile="narrow")


@pytest.fixture(scope="module")
def data(pitch):
    """Noisy markers (1 mm, 360 Hz), the exact ``q, qd`` at their frames, and per-frame IK of the raw markers."""
    X = np.asarray(jt.synthetic.sample_markers(pitch, rate=FS, noise_mm=1.0, seed=1).markers)
    t = float(pitch.t[0]) + np.arange(X.shape[0]) / FS
    q, qd, _ = (np.asarray(a) for a in pitch.state(t))
    raw = np.asarray(jt.inverse_kinematics(pitch.model, X).q)
    return X, t, q, qd, raw


@pytest.mark.slow  # the trajectory fit (not the default): ~45 s for the three
def test_lam_zero_is_per_frame_ik(pitch, data):
    X, _, _, _, raw = data
    s = slice(100, 140)
    q_init = raw[s] + np.deg2rad(2.0) * np.sin(np.arange(40)[:, None] + np.arange(13))
    r = fit_trajectory(pitch.model, X[s], 1.0, q_init, 1 / FS, 0.0)
    assert bool(r.converged)
    np.testing.assert_allclose(np.asarray(r.q), raw[s], atol=1e-7)


def _errors(pitch, t, q, qd, qe):
    """RMS errors of the rotations (deg, deg/s) and the peak-velocity errors (%) of shoulder_IE and elbow_EF over
    -0.25 .. +0.05 s, ``qd`` from a not-a-knot spline through ``qe``."""
    spline = jt.signal.spline_fit(jnp.asarray(t), jnp.asarray(qe))
    qde = np.asarray(jt.signal.spline_eval(spline, jnp.asarray(t), 1))
    w = (t >= -0.25) & (t <= 0.05)
    peak = [
        100 * (np.abs(qde[w, i]).max() / np.abs(qd[w, i]).max() - 1)
        for i in (pitch.model.dof_index("shoulder_IE"), pitch.model.dof_index("elbow_EF"))
    ]
    rms = lambda e: np.sqrt(np.mean(np.degrees(e[w, 3:]) ** 2))
    return rms(qe - q), rms(qde - qd), np.abs(peak)


@pytest.mark.slow
def test_fit_beats_per_frame_ik_and_marker_filter(pitch, data):
    X, t, q, qd, raw = data
    model = pitch.model
    d = jax.jit(lambda X, q0: discrepancy_weight(model, X, q0, FS))(X, raw)
    assert bool(d.fit.converged)
    np.testing.assert_allclose(float(d.sigma), 1e-3, rtol=0.05)  # marker noise from the IK residual
    assert 15.0 < float(d.fc) < 30.0
    fit = _errors(pitch, t, q, qd, np.asarray(d.fit.q))
    ik = _errors(pitch, t, q, qd, raw)
    fc = [float(jt.signal.residual_cutoff(X[:, m], FS).cutoff) for m in range(X.shape[1])]
    Xf = np.stack([np.asarray(jt.signal.filtfilt(X[:, m], fc[m], FS)) for m in range(X.shape[1])], 1)
    filt = _errors(pitch, t, q, qd, np.asarray(jt.inverse_kinematics(model, Xf).q))
    q25 = np.asarray(jt.inverse_kinematics(model, jt.signal.filtfilt(X, 25.0, FS)).q)
    filt25 = _errors(pitch, t, q, qd, q25)
    # measured (seed 1): q 0.73 deg, qd 62 deg/s, peaks 1.9 / 7.0 %; per-frame IK 0.87 deg, 436 deg/s;
    # residual-cutoff filter 9.5 deg, 723 deg/s, 39 / 41 %; 25 Hz filter 2.1 deg, 241 deg/s, 26 / 24 %
    assert fit[0] < 0.9 * ik[0] and fit[1] < 0.2 * ik[1]
    for ref in (filt, filt25):
        assert fit[0] < 0.5 * ref[0] and fit[1] < 0.3 * ref[1]
        assert np.all(fit[2] < 0.4 * ref[2])
    assert np.all(fit[2] < [4.0, 10.0])


@pytest.mark.slow
def test_vmap_equals_loop_and_checks(pitch, data):
    X, _, _, _, raw = data
    Xs, Q = np.stack([X[100:130], X[110:140]]), np.stack([raw[100:130], raw[110:140]])
    f = lambda X, q: fit_trajectory(pitch.model, X, 1e6, q, 1 / FS, 1e-6, order=3)
    v = jax.vmap(f)(Xs, Q)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(v.q[i]), np.asarray(f(Xs[i], Q[i]).q), atol=1e-9)
    with pytest.raises(ValueError, match="q_init has shape"):
        fit_trajectory(pitch.model, X[:30], 1.0, raw[:29], 1 / FS, 0.0)
    with pytest.raises(ValueError, match="lam has shape"):
        fit_trajectory(pitch.model, X[:30], 1.0, raw[:30], 1 / FS, np.ones(3))
