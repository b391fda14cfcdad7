"""Signal stage against SciPy (filtfilt, butter, CubicSpline), finite differences and loops."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from scipy import interpolate, signal

from jaxthrow import signal as sig

FS = 360.0
filtfilt = eqx.filter_jit(sig.filtfilt)
residual_cutoff = eqx.filter_jit(sig.residual_cutoff)
spline_fit = eqx.filter_jit(sig.spline_fit)
spline_eval = eqx.filter_jit(sig.spline_eval)


def scipy_filtfilt(x, fc, fs=FS, order=sig.DEFAULT_ORDER, axis=0):
    return signal.filtfilt(*signal.butter(order, fc / (fs / 2)), x, axis=axis)


def wrist_marker(T=540, fs=FS, noise=1e-3, seed=0):
    """A wrist-marker-like throw (m): a 1.4 m forward sweep peaking near 20 m/s, a lift and a
    drift, plus white noise of ``noise`` m; ``(T, 3)``."""
    t = np.arange(T) / fs
    tr = 0.8 * t[-1]
    X = 1.4 / (1 + np.exp(-(t - tr) / 0.018)) + 0.1 * t
    Y = 0.15 * np.sin(2 * np.pi * 0.8 * t)
    Z = 1.5 + 0.3 * np.exp(-(((t - tr + 0.05) / 0.06) ** 2))
    return np.stack([X, Y, Z], 1) + noise * np.random.default_rng(seed).standard_normal((T, 3))


@pytest.mark.parametrize("order", [1, 2, 3, 4, 6])
def test_butter_matches_scipy(order):
    fcs = np.array([1.0, 6.0, 12.0, 20.0, 150.0])
    b, a = eqx.filter_jit(jax.vmap(sig.butter_lowpass, in_axes=(0, None, None)))(fcs, FS, order)
    for i, fc in enumerate(fcs):
        bs, as_ = signal.butter(order, fc / (FS / 2))
        np.testing.assert_allclose(b[i], bs, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a[i], as_, rtol=1e-12, atol=1e-15)


def test_filtfilt_matches_scipy(rng):
    """Default (order 2, 4th-order zero-lag) to 1e-10 absolute; order 4 to 1e-10 relative to the
    signal: its (b, a) at fc / fs = 1/60 is ill-conditioned, and the two recursions' round-off differ."""
    walk = rng.standard_normal((300, 3)).cumsum(0)
    marker = wrist_marker()
    for fc in (6.0, 12.0, 20.0):
        for x in (walk, marker, walk[:, 0]):
            assert np.abs(filtfilt(x, jnp.asarray(fc), FS) - scipy_filtfilt(x, fc)).max() < 1e-10
        err4 = np.abs(filtfilt(walk, jnp.asarray(fc), FS, 4) - scipy_filtfilt(walk, fc, order=4)).max()
        assert err4 < 1e-10 * np.abs(walk).max()
    y = filtfilt(walk.T, jnp.asarray(12.0), FS, axis=1)
    assert np.abs(y - scipy_filtfilt(walk.T, 12.0, axis=1)).max() < 1e-10
    short = walk[:10, 0]  # padlen + 1 = 10 samples: the shortest both accept
    assert np.abs(filtfilt(short, jnp.asarray(12.0), FS) - scipy_filtfilt(short, 12.0)).max() < 1e-10


def test_filtfilt_gradient_in_cutoff(rng):
    x = wrist_marker()
    w = rng.standard_normal(x.shape)

    @jax.jit
    def loss(fc):
        return jnp.sum(w * sig.filtfilt(x, fc, FS))

    dloss = jax.jit(jax.grad(loss))
    for fc in (6.0, 12.0, 20.0):
        h = 1e-3
        fd = (loss(fc + h) - loss(fc - h)) / (2 * h)
        assert abs(dloss(fc) - fd) < 1e-6 * abs(fd)


def test_filtfilt_vmap_equals_loop():
    xs = np.stack([wrist_marker(seed=s) for s in range(4)])
    fcs = jnp.array([6.0, 10.0, 14.0, 20.0])
    batched = eqx.filter_jit(jax.vmap(sig.filtfilt, in_axes=(0, 0, None)))(xs, fcs, FS)
    looped = np.stack([filtfilt(x, fc, FS) for x, fc in zip(xs, fcs)])
    np.testing.assert_allclose(batched, looped, rtol=0, atol=1e-13)


def test_filtfilt_checks():
    x = np.ones(9)
    with pytest.raises(ValueError, match="x has 9 samples along axis 0; .* needs at least 10 samples"):
        sig.filtfilt(x, 6.0, FS)
    with pytest.raises(ValueError):  # SciPy draws the same line
        scipy_filtfilt(x, 6.0)
    with pytest.raises(ValueError, match="x has 15 samples along axis 0; .* order 4 .* at least 16"):
        sig.filtfilt(np.ones(15), 6.0, FS, order=4)
    with pytest.raises(ValueError, match="order must be a positive int"):
        sig.filtfilt(np.ones(50), 6.0, FS, order=0)
    with pytest.raises(ValueError, match="axis 2 out of range"):
        sig.filtfilt(np.ones((50, 3)), 6.0, FS, axis=2)
    for fc in (180.0, 200.0, 0.0):
        with pytest.raises(RuntimeError, match=r"0 < fc < fs / 2 \(below the Nyquist frequency\)"):
            filtfilt(np.ones(50), jnp.asarray(fc), FS)
    with pytest.raises(RuntimeError, match="filtfilt: x contains NaN"):
        filtfilt(np.full(50, np.nan), jnp.asarray(6.0), FS)


def synthetic(sigma, T=1080, seed=0):
    """Sinusoids at 1, 3 and 7 Hz (0.2, 0.05, 0.01 m) plus white noise of standard deviation sigma;
    at 360 Hz."""
    t = np.arange(T) / FS
    clean = (
        0.2 * np.sin(2 * np.pi * t + 0.3)
        + 0.05 * np.sin(2 * np.pi * 3 * t + 1.0)
        + 0.01 * np.sin(2 * np.pi * 7 * t + 2.0)
    )
    return clean + sigma * np.random.default_rng(seed).standard_normal(T)


def noise_line_intercept(fs=FS, grid=sig.DEFAULT_FC_GRID):
    """Intercept, per unit sigma, of the noise line that residual analysis fits to pure white noise.

    The zero-lag gain of the order-2 filter is ``G(f) = 1 / (1 + (f / fc)^4)`` (for f << fs), so the
    noise residual ``(1 - G) n`` of white noise of variance sigma^2 spread over ``[0, fN]`` has
    ``R^2 = sigma^2 / fN int_0^fN (1 - G)^2 df = sigma^2 (1 - k fc / fN)`` with
    ``k = int_0^inf (1 + 2 u^4) / (1 + u^4)^2 du = 2 I - (3/4) I = 5 pi / (8 sqrt 2) ~ 1.39``,
    ``I = int_0^inf du / (1 + u^4) = pi / (2 sqrt 2)``
    (for ``fc << fN``, ``fN = fs / 2``). ``sqrt(1 - k fc / fN) ~ 1 - k fc / (2 fN)`` is a line of
    intercept 1; the least-squares line over the fit range of a concave curve lies slightly above
    it at 0 Hz: 1.0045 for 15.5-30 Hz at 360 Hz.
    """
    k = 5 * np.pi / (8 * np.sqrt(2))
    f = grid[grid >= 0.5 * (grid[0] + grid[-1])]
    return np.polyfit(f, np.sqrt(1 - k * f / (fs / 2)), 1)[1]


def test_residual_cutoff_synthetic():
    sigma = 2e-3
    res = residual_cutoff(jnp.asarray(synthetic(sigma)), FS)
    assert res.residuals.shape == res.fc_grid.shape == (59,)
    np.testing.assert_allclose(res.fc_grid, np.arange(1.0, 30.25, 0.5))
    ref = np.sqrt(np.mean((synthetic(sigma) - scipy_filtfilt(synthetic(sigma), 12.0)) ** 2))
    np.testing.assert_allclose(res.residuals[22], ref, rtol=1e-10)  # fc_grid[22] = 12 Hz
    assert bool(res.found)
    assert abs(res.noise_level / (sigma * noise_line_intercept()) - 1) < 0.2
    assert 5 < res.cutoff < 15
    # the rule: R meets the noise level at the cutoff, above it before
    assert abs(np.interp(res.cutoff, res.fc_grid, res.residuals) - res.noise_level) < 1e-12
    assert np.all(res.residuals[res.fc_grid < np.floor(res.cutoff * 2) / 2] > res.noise_level)

    clean, noisy = (residual_cutoff(jnp.asarray(synthetic(s, seed=1)), FS) for s in (1e-3, 4e-3))
    assert clean.cutoff >= noisy.cutoff
    assert noisy.noise_level > 3 * clean.noise_level


def test_residual_cutoff_vmap_and_checks():
    X = np.stack([synthetic(s, seed=i) for i, s in enumerate((1e-3, 2e-3, 4e-3))], 1)
    batched = eqx.filter_jit(jax.vmap(sig.residual_cutoff, in_axes=(1, None)))(X, FS)
    for i in range(3):
        one = residual_cutoff(jnp.asarray(X[:, i]), FS)
        for a, b in zip(batched, one):
            np.testing.assert_allclose(a[i], b, rtol=1e-12)
    # pooled over coordinates: R is the rms over time and coordinates
    pooled = residual_cutoff(jnp.asarray(X), FS)
    np.testing.assert_allclose(pooled.residuals, np.sqrt(np.mean(batched.residuals**2, axis=0)), rtol=1e-12)
    assert batched.cutoff.min() <= pooled.cutoff <= batched.cutoff.max()
    with pytest.raises(ValueError, match=r"x is a scalar"):
        sig.residual_cutoff(1.0, FS)
    with pytest.raises(ValueError, match=r"fc_grid .* in \(0, fs / 2\) = \(0, 25\) Hz"):
        sig.residual_cutoff(X[:, 0], 50.0)
    with pytest.raises(ValueError, match="fewer than 2 grid cutoffs at or above fit_from = 40 Hz"):
        sig.residual_cutoff(X[:, 0], FS, fit_from=40.0)


def test_spline_matches_scipy(rng):
    """Not-a-knot cubic spline, 200 Hz with jittered times, (T,) and (T, 3), at random times
    (including slight extrapolation) and on a 2000 Hz grid; relative to each derivative's scale."""
    T = 100
    t = (np.arange(T) + rng.uniform(-0.3, 0.3, T)) / 200.0
    Y = wrist_marker(T, fs=200.0, seed=3)
    t_new = np.concatenate([rng.uniform(t[0] - 0.01, t[-1] + 0.01, 200), np.arange(t[0], t[-1], 1 / 2000)])
    for y in (Y[:, 0], Y):
        s, ref = spline_fit(t, y), interpolate.CubicSpline(t, y)
        assert s.c.shape == ref.c.shape
        for d in (0, 1, 2):
            expected = ref(t_new, d)
            err = np.abs(spline_eval(s, t_new, d) - expected).max()
            assert err < 1e-10 * np.abs(expected).max(), (d, err)
    assert spline_eval(s, t_new.reshape(2, -1), 1).shape == (2, t_new.size // 2, 3)


def test_spline_gradients_and_checks(rng):
    t = np.cumsum(rng.uniform(0.5, 1.5, 8))
    y = rng.standard_normal((8, 2))
    t_new = rng.uniform(t[0], t[-1], 5)

    @jax.jit
    def values_and_derivatives(t, y):
        s = sig.spline_fit(t, y)
        return jnp.stack([sig.spline_eval(s, t_new, d) for d in (0, 1, 2)])

    check_grads(values_and_derivatives, (t, y), order=1, modes=["fwd", "rev"])

    bad = t.copy()
    bad[5] = bad[4]
    with pytest.raises(
        RuntimeError, match=r"strictly increasing; first bad index 5 \(t\[5\] is not greater than t\[4\]\)"
    ):
        spline_fit(bad, y)
    bad[5] = np.nan
    with pytest.raises(RuntimeError, match="first bad index 5"):
        sig.spline_fit(bad, y)
    with pytest.raises(RuntimeError, match="spline_fit: y contains NaN"):
        spline_fit(t, np.where(np.arange(8)[:, None] == 2, np.nan, y))
    with pytest.raises(ValueError, match=r"y has shape \(7, 2\), expected \(8, ...\)"):
        sig.spline_fit(t, y[:7])
    with pytest.raises(ValueError, match="3 samples; a not-a-knot cubic spline needs at least 4"):
        sig.spline_fit(t[:3], y[:3])
    with pytest.raises(ValueError, match="derivative must be 0, 1 or 2"):
        sig.spline_eval(sig.spline_fit(t, y), t_new, 3)
