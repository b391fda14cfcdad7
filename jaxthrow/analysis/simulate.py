"""Forward re-simulation: integrate the equations of motion under the inverse-dynamics forces.

    qdd = M(q)^-1 (tau(t) + V(q, qd) + g(q))        (:func:`jaxthrow.forward_dynamics`)

from the state ``(q0, qd0)`` at ``t_start`` to ``t_end`` by the classical fourth-order Runge-Kutta
method at a fixed step ``dt``, with ``tau(t)`` interpolated between its samples. Comparing the
re-simulated pose at release with the IK pose checks the whole inverse pipeline (Table 2 of
Hirashima et al. 2008). The integration is a ``jax.lax.scan``: differentiable with respect to the
forces, the initial state and the model's parameters.

The forward dynamics runs the scalar fast path with the model's 0 / +-1 entries folded where its structure is
known (:func:`jaxthrow.dynamics.structure`, or assumed), each RK4 stage in one fused loop. Reverse mode is the
discrete adjoint of RK4 (:func:`_rk4_bwd`): the stage states are stored, the steps run backwards, and each stage's
forward dynamics is differentiated by the same scalar algorithms (``M^-1`` of the cotangent, then reverse mode
through the RNEA), never through the world-frame path, whose derivatives cost ~50 times a scalar forward dynamics
per stage, unbatched. The gradients are those of the computed function, exactly (the tests hold them against
central differences and against reverse mode through the world-frame path), also at the entries folded forward.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd import _scalar as s
from ..rbd.dynamics import (
    _checked,
    _contextual,
    _fast_numbers,
    _forward,
    _forward_folded,
    _forward_vjp_numbers,
    _forward_vjp_scalars,
    _lifted,
    _number_values,
    _numbers,
    _numbers_of,
    _scattered,
    _stack,
    _structure_for,
)
from ..rbd.kinematics import check_vector, marker_positions
from ..rbd.model import Model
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


def _integrated(model: Model, ts, tau, q0, qd0, t_start, dt, n_steps: int, interpolation: str, known, check):
    times = t_start + 0.5 * dt * jnp.arange(2 * n_steps + 1)  # steps and half steps, (2 n_steps + 1,)
    if interpolation == "spline":
        tau_t = spline_eval(spline_fit(ts, tau), times)
    else:
        tau_t = jax.vmap(lambda y: jnp.interp(times, ts, y), in_axes=1, out_axes=1)(tau)
    xs = jnp.stack([tau_t[0:-1:2], tau_t[1::2], tau_t[1::2], tau_t[2::2]], axis=1)  # (n_steps, 4, nq)
    q, qd, qdd, qddn = _rk4((model, xs, q0, qd0), dt, known)
    q, qd, qdd, qddn = _checked((q, qd, qdd, qddn), model, known, check, "resimulate")
    return Simulation(
        t=times[::2],
        q=jnp.concatenate([q0[None], q]),
        qd=jnp.concatenate([qd0[None], qd]),
        qdd=jnp.concatenate([qdd, qddn[None]]),
        tau=tau_t[::2],
    )


# The RK4 stages' weights: stage i at q + A_i dt kq_(i-1), qd + A_i dt kqd_(i-1); the step adds B_i dt (kq_i, kqd_i).
_A = (0.0, 0.5, 0.5, 1.0)
_B = (1 / 6, 1 / 3, 1 / 3, 1 / 6)


def _entries(*xs):
    """Each array ``(n,)`` as a list of its lifted scalars (:mod:`jaxthrow._scalar`)."""
    return [[x[i] for i in range(x.shape[0])] for x in _lifted(*xs)]


def _split(x, *sizes):
    out, k = [], 0
    for n in sizes:
        out.append(x[k : k + n])
        k += n
    return out


def _stage(model: Model, num, carry, x):
    """One RK4 stage in one fused loop (:func:`jaxthrow.dynamics._stack`): ``carry (9 nq,)`` = ``q, qd`` (the
    step's start), ``kq, kqd`` (the last stage's), the step's sums ``dq, dqd``, and this stage's ``Q, QD, K``;
    ``x (2 + nq,)`` = ``a_i dt, b_i dt, tau_i``. ``Q, QD = q + a kq, qd + a kqd``, ``K = forward_dynamics(Q, QD,
    tau)``; ``kq, kqd = QD, K``."""
    nq = model.nq
    c, x = _entries(carry, x)
    q, qd, kq, kqd, dq, dqd, *_ = _split(c, *(nq,) * 6)
    a, b, tau = x[0], x[1], x[2:]
    Q = [s.add(u, s.mul(a, v)) for u, v in zip(q, kq)]
    QD = [s.add(u, s.mul(a, v)) for u, v in zip(qd, kqd)]
    K = _forward(model, num, Q, QD, tau)
    dq = [s.add(u, s.mul(b, v)) for u, v in zip(dq, QD)]
    dqd = [s.add(u, s.mul(b, v)) for u, v in zip(dqd, K)]
    return _stack([*q, *qd, *QD, *K, *dq, *dqd, *Q, *QD, *K])


def _steps(model: Model, xs, q0, qd0, dt, known):
    """RK4 over the stage forces ``xs (n_steps, 4, nq)``: the states after each step ``q, qd (n_steps, nq)``,
    ``qdd (n_steps, nq)`` at the start of each step and ``qddn (nq,)`` at the end; and, for the adjoint, every
    stage's ``Q, QD, K (n_steps, 4, 3 nq)`` (its state and forward dynamics) and the end state ``qn, qdn, qddn``."""
    nq = model.nq
    num = _fast_numbers(model, known)
    ab = jnp.broadcast_to(jnp.stack([jnp.asarray(_A), jnp.asarray(_B)], axis=1) * dt, (xs.shape[0], 4, 2))

    def step(state, x):  # the four stages as a scan, so the forward dynamics is traced (and compiled) once
        carry = jnp.concatenate([state, jnp.zeros(7 * nq)])
        carry, ys = jax.lax.scan(lambda c, x: (c := _stage(model, num, c, x), c), carry, x)
        q, qd, _, _, dq, dqd = _split(carry, *(nq,) * 6)
        state = jnp.concatenate([q + dq, qd + dqd])
        return state, (state, ys[:, 6 * nq :])

    per_stage = jnp.concatenate([ab, xs], axis=2)
    state, (states, stages) = jax.lax.scan(step, jnp.concatenate([q0, qd0]), per_stage)
    qn, qdn = state[:nq], state[nq:]
    qddn = _forward_folded(model, known, qn, qdn, xs[-1, 3])
    return (states[:, :nq], states[:, nq:], stages[:, 0, 2 * nq :], qddn), (stages, qn, qdn, qddn)


@eqx.filter_custom_vjp
def _rk4(primals, dt, known):
    """``primals = (model, xs, q0, qd0)`` -> ``(q, qd, qdd, qddn)`` of :func:`_steps`; reverse mode by the discrete
    adjoint of RK4 (:func:`_rk4_bwd`)."""
    return _steps(*primals, dt, known)[0]


@_rk4.def_fwd
def _rk4_fwd(perturbed, primals, dt, known):
    return _steps(*primals, dt, known)


def _adjoint_stage(model: Model, num, carry, x, outer):
    """One RK4 stage in reverse, in one fused loop: ``carry (5 nq,)`` = the cotangents ``lq, lqd`` of the step's
    start state so far, ``ckq, ckqd`` of this stage's ``kq, kqd`` from the next stage, and this stage's ``ctau``
    (``= M^-1`` of its ``K``'s cotangent); ``x (3 + 3 nq,)`` = ``a_i dt, b_i dt, [i = 1], Q, QD, K``;
    ``outer (3 nq,)`` = the cotangents of the step's end state and of ``qdd`` at its start (stage 1's ``K``)."""
    nq = model.nq
    c, x, o = _entries(carry, x, outer)
    lq, lqd, ckq, ckqd = _split(c, nq, nq, nq, nq)
    a, b, first, Q, QD, K = x[0], x[1], x[2], *_split(x[3:], nq, nq, nq)
    lq1, lqd1, cqdd = _split(o, nq, nq, nq)
    # kqd_i = K_i: into the step's sum, stage i+1's velocity, and (stage 1) the output qdd
    cK = [s.add(s.add(s.mul(b, u), v), s.mul(first, w)) for u, v, w in zip(lqd1, ckqd, cqdd)]
    gQ, gQD, ctau = _forward_vjp_scalars(model, num, Q, QD, K, cK)
    # kq_i = QD_i: into the step's sum and stage i+1's position
    gQD = [s.add(s.add(g, s.mul(b, u)), v) for g, u, v in zip(gQD, lq1, ckq)]
    return _stack(
        [
            *(s.add(u, v) for u, v in zip(lq, gQ)),
            *(s.add(u, v) for u, v in zip(lqd, gQD)),
            *(s.mul(a, g) for g in gQ),
            *(s.mul(a, g) for g in gQD),
            *ctau,
        ]
    )


@_rk4.def_bwd
def _rk4_bwd(residuals, cotangents, perturbed, primals, dt, known):
    """The discrete adjoint of RK4: the steps in reverse, each stage by :func:`_adjoint_stage` at the stored stage
    state (the forward dynamics' vector-Jacobian product by the scalar algorithms,
    :func:`jaxthrow.dynamics._forward_vjp_scalars`, and the chain rule through the stage sums by hand, in one
    fused loop). Then, where a model array is differentiated, the cotangents of the numbers that depend on it,
    at every stage at once (vmapped, :func:`jaxthrow.dynamics._forward_vjp_numbers`), summed and mapped to the
    model's arrays."""
    model, xs, q0, _ = primals
    stages, qn, qdn, qddn = residuals
    nq, n_steps = model.nq, xs.shape[0]
    cq, cqd, cqdd, cqddn = (
        jnp.zeros_like(x) if c is None else c for c, x in zip(cotangents, (xs[:, 0], xs[:, 0], xs[:, 0], q0))
    )
    num = _fast_numbers(model, known)
    coef = jnp.stack([jnp.asarray(_A) * dt, jnp.asarray(_B) * dt, jnp.asarray([1.0, 0.0, 0.0, 0.0])], axis=1)
    per_stage = jnp.concatenate([jnp.broadcast_to(coef, (n_steps, 4, 3)), stages], axis=2)

    def step(carry, x):  # the cotangents (lq1, lqd1) of the state after the step -> those of the state before
        gq, gqd, gqdd, per = x
        outer = jnp.concatenate([carry + jnp.concatenate([gq, gqd]), gqdd])
        c = jnp.concatenate([outer[: 2 * nq], jnp.zeros(3 * nq)])
        c, ys = jax.lax.scan(
            lambda c, x: (c := _adjoint_stage(model, num, c, x, outer), c), c, per, reverse=True
        )
        return c[: 2 * nq], ys[:, 4 * nq :]

    # qddn = forward_dynamics(qn, qdn, tau_n), an output of its own
    last = _adjoint_stage(
        model,
        num,
        jnp.zeros(5 * nq),
        jnp.concatenate([jnp.zeros(3), qn, qdn, qddn]),
        jnp.concatenate([jnp.zeros(2 * nq), cqddn]),
    )
    carry, ctau = jax.lax.scan(step, last[: 2 * nq], (cq, cqd, cqdd, per_stage), reverse=True)
    ctau_n = last[4 * nq :]
    cmodel = jax.tree.map(lambda _: None, model)  # zero where no number depends on a perturbed array
    numbers = _numbers_of(model, perturbed[0])
    if numbers:
        frames = [
            jnp.concatenate([x.reshape(-1, nq), y[None]])
            for x, y in (
                (stages[..., :nq], qn),
                (stages[..., nq : 2 * nq], qdn),
                (stages[..., 2 * nq :], qddn),
                (ctau, ctau_n),
            )
        ]
        values = jnp.broadcast_to(
            _number_values(model, numbers), (len(frames[0]), sum(map(len, numbers.values())))
        )
        per_frame = jax.vmap(lambda v, *x: _forward_vjp_numbers(model, known, numbers, v, *x))(
            values, *frames
        )
        cmodel = jax.vjp(_numbers, model)[1](_scattered(model, numbers, jnp.sum(per_frame, axis=0)))[0]
        cmodel = jax.tree.map(lambda c, p: c if p else None, cmodel, perturbed[0])
    ctau = ctau.at[-1, 3].add(ctau_n)
    return tuple(
        c if p else None for c, p in zip((cmodel, ctau, carry[:nq], carry[nq:]), (True, *perturbed[1:]))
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
    ``q0`` and ``qd0`` (first order, by the discrete adjoint (module docstring), which stores the four stage
    states of every step: 13 DOF, 600 steps, 0.75 MB); the cotangents of a model array are computed only where
    it is differentiated (the joints' axes and rotations take the slower way, through the whole forward dynamics).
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
    known, check = _structure_for(model)  # the model's 0 / +-1 entries folded in the forward dynamics
    return integrate(model, ts, tau[i0 : i1 + 1], q0, qd0, t_start, dt, n_steps, interpolation, known, check)


def marker_errors_mm(model: Model, q_sim, q_ref):
    """``|x_k(q_sim) - x_k(q_ref)|`` in mm for each marker ``k``, shape ``(n_markers,)``, order of
    ``model.marker_names``; ``q_sim, q_ref (nq,)`` (e.g. the re-simulated and the IK pose at release)."""
    q_sim = check_vector("marker_errors_mm", "q_sim", q_sim, model.nq)
    q_ref = check_vector("marker_errors_mm", "q_ref", q_ref, model.nq)
    d = marker_positions(model, q_sim) - marker_positions(model, q_ref)
    return 1e3 * jnp.linalg.norm(d, axis=-1)
