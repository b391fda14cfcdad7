"""Whole-trajectory inverse kinematics: all frames in one least-squares fit with a smoothness prior.

    minimise  c(q) = sum_k sum_m w_km |x_m(q_k) - X_km|^2  +  sum_k (D^d q)_k^T diag(lam) (D^d q)_k
                     (+ sum_k q_k^T diag(cw) q_k: optional coordinate weights, as in jaxthrow.ik)

over ``q (T, nq)``, ``x(q) = marker_positions(model, q)``, ``(D^d q)_k = dt^-d sum_j (-1)^(d-j) C(d, j) q_(k+j)``
(``k = 0 .. T-d-1``) the d-th finite difference (d = 2: acceleration, 3: jerk) and ``lam (nq,)`` (or a scalar) its
weight per DOF, in units of ``w`` times ``s^2d`` per rad^2 (or m^2). Gauss-Newton with Levenberg-Marquardt
damping, each step kept only if it does not raise ``c``; the normal matrix
``H = blockdiag(J_k^T W_k J_k) + (D^T D) (x) diag(lam)`` is block-banded (d blocks either side of the diagonal)
and is solved by a block-banded Cholesky factorization in two ``lax.scan`` passes (O(T d^2 nq^3)), never a
dense ``(T nq)^2`` matrix.

Weight of the prior. For one coordinate observed directly with data weight ``w``, the fit is the Whittaker
smoother, whose gain at frequency f is ``1 / (1 + lam' (2 sin(pi f / fs))^2d)`` with ``lam' = lam / (w dt^2d)``;
its half-power cutoff ``fc`` gives ``lam' = (2 sin(pi fc / fs))^-2d`` (:func:`whittaker_weight`). For d = 2 this is
the gain of the zero-lag second-order Butterworth filter (``jaxthrow.signal.filtfilt``, order 2) at the same
cutoff (to the tan/sin frequency warping), so a cutoff carries over from the marker filter. :func:`smoothness_weight`
turns a marker noise ``sigma`` and a cutoff into ``lam`` per DOF (see there).
"""

from __future__ import annotations

from math import comb
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd import _guards
from ..rbd.kinematics import marker_positions
from ..rbd.model import Model

ITERATIONS = 50  # Levenberg-Marquardt steps at most (accepted or rejected)
TOL = 1e-9  # the Gauss-Newton step at convergence, rad or m (every DOF of every frame)


def _back(L, B):
    """``B L^-T`` for lower-triangular ``L``."""
    return jax.scipy.linalg.solve_triangular(L, B.T, lower=True).T


def banded_cholesky(diag, off):
    """Block Cholesky factor ``L`` of the SPD block-banded matrix ``A = L L^T``, in the layout of ``A``.

    ``diag (T, n, n)``: ``A[k, k]``; ``off (T, d, n, n)``: ``off[k, j] = A[k, k-1-j]``, the j-th block left of the
    diagonal in block row k (``j = 0 .. d-1``; entries with ``k-1-j < 0`` are ignored). ``A[k-1-j, k] =
    off[k, j]^T``. Returns ``(Ld (T, n, n), Lo (T, d, n, n))`` in the same layout (``Ld`` lower-triangular).
    One ``lax.scan`` over block rows; the carry holds the last d rows of ``L``.
    """
    T, d, n = off.shape[0], off.shape[1], off.shape[2]
    live = (np.arange(T)[:, None] - 1 - np.arange(d)[None, :]) >= 0
    off = jnp.where(live[:, :, None, None], off, 0.0)
    # row band R_k[i] = L[k, k-d+i], i = 0..d (i = d: the diagonal block); rows before 0 are identity rows
    R0 = jnp.concatenate([jnp.zeros((d, d, n, n)), jnp.broadcast_to(jnp.eye(n), (d, 1, n, n))], axis=1)

    def row(window, a):
        Akk, Ak = a  # Ak[j] = A[k, k-1-j]
        new = []
        for i in range(d):  # column c = k-d+i, window row i
            B = Ak[d - 1 - i] - sum(new[m] @ window[i, d + m - i].T for m in range(i))
            new.append(_back(window[i, d], B))
        S = Akk - sum(Lki @ Lki.T for Lki in new)
        Lkk = jnp.linalg.cholesky(S)
        band = jnp.stack(new + [Lkk])
        return jnp.concatenate([window[1:], band[None]]), band

    _, bands = jax.lax.scan(row, R0, (diag, off))
    return bands[:, d], bands[:, d - 1 :: -1] if d > 0 else bands[:, :0]


def banded_cholesky_solve(diag, off, b):
    """``x (T, n)`` solving ``A x = b (T, n)`` for the SPD block-banded ``A`` given as in :func:`banded_cholesky`
    (``diag (T, n, n)``, ``off (T, d, n, n)``, ``off[k, j] = A[k, k-1-j]``): factor, then forward substitution
    ``L y = b`` and back substitution ``L^T x = y``, each a ``lax.scan`` over block rows."""
    Ld, Lo = banded_cholesky(diag, off)
    d, n = Lo.shape[1], Lo.shape[2]

    def forward(ys, a):  # ys[j] = y[k-1-j]
        Lkk, Lk, bk = a
        yk = jax.scipy.linalg.solve_triangular(Lkk, bk - jnp.einsum("jab,jb->a", Lk, ys), lower=True)
        return jnp.concatenate([yk[None], ys[:-1]]), yk

    _, y = jax.lax.scan(forward, jnp.zeros((d, n)), (Ld, Lo, b))

    def backward(acc, a):  # acc[j] = sum over later rows of L[i, k-j]^T x[i], for columns k, k-1, .., k-d+1
        Lkk, Lk, yk = a
        xk = jax.scipy.linalg.solve_triangular(Lkk.T, yk - acc[0], lower=False)
        push = jnp.einsum("jab,a->jb", Lk, xk)  # to columns k-1-j
        return jnp.concatenate([acc[1:], jnp.zeros((1, n))]) + push, xk

    _, x = jax.lax.scan(backward, jnp.zeros((d, n)), (Ld, Lo, y), reverse=True)
    return x


def difference_bands(T: int, order: int):
    """Bands of ``D^T D`` (``D``: the ``(T - order, T)`` order-th difference, no ``dt``):
    ``(diag (T,), off (T, order))`` with ``off[k, j] = (D^T D)[k, k-1-j]`` (0 where ``k-1-j < 0``). NumPy,
    static."""
    c = np.array([(-1.0) ** (order - j) * comb(order, j) for j in range(order + 1)])
    D = np.zeros((max(T - order, 0), T))
    for i in range(T - order):
        D[i, i : i + order + 1] = c
    P = D.T @ D
    k = np.arange(T)
    off = np.zeros((T, order))
    for j in range(order):
        off[j + 1 :, j] = P[k[j + 1 :], k[j + 1 :] - 1 - j]
    return np.diag(P).copy(), off


def _penalty(q, lam, dt, order: int):
    c = np.array([(-1.0) ** (order - j) * comb(order, j) for j in range(order + 1)])
    T = q.shape[0]
    Dq = sum(c[j] * q[j : T - order + j] for j in range(order + 1)) / dt**order
    return jnp.sum(lam * Dq**2)


class TrajectoryFit(NamedTuple):
    """Solution of :func:`fit_trajectory`: ``q (T, nq)`` (rad or m), ``cost ()`` the final ``c(q)``,
    ``iterations ()`` the Levenberg-Marquardt steps taken and ``converged ()`` (the step fell below ``tol``)."""

    q: jnp.ndarray
    cost: jnp.ndarray
    iterations: jnp.ndarray
    converged: jnp.ndarray


@eqx.filter_jit
def _fit(model: Model, X, W, q, dt, lam, order: int, iterations: int, tol: float, cw) -> TrajectoryFit:
    T, nq = q.shape
    Pd, Po = (jnp.asarray(a) for a in difference_bands(T, order))
    lam_dt = lam / dt ** (2 * order)
    sw = jnp.sqrt(W)[:, :, None]

    def residual(qk, x, s):
        r = (s * (marker_positions(model, qk) - x)).ravel()
        return r if cw is None else jnp.concatenate([r, jnp.sqrt(cw) * qk])

    res = jax.vmap(residual)
    jac = jax.vmap(jax.jacfwd(residual))

    def cost(q):
        r = res(q, X, sw)
        return jnp.sum(r**2) + _penalty(q, lam, dt, order)

    def cond(s):
        return (s[3] < iterations) & ~s[4]

    def step(s):
        q, mu, c, k, _ = s
        r, J = res(q, X, sw), jac(q, X, sw)
        A = jnp.einsum("tma,tmb->tab", J, J) + Pd[:, None, None] * jnp.diag(lam_dt)
        off = Po[:, :, None, None] * jnp.diag(lam_dt)
        g = jnp.einsum("tma,tm->ta", J, r) + 0.5 * jax.grad(_penalty)(q, lam, dt, order)
        A = A + mu * jnp.eye(nq) * jnp.diagonal(A, axis1=1, axis2=2)[:, None, :]
        dq = -banded_cholesky_solve(A, off, g)
        cn = cost(q + dq)
        ok = cn <= c * (1.0 + 1e-12)
        done = ok & (jnp.max(jnp.abs(dq)) * (1.0 + mu) < tol)
        q = jnp.where(ok, q + dq, q)
        return q, jnp.where(ok, mu / 3.0, mu * 4.0), jnp.where(ok, cn, c), k + 1, done

    s = (q, jnp.asarray(1e-3), cost(q), jnp.asarray(0), jnp.asarray(False))
    q, _, c, k, done = jax.lax.while_loop(cond, step, s)
    return TrajectoryFit(q, c, k, done)


def fit_trajectory(
    model: Model,
    X,
    W,
    q_init,
    dt,
    lam,
    order: int = 2,
    iterations: int = ITERATIONS,
    tol: float = TOL,
    coordinate_weights=None,
) -> TrajectoryFit:
    """Joint angles ``q (T, nq)`` of all frames of ``X (T, n_markers, 3)`` (m, ``model.marker_names`` order) at once,
    minimising the module's ``c(q)``, from ``q_init (T, nq)`` (e.g. per-frame :func:`jaxthrow.inverse_kinematics`).

    ``W``: marker weights ``()``, ``(n_markers,)`` or ``(T, n_markers)`` (e.g. ``1 / sigma^2``, m^-2), >= 0;
    ``dt`` the frame interval (s); ``lam`` ``()`` or ``(nq,)``, >= 0, the prior's weight per DOF
    (:func:`smoothness_weight`; 0: each frame fitted alone, as per-frame IK); ``order`` the difference
    penalised (2: acceleration, 3: jerk), static.
    At most ``iterations`` Levenberg-Marquardt steps, converged when the step is below ``tol`` in every DOF and
    frame. ``coordinate_weights (nq,)``: those of :func:`jaxthrow.inverse_kinematics` (default none). Jittable
    (one ``filter_jit`` inside) and ``jax.vmap``-able over trials (a ``while_loop``).
    """
    fn = "fit_trajectory"
    nm = len(model.marker_names)
    X = jnp.asarray(X, dtype=jnp.float64)
    if X.ndim != 3 or X.shape[1:] != (nm, 3):
        names = tuple(model.marker_names)
        raise ValueError(f"{fn}: X has shape {X.shape}, expected (T, {nm}, 3) for {names}")
    T = X.shape[0]
    if not isinstance(order, int) or isinstance(order, bool) or order < 1:
        raise ValueError(f"{fn}: order must be a positive int (2: acceleration, 3: jerk), got {order!r}")
    if T <= order:
        raise ValueError(f"{fn}: {T} frames; a difference of order {order} needs at least {order + 1}")
    W = jnp.asarray(W, dtype=jnp.float64)
    if W.shape not in ((), (nm,), (T, nm)):
        raise ValueError(f"{fn}: W has shape {W.shape}, expected (), ({nm},) or ({T}, {nm})")
    W = jnp.broadcast_to(W, (T, nm))
    q = jnp.asarray(q_init, dtype=jnp.float64)
    if q.shape != (T, model.nq):
        raise ValueError(f"{fn}: q_init has shape {q.shape}, expected ({T}, {model.nq})")
    lam = jnp.asarray(lam, dtype=jnp.float64)
    if lam.shape not in ((), (model.nq,)):
        raise ValueError(f"{fn}: lam has shape {lam.shape}, expected () or ({model.nq},)")
    lam = jnp.broadcast_to(lam, (model.nq,))
    dt = jnp.asarray(dt, dtype=jnp.float64)
    X = _guards.error_if(X, jnp.isnan(X).any(), f"{fn}: X contains NaN (fill or drop gaps first)")
    W = _guards.error_if(W, (W < 0).any() | jnp.isnan(W).any(), f"{fn}: W must be finite and >= 0")
    lam = _guards.error_if(lam, (lam < 0).any() | jnp.isnan(lam).any(), f"{fn}: lam must be finite and >= 0")
    dt = _guards.error_if(dt, ~(dt > 0), f"{fn}: dt must be > 0 s")
    cw = None if coordinate_weights is None else jnp.asarray(coordinate_weights, jnp.float64)
    if cw is not None and cw.shape != (model.nq,):
        raise ValueError(f"{fn}: coordinate_weights have shape {cw.shape}, expected ({model.nq},)")
    return _fit(model, X, W, q, dt, lam, order, iterations, tol, cw)


def whittaker_weight(fc, fs, order: int = 2):
    """``lam' = (2 sin(pi fc / fs))^-2d``: the weight, in units of the data weight, of the penalty ``lam' |D^d x|^2``
    (no ``dt``) whose Whittaker smoother has gain 1/2 at ``fc`` (Hz; ``fs`` the sample rate, Hz)."""
    return (2.0 * jnp.sin(jnp.pi * jnp.asarray(fc) / fs)) ** (-2 * order)


def whittaker_cutoff(lam_prime, fs, order: int = 2):
    """Inverse of :func:`whittaker_weight`: the half-power cutoff (Hz) of the weight ``lam'``."""
    return fs / jnp.pi * jnp.arcsin(0.5 * jnp.asarray(lam_prime) ** (-1.0 / (2 * order)))


def smoothness_weight(model: Model, q, sigma, fc, fs, order: int = 2, weights=None):
    """``lam (nq,)`` for :func:`fit_trajectory` with marker weights ``W = weights / sigma^2``, from the noise ``sigma``
    of a weight-1 marker (m, ``()`` or ``(n_markers,)``, e.g. :func:`marker_noise`) and a cutoff ``fc`` (Hz, ``()``
    or ``(nq,)``, e.g. the markers' residual-analysis cutoff), at the poses ``q (T, nq)``; ``weights (n_markers,)``
    (default 1) the markers' relative inverse variances.

    ``lam_i = dt^2d (2 sin(pi fc_i / fs))^-2d / s_i^2``, ``s_i^2 = mean_k [(J_k^T W J_k)^-1]_ii``: each DOF is
    given the Whittaker weight of its own cutoff relative to its own data weight ``1 / s_i^2``, the inverse
    variance of that DOF in a per-frame fit of markers with noise ``sigma`` (``J_k`` the marker Jacobian at
    ``q_k``). A scalar ``lam`` would smooth DOFs with short lever arms (wrist, forearm) far more than the trunk's
    translations; this rule gives every DOF the same gain, ``1 / (1 + (f / fc)^2d)`` to first order, the gain of
    the marker filter it replaces (for d = 2). It needs no extra fits, unlike the discrepancy principle, which
    here also misleads: with 21 marker coordinates per frame and 13 DOFs, even the unsmoothed fit leaves a
    residual below the noise (``(21 - 13) / 21`` of its variance), so RMS residual = sigma over-smooths.
    """
    q = jnp.asarray(q, dtype=jnp.float64)
    nm = len(model.marker_names)
    w = 1.0 if weights is None else jnp.asarray(weights, dtype=jnp.float64)
    w = jnp.broadcast_to(w / jnp.asarray(sigma, dtype=jnp.float64) ** 2, (nm,))
    J = jax.vmap(jax.jacfwd(lambda qk: marker_positions(model, qk)))(q)  # (T, nm, 3, nq)
    H = jnp.einsum("tmca,m,tmcb->tab", J, w, J)
    s2 = jnp.mean(jnp.diagonal(jnp.linalg.inv(H), axis1=1, axis2=2), axis=0)
    return (1.0 / fs) ** (2 * order) * whittaker_weight(fc, fs, order) / s2


def marker_noise(model: Model, X, q, weights=None):
    """Marker noise ``sigma ()`` (m, per coordinate, of a weight-1 marker) from the residual of per-frame fits ``q (T,
    nq)`` of ``X (T, n_markers, 3)`` (e.g. :func:`jaxthrow.inverse_kinematics`) with ``weights (n_markers,)``
    (default 1; the markers' relative inverse variances, 0: not fitted): ``sigma^2 = sum_k sum_m w_m |x_m(q_k) -
    X_km|^2 / (T (3 n - nq))``, ``n`` the markers of weight > 0, the unbiased estimate of a rigid model that fits
    exactly (model error counts as noise). Unlike Winter's residual-analysis intercept it does not mistake a fast
    marker's signal above the noise line for noise."""
    X = jnp.asarray(X, dtype=jnp.float64)
    x = jax.vmap(lambda qk: marker_positions(model, qk))(jnp.asarray(q, dtype=jnp.float64))
    T, nm = X.shape[0], X.shape[1]
    w = jnp.ones(nm) if weights is None else jnp.asarray(weights, dtype=jnp.float64)
    n = jnp.sum(w > 0)
    return jnp.sqrt(jnp.einsum("m,tmc->", w, (x - X) ** 2) / (T * (3 * n - model.nq)))


class Discrepancy(NamedTuple):
    """Result of :func:`discrepancy_weight`: ``lam (nq,)``, the cutoff ``fc ()`` (Hz) it equals, the marker noise
    ``sigma ()`` (m), and the fit ``fit`` at that weight (a :class:`TrajectoryFit`)."""

    lam: jnp.ndarray
    fc: jnp.ndarray
    sigma: jnp.ndarray
    fit: TrajectoryFit


def _pass_fraction(fc, fs, order: int):
    """Trace of the Whittaker smoother per sample, ``mean_f 1 / (1 + (f / fc)^2d)`` over ``0 .. fs/2``, ~ the
    effective parameters per DOF and frame: ``(2 fc / fs) (pi / 2d) / sin(pi / 2d)``, at most 1."""
    a = np.pi / (2 * order)
    return jnp.minimum(2.0 * fc / fs * a / np.sin(a), 1.0)


def discrepancy_weight(model: Model, X, q_init, fs: float, sigma=None, order: int = 2, steps: int = 12):
    """The prior's weight for :func:`fit_trajectory` by the discrepancy principle, corrected for the fit's degrees of
    freedom: the cutoff ``fc`` (:func:`smoothness_weight`, every DOF alike) at which the weighted marker residual
    ``chi^2 = sum |x(q_k) - X_k|^2 / sigma^2`` of the fit equals its expectation ``N - tr S`` (``N = 3 n_markers T``;
    ``tr S ~ nq T`` times :func:`_pass_fraction`, the effective parameters of the smoother), found by bisection in
    ``log fc`` over ``2 Hz .. fs / 4`` (``steps`` fits, each from ``q_init``, e.g. per-frame IK). ``sigma`` (m):
    the marker noise (default :func:`marker_noise` of ``q_init``, which must then be per-frame fits).

    Why this rule: the plain discrepancy principle (``chi^2 = N``) ignores that the fit absorbs part of the noise --
    even the unsmoothed fit leaves ``chi^2 = (3 n_markers - nq) T``, 8/21 of ``N`` here -- and over-smooths (on the
    synthetic pitch at 360 Hz it picks ~20 Hz against an optimum near 30 Hz); Winter's residual analysis of the
    markers picks 9-14 Hz there, because a fast marker's spectrum reaches past its noise line. The correction uses
    only ``sigma`` and the smoother's known gain.
    """
    X = jnp.asarray(X, dtype=jnp.float64)
    q_init = jnp.asarray(q_init, dtype=jnp.float64)
    T, nm = X.shape[0], X.shape[1]
    sigma = marker_noise(model, X, q_init) if sigma is None else jnp.asarray(sigma, dtype=jnp.float64)
    W = 1.0 / sigma**2
    N = 3 * nm * T

    def fit(fc):
        lam = smoothness_weight(model, q_init, sigma, fc, fs, order)
        r = fit_trajectory(model, X, W, q_init, 1.0 / fs, lam, order)
        x = jax.vmap(lambda qk: marker_positions(model, qk))(r.q)
        excess = jnp.sum((x - X) ** 2) * W - (N - model.nq * T * _pass_fraction(fc, fs, order))
        return lam, r, excess

    def bisect(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        over = fit(jnp.exp(mid))[2] > 0  # residual too large: too smooth, raise fc
        return jnp.where(over, mid, lo), jnp.where(over, hi, mid)

    lo, hi = jax.lax.fori_loop(0, steps, bisect, (jnp.log(2.0), jnp.log(fs / 4.0)))
    fc = jnp.exp(0.5 * (lo + hi))
    lam, r, _ = fit(fc)
    return Discrepancy(lam, fc, sigma, r)
