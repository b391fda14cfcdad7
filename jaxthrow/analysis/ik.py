"""Inverse kinematics: joint angles from markers, frame by frame, by a weighted least-squares fit.

At each frame ``k`` the pose minimises ``sum_m w_m |x_m(q) - X_km|^2 + sum_j c_j q_j^2`` over all DOFs at once
(``c``: optional coordinate weights, a prior holding a DOF near 0, as OpenSim's coordinate tasks), with
``x(q) = marker_positions(model, q)``, by Levenberg-Marquardt (Marquardt's diagonal scaling, Jacobian by
``jax.jacfwd``) inside a ``lax.while_loop``; a ``lax.scan`` over the frames starts each frame at the
previous frame's solution, so that angles stay continuous (no 2 pi jumps) through fast rotations.

Gradients with respect to the markers (and weights) are taken by implicit differentiation at the optimum:
the per-frame solve sits in ``jax.lax.custom_root`` on the stationarity condition ``J^T W r (+ c q) = 0``, whose
tangent system is the normal equations ``(J^T W J + sum_m w_m r_m . d2x_m/dq2) dq = -d(J^T W r)``
(Gauss-Newton's ``J^T W J`` plus the residual's curvature, which vanishes for exact markers), an nq x nq solve.
The loop itself is never differentiated.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd import _guards
from ..rbd.kinematics import marker_positions
from ..rbd.model import Model

ITERATIONS = 50  # Levenberg-Marquardt steps per frame at most (accepted or rejected)
TOL = 1e-10  # the Gauss-Newton step at convergence, rad or m (every DOF)
# ... or converged when no step can lower the cost by more than this (squared weighted m): a frame whose DOFs are
# nearly dependent (shoulder_IE and elbow_PS with the elbow straight) has a long Gauss-Newton step along the
# dependent direction that moves no marker; it is at its optimum all the same.
FTOL = 1e-18


class IKResult(NamedTuple):
    """Solution of :func:`inverse_kinematics` over T frames: ``q (T, nq)`` (rad or m), ``residual_mm
    (T, n_markers)`` the distance of each model marker from its measurement (mm, unweighted),
    ``converged (T,)`` (the Gauss-Newton step fell below ``tol``) and ``iterations (T,)`` the steps taken."""

    q: jnp.ndarray
    residual_mm: jnp.ndarray
    converged: jnp.ndarray
    iterations: jnp.ndarray


def spd_solve(A, b):
    """``x`` with ``A x = b`` for a small symmetric positive (semi-)definite ``A (n, n)``, ``b (n,)``: Cholesky,
    unrolled into scalar operations. Under ``vmap`` over thousands of frames this is elementwise work that XLA
    fuses, where a batched LAPACK solve inside a ``while_loop`` stalled (jax 0.10.2, more than ~200 frames in
    one batch: the process sat idle). A non-positive pivot is clamped to 1e-300 (a huge step, rejected by the
    caller's cost test)."""
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        L[j][j] = jnp.sqrt(jnp.maximum(A[j, j] - sum(L[j][k] ** 2 for k in range(j)), 1e-300))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x)


def levenberg_marquardt(residual, q, iterations: int = ITERATIONS, tol: float = TOL):
    """Minimise ``|residual(q)|^2`` from ``q``: ``(q, steps, converged)``.

    Each step first forms the Gauss-Newton step ``dq = -(J^T J)^-1 J^T r``: below ``tol`` (rad or m) in every
    DOF, or lowering the linearized cost ``|r|^2`` by less than ``FTOL`` (``-r^T J dq``: no step can move the
    markers closer), it is taken and the fit has converged (the error is then ~ its square); else a
    Levenberg-Marquardt step, kept if it does not raise the cost (to round-off).
    """
    jac = jax.jacfwd(residual)
    eps = 1e-14 * jnp.eye(q.shape[0])

    def cond(s):
        return (s[3] < iterations) & ~s[4]

    def step(s):
        q, lam, c, k, _ = s
        r, J = residual(q), jac(q)
        H, b = J.T @ J, J.T @ r
        gn = -spd_solve(H + eps, b)
        done = (jnp.max(jnp.abs(gn)) < tol) | (-(b @ gn) < FTOL)
        dq = jnp.where(done, gn, spd_solve(H + lam * jnp.diag(jnp.diag(H)) + eps, -b))
        rn = residual(q + dq)
        ok = (rn @ rn <= c * (1.0 + 1e-12)) | done  # not higher, to round-off
        q = jnp.where(ok, q + dq, q)
        return q, jnp.where(ok, lam / 3.0, lam * 4.0), jnp.where(ok, rn @ rn, c), k + 1, done

    r = residual(q)
    s = (q, jnp.asarray(1e-3), r @ r, jnp.asarray(0), jnp.asarray(False))
    q, _, _, k, done = jax.lax.while_loop(cond, step, s)
    return q, k, done


def _tangent_solve(g, y):
    """Solve the linearized stationarity condition ``g(x) = y`` (``g``: its nq x nq Hessian)."""
    return jnp.linalg.solve(jax.jacfwd(g)(y), y)


def solve_frame(model: Model, x, w, q_init, iterations: int = ITERATIONS, tol: float = TOL, c=None):
    """One frame's fit of markers ``x (n_markers, 3)`` with weights ``w (n_markers,)`` from ``q_init (nq,)``,
    and coordinate weights ``c (nq,)`` (m^2 per rad^2 or per m^2; default none).

    Returns ``(q (nq,), steps (), converged ())``; ``q`` is differentiable in ``x`` and ``w`` (implicit).
    """
    sw = jnp.sqrt(w)[:, None]

    # no rows for the coordinates without weights (c None): the 13-DOF fit's program unchanged
    def residual(q):
        r = (sw * (marker_positions(model, q) - x)).ravel()
        return r if c is None else jnp.concatenate([r, jnp.sqrt(c) * q])

    def stationarity(q):  # J^T W r, with w outside the square root (differentiable at w = 0)
        def cost(q):
            markers = jnp.sum(w * jnp.sum((marker_positions(model, q) - x) ** 2, 1))
            return 0.5 * (markers if c is None else markers + jnp.sum(c * q**2))

        return jax.grad(cost)(q)

    def solve(_, q):
        q, k, ok = levenberg_marquardt(residual, q, iterations, tol)
        return q, jnp.stack([k, ok]).astype(q.dtype)  # custom_root wants float aux

    q, aux = jax.lax.custom_root(stationarity, q_init, solve, _tangent_solve, has_aux=True)
    return q, aux[0].astype(int), aux[1] > 0


@eqx.filter_jit
def _fit(model: Model, X, W, q0, iterations: int, tol: float, c=None) -> IKResult:
    def frame(q, xw):
        x, w = xw
        q, k, ok = solve_frame(model, x, w, q, iterations, tol, c)
        e = 1e3 * jnp.linalg.norm(marker_positions(model, q) - x, axis=1)
        return q, IKResult(q, e, ok, k)

    if q0.ndim == 2:  # every frame from its own start, all at once
        return jax.vmap(lambda x, w, q: frame(q, (x, w))[1])(X, W, q0)
    return jax.lax.scan(frame, q0, (X, W))[1]


def tait_bryan(R, axes):
    """Angles ``(..., 3)``: ``(a, b, c)``, ``|b| <= pi/2``, with ``R = R_i(a) R_j(b) R_k(c)`` (``i, j, k``
    distinct), for ``R (..., 3, 3)``."""
    i, j, k = axes
    e = 1.0 if (j - i) % 3 == 1 else -1.0
    a = jnp.arctan2(-e * R[..., j, k], R[..., k, k])
    b = jnp.arcsin(jnp.clip(e * R[..., i, k], -1.0, 1.0))
    return jnp.stack([a, b, jnp.arctan2(-e * R[..., i, j], R[..., i, i])], -1)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _columns(*c):
    return np.stack(c, axis=-1)


def initial_poses(model: Model, x: dict[str, np.ndarray]) -> np.ndarray:
    """Analytic start poses ``(T, nq)`` of a fit from virtual markers ``x[name] (T, 3)``, unwrapped in time
    (each angle continuous from frame to frame, so that frames fitted apart stay on one branch).

    Trunk: origin T-LOW, Z towards T-UP, Y away from SHO; the shoulder from the upper arm (SHO -> ELB) and the
    forearm's plane; the elbow and wrist from the forearm and hand directions."""
    i = model.dof_index
    x = {k: np.atleast_2d(np.asarray(v, dtype=np.float64)) for k, v in x.items()}
    T = len(x["T-LOW"])
    q = np.zeros((T, model.nq))
    q[:, [i("trunk_FB"), i("trunk_RL"), i("trunk_UD")]] = x["T-LOW"]
    zt = _unit(x["T-UP"] - x["T-LOW"])
    lat = x["SHO"] - x["T-LOW"]
    yt = -_unit(lat - np.sum(lat * zt, -1, keepdims=True) * zt)
    Rt = _columns(np.cross(yt, zt), yt, zt)
    q[:, [i("trunk_PA"), i("trunk_LM"), i("trunk_LR")]] = np.asarray(tait_bryan(Rt, (1, 0, 2)))

    wc = 0.5 * (x["WR-R"] + x["WR-U"])
    u, f = _unit(x["ELB"] - x["SHO"]), _unit(wc - x["ELB"])
    zu = _unit(np.cross(u, f))
    Ru = _columns(np.cross(-u, zu), -u, zu)
    q[:, [i("shoulder_FE"), i("shoulder_ED"), i("shoulder_IE")]] = np.asarray(
        tait_bryan(np.swapaxes(Rt, -1, -2) @ Ru, (2, 0, 1))
    ) * np.array([1.0, -1.0, 1.0])  # the second angle is about -X: -shoulder_ED
    RuT = np.swapaxes(Ru, -1, -2)
    fu, ru = (RuT @ f[..., None])[..., 0], (RuT @ (x["WR-R"] - x["WR-U"])[..., None])[..., 0]
    ef = np.arctan2(fu[:, 0], -fu[:, 1])
    ps = np.arctan2(ru[:, 0] * np.cos(ef) + ru[:, 1] * np.sin(ef), ru[:, 2])
    ce, se, cp, sp = np.cos(ef), np.sin(ef), np.cos(ps), np.sin(ps)
    o, z = np.ones(T), np.zeros(T)
    Re = np.stack([np.stack([ce, -se, z], -1), np.stack([se, ce, z], -1), np.stack([z, z, o], -1)], -2)
    Rp = np.stack([np.stack([cp, z, sp], -1), np.stack([z, o, z], -1), np.stack([-sp, z, cp], -1)], -2)
    Rf = Ru @ Re @ Rp
    h = (np.swapaxes(Rf, -1, -2) @ _unit(x["MP"] - wc)[..., None])[..., 0]
    q[:, [i("elbow_EF"), i("elbow_PS")]] = np.stack([ef, ps], -1)
    q[:, [i("wrist_FE"), i("wrist_UR")]] = np.stack([np.arctan2(h[:, 0], -h[:, 1]), np.arcsin(-h[:, 2])], -1)
    rot = np.array([t != "prismatic" for t in model.joint_types])
    q[:, rot] = np.unwrap(q[:, rot], axis=0)
    return q


def initial_pose(model: Model, x: dict[str, np.ndarray]) -> np.ndarray:
    """The analytic start pose ``(nq,)`` of a fit, from one frame of virtual markers ``x[name] (3,)``
    (:func:`initial_poses` of that frame)."""
    return initial_poses(model, x)[0]


def inverse_kinematics(
    model: Model,
    markers,
    weights=None,
    q0=None,
    iterations: int = ITERATIONS,
    tol: float = TOL,
    labels: Sequence[str] | None = None,
    coordinate_weights=None,
) -> IKResult:
    """Joint angles of every frame of ``markers (T, n_markers, 3)`` (m, order of ``model.marker_names``).

    ``weights``: ``(n_markers,)`` or ``(T, n_markers)``, non-negative (default 1). ``q0 (nq,)``: the start
    of the first frame (default: the analytic pose of :func:`initial_pose` from the first
    frame, for the 13-DOF model and concrete markers); each later frame starts at the one before.
    ``q0 (T, nq)``: each frame's own start (e.g. :func:`initial_poses`, or a calibration's poses
    interpolated), and the frames are solved all at once (``vmap``), not one after the other.
    ``labels``: the names of the columns of ``markers`` (e.g. ``trial.labels``), reordered to the model's.
    At most ``iterations`` Levenberg-Marquardt steps per frame, converged when the Gauss-Newton step is
    below ``tol`` (rad or m) in every DOF. ``coordinate_weights (nq,)``: ``c`` of the module docstring, >= 0
    (m^2 per rad^2: ``(sigma_marker / sigma_dof)^2`` holds a DOF to ``sigma_dof`` as a weight-1 marker is held to
    ``sigma_marker``), default none.
    Differentiable in ``markers`` and ``weights``; ``jax.vmap`` over trials (pass ``q0`` then).
    """
    fn = "inverse_kinematics"
    names = tuple(model.marker_names)
    X = jnp.asarray(markers, dtype=jnp.float64)
    if X.ndim != 3 or X.shape[2] != 3:
        raise ValueError(f"{fn}: markers have shape {X.shape}, expected (T, n_markers, 3)")
    if labels is not None:
        missing = [n for n in names if n not in labels]
        if missing or len(labels) != X.shape[1]:
            raise ValueError(
                f"{fn}: labels {tuple(labels)} for {X.shape[1]} marker columns, missing {missing}; "
                f"the model needs {', '.join(names)}"
            )
        X = X[:, [list(labels).index(n) for n in names]]
    T, nm = X.shape[0], len(names)
    if X.shape[1] != nm or T < 1:
        raise ValueError(f"{fn}: markers have shape {X.shape}, expected (T >= 1, {nm}, 3) for {names}")
    W = jnp.ones(nm) if weights is None else jnp.asarray(weights, dtype=jnp.float64)
    if W.shape not in ((nm,), (T, nm)):
        raise ValueError(f"{fn}: weights have shape {W.shape}, expected ({nm},) or ({T}, {nm})")
    W = jnp.broadcast_to(W, (T, nm))
    if q0 is None:
        if isinstance(X, jax.core.Tracer):
            raise ValueError(f"{fn}: q0 is needed when the markers are traced (under jit, vmap or grad)")
        q0 = initial_pose(model, dict(zip(names, np.asarray(X[0]))))
    q0 = jnp.asarray(q0, dtype=jnp.float64)
    if q0.shape not in ((model.nq,), (T, model.nq)):
        raise ValueError(f"{fn}: q0 has shape {q0.shape}, expected ({model.nq},) or ({T}, {model.nq})")
    c = None
    if coordinate_weights is not None:
        c = jnp.asarray(coordinate_weights, dtype=jnp.float64)
        if c.shape != (model.nq,):
            raise ValueError(f"{fn}: coordinate_weights have shape {c.shape}, expected ({model.nq},)")
        c = _guards.error_if(c, (c < 0).any() | jnp.isnan(c).any(), f"{fn}: coordinate_weights must be >= 0")
    (x_bad, x_msg), (w_bad, w_msg) = input_checks(X, W)
    X = _guards.error_if(X, x_bad, x_msg)
    W = _guards.error_if(W, w_bad, w_msg)
    return _fit(model, X, W, q0, iterations, tol, c)


def input_checks(markers, weights):
    """The run-time checks of :func:`inverse_kinematics`'s values, ``(failed, message)`` pairs, for ``markers
    (T, n_markers, 3)`` and ``weights`` (JAX or NumPy arrays): raised in its program (:mod:`jaxthrow._guards`),
    and by :func:`jaxthrow.pipeline.run_prepared` on each trial's NumPy inputs before its compiled call."""
    fn = "inverse_kinematics"
    # NumPy: no program
    xp = np if isinstance(markers, np.ndarray) and isinstance(weights, np.ndarray) else jnp
    return (
        (xp.isnan(markers).any(), f"{fn}: markers contain NaN (fill or drop gaps first)"),
        ((weights < 0).any() | xp.isnan(weights).any(), f"{fn}: weights must be finite and >= 0"),
    )
