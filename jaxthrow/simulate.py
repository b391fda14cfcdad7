"""Forward re-simulation: integrate the equations of motion under the inverse-dynamics forces.

    qdd = M(q)^-1 (tau(t) + V(q, qd) + g(q))        (:func:`jaxthrow.forward_dynamics`)

from the state ``(q0, qd0)`` at ``t_start`` to ``t_end`` by the classical fourth-order Runge-Kutta
method at a fixed step ``dt``, with ``tau(t)`` interpolated between its samples. Comparing the
re-simulated pose at release with the IK pose checks the whole inverse pipeline (Table 2 of
Hirashima et al. 2008). The integration is a ``jax.lax.scan``: differentiable with respect to the
forces, the initial state and the model's parameters.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .dynamics import _contextual, forward_dynamics
from .kinematics import check_vector, marker_positions
from .model import Model
from .signal import spline_eval, spline_fit

INTERPOLATIONS = ("spline", "linear")
_TIME_TOL = 1e-9  # s, slack in the window checks


class Simulation(NamedTuple):
    """A re-simulated trajectory at every integration step, the start included (``S = n_steps + 1``).

    ``t (S,)`` s; ``q, qd, qdd (S, nq)`` (rad or m, per s, per s^2); ``tau (S, nq)`` the interpolated
    generalized forces at those times (N m or N).
    """

    t: jnp.ndarray
    q: jnp.ndarray
    qd: jnp.ndarray
    qdd: jnp.ndarray
    tau: jnp.ndarray


def _window(fn, t, t_start, t_end, dt, min_samples):
    """Trace-time checks; the step count and the sample range ``[i0, i1]`` that covers the window."""
    try:
        t = np.asarray(t, dtype=np.float64)
    except jax.errors.TracerArrayConversionError:
        raise ValueError(f"{fn}: argument 't' must be concrete sample times (not traced)") from None
    if t.ndim != 1 or len(t) < 2 or not np.all(np.diff(t) > 0):
        raise ValueError(f"{fn}: argument 't' must be strictly increasing sample times (T,), T >= 2")
    if not dt > 0:
        raise ValueError(f"{fn}: argument 'dt' = {dt}, expected > 0 s")
    if not t_end > t_start:
        raise ValueError(f"{fn}: argument 't_end' = {t_end} s, expected > t_start = {t_start} s")
    if t_start < t[0] - _TIME_TOL:
        raise ValueError(f"{fn}: argument 't_start' = {t_start} s is before the first sample t[0] = {t[0]} s")
    if t_end > t[-1] + _TIME_TOL:
        raise ValueError(f"{fn}: argument 't_end' = {t_end} s is after the last sample t[-1] = {t[-1]} s")
    n = (t_end - t_start) / dt
    if abs(n - round(n)) > 1e-9:
        raise ValueError(
            f"{fn}: argument 'dt' = {dt} s does not divide t_end - t_start = {t_end - t_start} s "
            f"into whole steps ({n} steps)"
        )
    i0 = max(int(np.searchsorted(t, t_start + _TIME_TOL, side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(t, t_end - _TIME_TOL, side="left")), len(t) - 1)
    i1 = min(max(i1, i0 + min_samples - 1), len(t) - 1)  # widen a window shorter than the interpolant's
    i0 = max(min(i0, i1 - min_samples + 1), 0)
    if i1 - i0 + 1 < min_samples:
        raise ValueError(f"{fn}: argument 't' has {len(t)} samples, the interpolation needs {min_samples}")
    return round(n), i0, i1


def _integrated(model: Model, ts, tau, q0, qd0, t_start, dt, n_steps: int, interpolation: str):
    times = t_start + 0.5 * dt * jnp.arange(2 * n_steps + 1)  # steps and half steps, (2 n_steps + 1,)
    if interpolation == "spline":
        tau_t = spline_eval(spline_fit(ts, tau), times)
    else:
        tau_t = jax.vmap(lambda y: jnp.interp(times, ts, y), in_axes=1, out_axes=1)(tau)

    # The four RK4 stages as a scan over (a_i, b_i, tau_i), so forward dynamics is traced (and compiled) once.
    a = jnp.array([0.0, 0.5, 0.5, 1.0]) * dt
    b = jnp.array([1.0, 2.0, 2.0, 1.0]) * dt / 6

    def stage(carry, x):
        q, qd, kq, kqd, dq, dqd = carry
        ai, bi, tau = x
        kq, kqd = qd + ai * kqd, forward_dynamics(model, q + ai * kq, qd + ai * kqd, tau)
        return (q, qd, kq, kqd, dq + bi * kq, dqd + bi * kqd), kqd

    @jax.checkpoint  # store one state per step for the gradient (13 DOF, 600 steps: 1 MB, not 58 MB)
    def step(state, taus):
        q, qd = state
        z = jnp.zeros_like(q)
        (*_, dq, dqd), k = jax.lax.scan(stage, (q, qd, z, z, z, z), (a, b, taus))
        q, qd = q + dq, qd + dqd
        return (q, qd), (q, qd, k[0])

    xs = jnp.stack([tau_t[0:-1:2], tau_t[1::2], tau_t[1::2], tau_t[2::2]], axis=1)  # (n_steps, 4, nq)
    (qn, qdn), (q, qd, qdd) = jax.lax.scan(step, (q0, qd0), xs)
    qddn = forward_dynamics(model, qn, qdn, tau_t[-1])
    return Simulation(
        t=times[::2],
        q=jnp.concatenate([q0[None], q]),
        qd=jnp.concatenate([qd0[None], qd]),
        qdd=jnp.concatenate([qdd, qddn[None]]),
        tau=tau_t[::2],
    )


_integrate = eqx.filter_jit(_integrated)


def resimulate(
    model: Model,
    t,
    tau,
    q0,
    qd0,
    t_start: float = -0.150,
    t_end: float = 0.0,
    dt: float = 0.25e-3,
    interpolation: str = "spline",
) -> Simulation:
    """Integrate ``M(q) qdd = tau(t) + V(q, qd) + g(q)`` by RK4 at the fixed step ``dt`` (s) from
    ``(q0, qd0) (nq,)`` at ``t_start`` to ``t_end`` (s, the same clock as ``t``).

    ``tau (T, nq)``: generalized forces (N m or N) sampled at the concrete, increasing times ``t (T,)``
    (s), e.g. the inverse-dynamics output; RK4 evaluates them at the steps and half steps.
    ``interpolation="spline"`` (default): the not-a-knot cubic spline (:func:`jaxthrow.signal.spline_fit`)
    through the samples that cover ``[t_start, t_end]``, fourth-order accurate in the sample spacing;
    ``"linear"``: piecewise linear, second order. On the synthetic pitch (2000 Hz, -150 .. 0 ms) the
    largest marker error at release is 4e-5 mm with the spline and 3.2 mm with linear interpolation.
    Only the samples covering the window are used (at least 4 for the spline): ``model`` is the model
    valid over it (the ball in the hand before release), and forces sampled outside it may belong to
    another (after release). A sample at ``t_end`` itself should be the limit from inside the window.
    ``(t_end - t_start) / dt`` must be a whole number (to 1e-9), fixed at trace time, and the window
    must lie inside ``[t[0], t[-1]]``; otherwise ``ValueError`` naming the argument.
    Returns a :class:`Simulation` with ``n_steps + 1`` states. Differentiable in ``model``, ``tau``,
    ``q0`` and ``qd0`` (each step is checkpointed, so the gradient stores one state per step).
    """
    fn = "resimulate"
    if interpolation not in INTERPOLATIONS:
        raise ValueError(
            f"{fn}: argument 'interpolation' is {interpolation!r}, expected one of {INTERPOLATIONS}"
        )
    t_start, t_end, dt = float(t_start), float(t_end), float(dt)
    n_steps, i0, i1 = _window(fn, t, t_start, t_end, dt, 4 if interpolation == "spline" else 2)
    nq, T = model.nq, np.shape(t)[0]
    tau = jnp.asarray(tau, dtype=float)
    if tau.shape != (T, nq):
        raise ValueError(
            f"{fn}: argument 'tau' has shape {tau.shape}, expected ({T}, {nq}) to match t and the model"
        )
    q0 = check_vector(fn, "q0", jnp.asarray(q0, dtype=float), nq)
    qd0 = check_vector(fn, "qd0", jnp.asarray(qd0, dtype=float), nq)
    ts = jnp.asarray(np.asarray(t, dtype=np.float64)[i0 : i1 + 1])
    t_start, dt = jnp.asarray(t_start), jnp.asarray(dt)  # traced: only a new n_steps recompiles
    # Within an assumed structure or collected checks (jaxthrow.dynamics._contextual), traced in the caller's
    # program: the jit's cache of traces does not know the context.
    integrate = _integrated if _contextual() else _integrate
    return integrate(model, ts, tau[i0 : i1 + 1], q0, qd0, t_start, dt, n_steps, interpolation)


def marker_errors_mm(model: Model, q_sim, q_ref):
    """``|x_k(q_sim) - x_k(q_ref)|`` in mm for each marker ``k``, shape ``(n_markers,)``, order of
    ``model.marker_names``; ``q_sim, q_ref (nq,)`` (e.g. the re-simulated and the IK pose at release)."""
    q_sim = check_vector("marker_errors_mm", "q_sim", q_sim, model.nq)
    q_ref = check_vector("marker_errors_mm", "q_ref", q_ref, model.nq)
    d = marker_positions(model, q_sim) - marker_positions(model, q_ref)
    return 1e3 * jnp.linalg.norm(d, axis=-1)
