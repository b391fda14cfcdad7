"""Signal processing of marker trajectories: zero-lag Butterworth low-pass, Winter's residual
analysis for its cutoff, and not-a-knot cubic-spline resampling with analytic derivatives.

Everything is a pure JAX function (``jit``, ``vmap`` and ``grad`` pass through it; the filter is
differentiable in its cutoff). Time runs along axis 0 unless an ``axis`` says otherwise.

Filter order. ``order`` is that of the Butterworth prototype, i.e. of each pass, the ``N`` of
``scipy.signal.butter(N, fc / (fs / 2))``; running it forward and backward squares the gain, so
the zero-lag filter has order ``2 * order`` and gain
``G(f) = 1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^(2 order))``. The default ``order = 2``
follows Winter (2009, Sec. 3.4.4): a second-order filter passed twice is a fourth-order zero-lag
filter (24 dB/octave), the usual reading of "bidirectional fourth-order Butterworth" (Hirashima
et al. 2008) and of "4th-order Butterworth" in motion-capture work; it equals
``scipy.signal.filtfilt(*butter(2, fc / (fs / 2)), x)``. Pass ``order=4`` for
``filtfilt(*butter(4, ...))`` (eighth order after both passes). ``fc`` is the cutoff of each pass
(-3 dB there, so -6 dB, gain 1/2, after both); no dual-pass cutoff correction is applied.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..rbd import _guards

DEFAULT_ORDER = 2
DEFAULT_FC_GRID = np.arange(1.0, 30.0 + 0.25, 0.5)


def _check_order(fn: str, order):
    if not isinstance(order, int) or isinstance(order, bool) or order < 1:
        raise ValueError(f"{fn}: order must be a positive int (of each pass), got {order!r}")


def butter_lowpass(fc, fs, order: int = DEFAULT_ORDER):
    """Butterworth low-pass ``(b, a)``, each ``(order + 1,)``, as SciPy's ``butter(order, fc / (fs / 2))``.

    Bilinear transform with pre-warping: with ``w = tan(pi fc / fs)`` and the analog prototype poles
    ``s_k = -exp(i pi m / (2 order))``, ``m = 1 - order, 3 - order, ..., order - 1``, the digital poles
    are ``z_k = (1 + w s_k) / (1 - w s_k)``; ``a(z) = prod_k (1 - z_k z^-1)``,
    ``b(z) = g (1 + z^-1)^order`` with ``g = prod_k (1 - z_k) / 2^order`` (unit gain at 0 Hz).
    ``fc``, ``fs`` in Hz, ``0 < fc < fs / 2`` (checked at run time); differentiable in both.
    """
    _check_order("butter_lowpass", order)
    fc = jnp.asarray(fc, dtype=float)
    fs = jnp.asarray(fs, dtype=float)
    fc = _guards.error_if(
        fc,
        ~((fc > 0) & (fc < fs / 2)),
        "butter_lowpass: the cutoff fc must satisfy 0 < fc < fs / 2 (below the Nyquist frequency)",
    )
    w = jnp.tan(jnp.pi * fc / fs)
    s = -np.exp(1j * np.pi * np.arange(1 - order, order, 2) / (2 * order))
    z = (1 + w * s) / (1 - w * s)
    a = jnp.ones(1, dtype=complex)
    for zk in z:
        a = jnp.concatenate([a, jnp.zeros(1)]) - zk * jnp.concatenate([jnp.zeros(1), a])
    g = jnp.real(jnp.prod(1 - z)) / 2**order
    b = g * jnp.array([math.comb(order, k) for k in range(order + 1)], dtype=float)
    return b, jnp.real(a)


def _lfilter(b, a, x, zi):
    """IIR filter along axis 0 (``a[0] = 1``), direct form II transposed from the state ``zi (n, ...)``:
    ``y_t = b_0 x_t + z_0``; ``z_i <- b_{i+1} x_t + z_{i+1} - a_{i+1} y_t`` (``z_n = 0``)."""
    shape = (-1,) + (1,) * (x.ndim - 1)
    bt, at = b[1:].reshape(shape), a[1:].reshape(shape)

    def step(z, xt):
        yt = b[0] * xt + z[0]
        z = bt * xt + jnp.concatenate([z[1:], jnp.zeros_like(z[:1])]) - at * yt
        return z, yt

    return jax.lax.scan(step, zi, x)[1]


def filtfilt(x, fc, fs, order: int = DEFAULT_ORDER, axis: int = 0):
    """Zero-lag Butterworth low-pass of ``x`` along ``axis``, equal to
    ``scipy.signal.filtfilt(*scipy.signal.butter(order, fc / (fs / 2)), x, axis=axis)``.

    Zero-lag gain ``G(f) = |H(f)|^2`` (order ``2 * order``; see the module docstring). As SciPy's
    defaults: odd extension by ``padlen = 3 * (order + 1)`` samples at each end
    (``2 x_0 - x_{padlen..1}`` before, ``2 x_{T-1} - x_{T-2..T-1-padlen}`` after); each pass starts
    from the steady state of a unit step, ``zi_i = sum_{j > i} (b_j - a_j b(1) / a(1))``
    (``lfilter_zi``), scaled by the first sample of that pass. ``x (T, ...)`` (or time on ``axis``),
    ``T > padlen``; ``fc``, ``fs`` in Hz. Differentiable in ``x``, ``fc`` and ``fs``.
    """
    _check_order("filtfilt", order)
    x = jnp.asarray(x, dtype=float)
    if x.ndim == 0:
        raise ValueError("filtfilt: x is a scalar, expected an array with time along `axis`")
    if not -x.ndim <= axis < x.ndim:
        raise ValueError(f"filtfilt: axis {axis} out of range for x of shape {x.shape}")
    padlen = 3 * (order + 1)
    T = x.shape[axis]
    if T <= padlen:
        raise ValueError(
            f"filtfilt: x has {T} samples along axis {axis}; a Butterworth filter of order {order} "
            f"pads {padlen} samples at each end and needs at least {padlen + 1} samples"
        )
    x = _guards.error_if(x, jnp.any(jnp.isnan(x)), "filtfilt: x contains NaN")
    b, a = butter_lowpass(fc, fs, order)
    zi = jnp.cumsum((b[1:] - a[1:] * (jnp.sum(b) / jnp.sum(a)))[::-1])[::-1]
    zi = zi.reshape((-1,) + (1,) * (x.ndim - 1))
    x = jnp.moveaxis(x, axis, 0)
    ext = jnp.concatenate([2 * x[:1] - x[padlen:0:-1], x, 2 * x[-1:] - x[-2 : -padlen - 2 : -1]])
    y = _lfilter(b, a, ext, zi * ext[0])
    y = _lfilter(b, a, y[::-1], zi * y[-1])[::-1]
    return jnp.moveaxis(y[padlen:-padlen], 0, axis)


class ResidualAnalysis(NamedTuple):
    """Winter's residual analysis of one coordinate (see :func:`residual_cutoff`).

    ``cutoff ()``: chosen cutoff in Hz; ``residuals (n_fc,)``: ``R(fc)`` on ``fc_grid (n_fc,)`` (Hz),
    in the unit of ``x``; ``noise_level ()`` and ``noise_slope ()``: intercept (unit of ``x``) and
    slope (per Hz) of the noise line; ``found ()``: whether ``R`` reaches the intercept on the grid
    (if not, ``cutoff`` is the top of the grid).
    """

    cutoff: jnp.ndarray
    residuals: jnp.ndarray
    fc_grid: jnp.ndarray
    noise_level: jnp.ndarray
    noise_slope: jnp.ndarray
    found: jnp.ndarray


def residual_cutoff(x, fs: float, fc_grid=None, order: int = DEFAULT_ORDER, fit_from: float | None = None):
    """Cutoff of :func:`filtfilt` for one coordinate ``x (T,)``, or one for the coordinates of ``x (T, ...)``
    together (e.g. a marker's ``(T, 3)``, as Hirashima et al. chose one cutoff per marker), by Winter's
    residual analysis (Winter 2009, Biomechanics and Motor Control of Human Movement, Sec. 3.4.4.3).

    ``R(fc) = sqrt(mean_t,j (x_tj - filtfilt(x, fc)_tj)^2)`` (mean over time and coordinates) on ``fc_grid``
    (Hz, increasing, below ``fs / 2``; default 1 to 30 Hz in 0.5 Hz steps). Noise line: the least-squares line
    through ``(fc, R(fc))`` for the grid points ``fc >= fit_from`` (default: the middle of the grid, so its
    upper half, 15.5 to 30 Hz by default), where only noise is left to remove and ``R`` falls
    linearly; its intercept at 0 Hz, ``a``, estimates the rms of the noise (for white noise of
    standard deviation sigma, ``R(fc) ~ sigma sqrt(1 - k fc / (fs / 2))`` with
    ``k = int_0^inf 1 - (u^2n / (1 + u^2n))^2 du``, ``5 pi / (8 sqrt 2) ~ 1.39`` for order ``n = 2``,
    which the line follows with intercept ~ sigma). Cutoff: where ``R`` first falls to ``a`` coming
    up the grid (signal distortion equal to the noise passed) -- the first grid point with
    ``R <= a``, linearly interpolated from the point before it (the lowest grid point if ``R``
    starts at or below ``a``; the highest, with ``found = False``, if ``R`` never reaches ``a``).
    ``fs`` (Hz), ``fc_grid`` and ``fit_from`` are static numbers / NumPy arrays, not traced. vmap
    over coordinates and trials.
    """
    _check_order("residual_cutoff", order)
    x = jnp.asarray(x, dtype=float)
    if x.ndim == 0:
        raise ValueError("residual_cutoff: x is a scalar, expected (T,) or (T, ...) with time on axis 0")
    fs = float(fs)
    grid = DEFAULT_FC_GRID if fc_grid is None else np.asarray(fc_grid, dtype=float)
    if grid.ndim != 1 or grid.size < 3 or np.any(np.diff(grid) <= 0) or grid[0] <= 0 or grid[-1] >= fs / 2:
        raise ValueError(
            f"residual_cutoff: fc_grid must be an increasing 1-D grid of at least 3 cutoffs in (0, fs / 2) = "
            f"(0, {fs / 2:g}) Hz, got {grid.size} values in [{grid.min():g}, {grid.max():g}]"
        )
    fit_from = 0.5 * (grid[0] + grid[-1]) if fit_from is None else float(fit_from)
    fit = np.flatnonzero(grid >= fit_from)
    if fit.size < 2:
        raise ValueError(f"residual_cutoff: fewer than 2 grid cutoffs at or above fit_from = {fit_from:g} Hz")
    fc = jnp.asarray(grid)
    R = jax.vmap(lambda f: jnp.sqrt(jnp.mean((x - filtfilt(x, f, fs, order)) ** 2)))(fc)
    f, r = grid[fit], R[fit]
    slope = jnp.sum((f - f.mean()) * (r - r.mean())) / np.sum((f - f.mean()) ** 2)
    a = r.mean() - slope * f.mean()
    below = R <= a
    i = jnp.argmax(below)
    found = jnp.any(below)
    j = jnp.maximum(i - 1, 0)
    frac = jnp.where(i > 0, (R[j] - a) / jnp.where(i > 0, R[j] - R[i], 1.0), 0.0)
    cutoff = jnp.where(found, fc[j] + frac * (fc[i] - fc[j]), fc[-1])
    return ResidualAnalysis(cutoff, R, fc, a, slope, found)


class Spline(NamedTuple):
    """Piecewise cubic ``y(t) = c[0] h^3 + c[1] h^2 + c[2] h + c[3]``, ``h = t - t_i`` on ``[t_i, t_(i+1)]``.

    ``t (T,)``: breakpoints (s); ``c (4, T - 1, ...)``: coefficients, laid out as
    ``scipy.interpolate.CubicSpline(t, y).c``.
    """

    t: jnp.ndarray
    c: jnp.ndarray


def spline_fit(t, y):
    """Not-a-knot cubic spline through ``(t_i, y_i)``, as ``scipy.interpolate.CubicSpline(t, y)`` (default).

    ``t (T,)`` strictly increasing (checked at run time; the error names the first bad index), ``T >= 4``;
    ``y (T, ...)``. The slopes ``s_i = y'(t_i)`` solve the tridiagonal system (``h_i = t_(i+1) - t_i``,
    ``m_i = (y_(i+1) - y_i) / h_i``) ``h_i s_(i-1) + 2 (h_(i-1) + h_i) s_i + h_(i-1) s_(i+1) =
    3 (h_i m_(i-1) + h_(i-1) m_i)`` inside, closed by not-a-knot ends (continuous third derivative at
    ``t_1`` and ``t_(T-2)``): with ``d = h_0 + h_1``,
    ``h_1 s_0 + d s_1 = ((h_0 + 2 d) h_1 m_0 + h_0^2 m_1) / d``, and its mirror image at the end.
    Linear in ``y``, differentiable in ``t`` and ``y``.
    """
    t = jnp.asarray(t, dtype=float)
    y = jnp.asarray(y, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"spline_fit: t has shape {t.shape}, expected (T,)")
    n = t.shape[0]
    if y.ndim == 0 or y.shape[0] != n:
        raise ValueError(f"spline_fit: y has shape {y.shape}, expected ({n}, ...) to match t ({n},)")
    if n < 4:
        raise ValueError(f"spline_fit: {n} samples; a not-a-knot cubic spline needs at least 4")
    bad = ~(jnp.diff(t) > 0)
    t = _guards.branched_error_if(
        t,
        jnp.any(bad),
        jnp.argmax(bad),
        [
            f"spline_fit: t must be strictly increasing; first bad index {i + 1} "
            f"(t[{i + 1}] is not greater than t[{i}])"
            for i in range(n - 1)
        ],
    )
    y = _guards.error_if(y, jnp.any(jnp.isnan(y)), "spline_fit: y contains NaN")
    Y = y.reshape(n, -1)
    h = jnp.diff(t)
    m = jnp.diff(Y, axis=0) / h[:, None]
    d0, d1 = t[2] - t[0], t[-1] - t[-3]
    diag = jnp.concatenate([h[1:2], 2 * (h[:-1] + h[1:]), h[-2:-1]])
    upper = jnp.concatenate([d0[None], h[:-1], jnp.zeros(1)])
    lower = jnp.concatenate([jnp.zeros(1), h[1:], d1[None]])
    rhs = jnp.concatenate(
        [
            (((h[0] + 2 * d0) * h[1] * m[0] + h[0] ** 2 * m[1]) / d0)[None],
            3 * (h[1:, None] * m[:-1] + h[:-1, None] * m[1:]),
            ((h[-1] ** 2 * m[-2] + (2 * d1 + h[-1]) * h[-2] * m[-1]) / d1)[None],
        ]
    )
    s = jax.lax.linalg.tridiagonal_solve(lower, diag, upper, rhs)
    k = (s[:-1] + s[1:] - 2 * m) / h[:, None]
    c = jnp.stack([k / h[:, None], (m - s[:-1]) / h[:, None] - k, s[:-1], Y[:-1]])
    return Spline(t, c.reshape((4, n - 1) + y.shape[1:]))


def spline_eval(spline: Spline, t_new, derivative: int = 0):
    """Value (``derivative = 0``), first or second time derivative (1, 2) of ``spline`` at ``t_new``.

    ``y = ((c0 h + c1) h + c2) h + c3``, ``y' = (3 c0 h + 2 c1) h + c2``, ``y'' = 6 c0 h + 2 c1``
    with ``h = t_new - t_i`` on the interval holding ``t_new`` (the end intervals extrapolate, as
    SciPy's). ``t_new`` of any shape ``S``; returns ``S + y.shape[1:]``, per second per derivative.
    """
    if derivative not in (0, 1, 2):
        raise ValueError(f"spline_eval: derivative must be 0, 1 or 2, got {derivative!r}")
    t, c = spline
    t_new = jnp.asarray(t_new, dtype=float)
    t_new = _guards.error_if(t_new, jnp.any(jnp.isnan(t_new)), "spline_eval: t_new contains NaN")
    i = jnp.clip(jnp.searchsorted(t, t_new, side="right") - 1, 0, t.shape[0] - 2)
    h = (t_new - t[i]).reshape(t_new.shape + (1,) * (c.ndim - 2))
    c0, c1, c2, c3 = c[:, i]
    if derivative == 0:
        return ((c0 * h + c1) * h + c2) * h + c3
    if derivative == 1:
        return (3 * c0 * h + 2 * c1) * h + c2
    return 6 * c0 * h + 2 * c1
