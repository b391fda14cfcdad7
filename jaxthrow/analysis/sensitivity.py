"""Differentiable sensitivity studies: what release speed, peak torques and induced accelerations depend on.

* **Release speed by forward simulation**: ``v_rel = |d/dt x_MP(q(0))|`` with ``q(t)`` integrated by RK4
  (:func:`jaxthrow.resimulate`) from ``(q0, qd0)`` at ``t_start`` under given generalized forces ``tau(t)``;
  a scalar, differentiable in the model's parameters, the forces and the initial state.
* **Torque perturbations**: one DOF's force profile changed inside a Gaussian window
  ``w(t) = exp(-((t - c) / s)^2 / 2)``: ``tau_i'(t) = tau_i(t) + w(t) ((1 + a) tau_i(t - d) - tau_i(t))``
  (``a``: relative amplitude change, ``d``: timing shift, s; ``tau_i(t - d)`` from the not-a-knot spline
  through the samples), differentiable in ``a`` and ``d``; ``a = d = 0`` returns ``tau`` exactly.
* **Segment factors**: multiplicative factors per segment on mass, CoM offset (from the body origin: the
  proximal joint for the arm segments, T-LOW for the trunk), inertia tensor, and on the segment's geometric
  length (its distal joint position and the markers placed at its far end; inertial parameters unchanged).
  All factors equal to 1 return the model unchanged, bit for bit.
* **Front end**: markers -> ``filtfilt(fc)`` -> spline to the analysis grid -> IK (implicit gradient) ->
  spline derivatives -> RNEA, differentiable in the markers and the cutoff.
* **BSIP uncertainty**: Monte-Carlo of the segment factors (uniform, independent per segment and quantity)
  through inverse dynamics, the clinical moments and the induced-acceleration integrals, vmapped over models,
  beside the first-order (Jacobian) estimate of the same spread.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd.dynamics import assume_structure, bias_terms, crba, rnea, structure
from ..rbd.kinematics import marker_positions
from ..rbd.model import Model
from ..throwing.models import release_ball
from .iaa import prescribed_accelerations
from .ik import inverse_kinematics
from .pipeline import PRESCRIBED_DOFS, RESIM_DT, clinical_moments
from .signal import Spline, filtfilt, spline_eval, spline_fit
from .simulate import resimulate

INERTIAL_SEGMENTS = ("trunk", "upper_arm", "forearm", "hand")
# What a segment's length scales in the 13-DOF model: the joints and markers at its far end.
_LENGTH = {
    "trunk": (("shoulder_FE",), ("T-UP",)),
    "upper_arm": (("elbow_EF",), ()),
    "forearm": (("wrist_FE",), ("WR-R", "WR-U")),
    "hand": ((), ("MP",)),
}
BSIP_SPREAD = (0.05, 0.02, 0.10)  # half-ranges of the uniform mass, CoM and inertia factors


class Factors(NamedTuple):
    """Multiplicative factors per segment of :data:`INERTIAL_SEGMENTS`, each ``(4,)``: ``mass``, ``com``
    (the CoM offset from its body origin), ``inertia`` (the whole tensor), ``length`` (geometric)."""

    mass: jnp.ndarray
    com: jnp.ndarray
    inertia: jnp.ndarray
    length: jnp.ndarray

    @classmethod
    def ones(cls) -> Factors:
        return cls(*(jnp.ones(len(INERTIAL_SEGMENTS)) for _ in range(4)))


def scale_model(model: Model, f: Factors) -> Model:
    """``model`` with the segment factors ``f`` applied (``m_s f_m``, ``c_s f_c``, ``I_s f_I``; lengths per
    ``_LENGTH``). Segments not in :data:`INERTIAL_SEGMENTS` (the ball) are unchanged."""
    seg = np.array([model.segment_index(n) for n in INERTIAL_SEGMENTS])
    ns, nq, nm = len(model.segment_names), model.nq, len(model.marker_names)
    fm, fc, fi = (jnp.ones(ns).at[seg].set(x) for x in (f.mass, f.com, f.inertia))
    fj, fk = jnp.ones(nq), jnp.ones(nm)
    for k, name in enumerate(INERTIAL_SEGMENTS):
        joints, markers = _LENGTH[name]
        for j in joints:
            fj = fj.at[model.dof_index(j)].set(f.length[k])
        for p in markers:
            fk = fk.at[model.marker_index(p)].set(f.length[k])
    return eqx.tree_at(
        lambda m: (m.segment_mass, m.segment_com, m.segment_inertia, m.joint_position, m.marker_offset),
        model,
        (
            model.segment_mass * fm,
            model.segment_com * fc[:, None],
            model.segment_inertia * fi[:, None, None],
            model.joint_position * fj[:, None],
            model.marker_offset * fk[:, None],
        ),
    )


class Inputs(NamedTuple):
    """What :func:`release_speed` integrates: forces ``tau (T, nq)`` at the concrete times ``t (T,)`` (s, the
    RK4 stage times ``dt / 2`` apart) and the start state ``q0, qd0 (nq,)`` at ``t[0]``."""

    t: np.ndarray
    tau: jnp.ndarray
    q0: jnp.ndarray
    qd0: jnp.ndarray


def simulation_inputs(model: Model, t, q, t_start: float = -0.15, dt: float = RESIM_DT) -> Inputs:
    """Forces for a re-simulation of the motion ``q (T, nq)`` sampled at ``t (T,)`` (s, 0 = release) from
    ``t_start`` to release: the not-a-knot spline of ``q`` and its derivatives at every RK4 stage time, and
    their inverse dynamics with the ball in the hand (as the pipeline's re-simulation check)."""
    ts = t_start + np.arange(round(-t_start / dt) * 2 + 1) * (dt / 2)
    s = spline_fit(jnp.asarray(t), jnp.asarray(q))
    qs, qds, qdds = (spline_eval(s, ts, d) for d in (0, 1, 2))
    tau = jax.jit(jax.vmap(rnea, in_axes=(None, 0, 0, 0)))(model, qs, qds, qdds)
    return Inputs(ts, tau, qs[0], qds[0])


def hand_speed(model: Model, q, qd):
    """``|J_MP(q) qd|``: the speed of the MP marker (m/s) at one state."""
    mp = model.marker_index("MP")
    return jnp.linalg.norm(jax.jvp(lambda q: marker_positions(model, q)[mp], (q,), (qd,))[1])


def release_speed(
    model: Model, t, tau, q0, qd0, t_start: float = -0.15, t_end: float = 0.0, dt: float = RESIM_DT
):
    """Speed of the hand (MP marker, m/s) at ``t_end`` (release) after RK4 integration of
    ``M qdd = tau(t) + V + g`` from ``(q0, qd0)`` at ``t_start`` (:func:`jaxthrow.resimulate`; ``t`` concrete).
    A scalar, differentiable in ``model``, ``tau``, ``q0`` and ``qd0``."""
    sim = resimulate(model, t, tau, q0, qd0, t_start=t_start, t_end=t_end, dt=dt)
    return hand_speed(model, sim.q[-1], sim.qd[-1])


def perturb_torques(t, tau, dof, amplitude, shift_s, width_s: float = 0.02, centre_s: float = -0.01):
    """``tau (T, nq)`` at ``t (T,)`` with DOF ``dof``'s profile changed in the window
    ``w = exp(-((t - centre_s) / width_s)^2 / 2)``: ``tau_i + w ((1 + amplitude) tau_i(t - shift_s) - tau_i)``.

    ``dof``: an index, or a sequence of indices with ``amplitude``, ``shift_s`` (and ``centre_s``,
    ``width_s``) broadcast to its length. Differentiable in ``amplitude`` and ``shift_s`` (the spline is C2).
    """
    dofs = np.atleast_1d(np.asarray(dof, dtype=int))
    n = len(dofs)
    a, d, c, s = (
        jnp.broadcast_to(jnp.asarray(x, dtype=float), (n,)) for x in (amplitude, shift_s, centre_s, width_s)
    )
    t = jnp.asarray(t, dtype=float)
    tau = jnp.asarray(tau, dtype=float)
    spline = spline_fit(t, tau[:, dofs])
    column = jax.vmap(lambda c, t: spline_eval(Spline(spline.t, c), t), in_axes=(2, 1), out_axes=1)
    shifted = column(spline.c, t[:, None] - d)  # (T, n): column k at t - d_k
    here = column(spline.c, jnp.broadcast_to(t[:, None], (len(t), n)))  # the same, at t known before the run
    w = jnp.exp(-0.5 * ((t[:, None] - c) / s) ** 2)
    return tau.at[:, dofs].add(w * ((1 + a) * shifted - here))


class ReleaseSpeedGradients(NamedTuple):
    """``speed`` (m/s) and its gradients: with respect to the model's arrays (``segment_mass (ns,)``,
    ``segment_com (ns, 3)``, ``segment_inertia (ns, 3, 3)``, ``joint_position (nq, 3)``, ``marker_offset
    (nm, 3)``), the segment :class:`Factors` at 1 (m/s per unit factor), and the torque perturbation of
    each DOF at 0 (``amplitude (nq,)`` m/s per unit relative change, ``shift (nq,)`` m/s per s)."""

    speed: jnp.ndarray
    segment_mass: jnp.ndarray
    segment_com: jnp.ndarray
    segment_inertia: jnp.ndarray
    joint_position: jnp.ndarray
    marker_offset: jnp.ndarray
    factors: Factors
    amplitude: jnp.ndarray
    shift: jnp.ndarray


def _speed_of(model, factors, amplitude, shift, inputs, width_s, centre_s, t_start, dt):
    tau = perturb_torques(inputs.t, inputs.tau, np.arange(model.nq), amplitude, shift, width_s, centre_s)
    return release_speed(scale_model(model, factors), inputs.t, tau, inputs.q0, inputs.qd0, t_start, 0.0, dt)


_ARRAYS = ("segment_mass", "segment_com", "segment_inertia", "joint_position", "marker_offset")


@eqx.filter_jit
def _gradients(model, t: tuple, tau, q0, qd0, width_s, centre_s, t_start: float, dt: float, known):
    inputs = Inputs(np.asarray(t), tau, q0, qd0)
    z = jnp.zeros(model.nq)
    # Only the arrays reported are differentiated (the others are folded where 0 or +-1, as the forward pass's).
    spec = eqx.tree_at(
        lambda m: [getattr(m, n) for n in _ARRAYS],
        jax.tree.map(lambda _: False, model),
        [True] * len(_ARRAYS),
    )
    arrays, rest = eqx.partition(model, spec)
    f = lambda m, *p: _speed_of(eqx.combine(m, rest), *p, inputs, width_s, centre_s, t_start, dt)
    with assume_structure(known):  # the model's structure, known before the trace (the model is traced here)
        return jax.value_and_grad(f, argnums=(0, 1, 2, 3))(arrays, Factors.ones(), z, z)


def release_speed_gradients(
    model: Model, inputs: Inputs, width_s=0.02, centre_s=-0.01, dt: float = RESIM_DT
) -> ReleaseSpeedGradients:
    """Release speed and all its gradients in one reverse pass (see :class:`ReleaseSpeedGradients`), from
    ``inputs.t[0]`` to release; the torque perturbations use the window ``(centre_s, width_s)`` (scalars or
    ``(nq,)``) of :func:`perturb_torques`. One compilation per window."""
    t = tuple(float(x) for x in np.asarray(inputs.t))
    v, (gm, gf, ga, gs) = _gradients(
        model,
        t,
        inputs.tau,
        inputs.q0,
        inputs.qd0,
        jnp.asarray(width_s, float),
        jnp.asarray(centre_s, float),
        t[0],
        float(dt),
        structure(model),
    )
    return ReleaseSpeedGradients(v, *(getattr(gm, n) for n in _ARRAYS), gf, ga, gs)


class FrontEnd(NamedTuple):
    """The front end on the analysis grid ``t (T,)``: ``q, qd, qdd, tau (T, nq)``."""

    t: np.ndarray
    q: jnp.ndarray
    qd: jnp.ndarray
    qdd: jnp.ndarray
    tau: jnp.ndarray


def front_end(
    model: Model, t_markers, markers, cutoff_hz, t, q0, order: int = 2, iterations: int = 30
) -> FrontEnd:
    """``markers (N, n_markers, 3)`` (m) sampled at the uniform times ``t_markers (N,)`` -> zero-lag
    Butterworth at ``cutoff_hz`` -> not-a-knot spline at the grid ``t (T,)`` -> IK from ``q0`` (implicit
    gradients) -> spline ``qd, qdd`` -> RNEA (ball in the hand). Differentiable in ``markers``, ``cutoff_hz``
    and the model."""
    t_markers = np.asarray(t_markers, dtype=float)
    fs = 1.0 / float(t_markers[1] - t_markers[0])
    X = filtfilt(markers, cutoff_hz, fs, order)
    X = spline_eval(spline_fit(jnp.asarray(t_markers), X), jnp.asarray(t))
    q = inverse_kinematics(model, X, q0=q0, iterations=iterations).q
    s = spline_fit(jnp.asarray(t), q)
    qd, qdd = spline_eval(s, jnp.asarray(t), 1), spline_eval(s, jnp.asarray(t), 2)
    tau = jax.vmap(rnea, in_axes=(None, 0, 0, 0))(model, q, qd, qdd)
    return FrontEnd(np.asarray(t), q, qd, qdd, tau)


def trapezoid(t, y):
    """``int y dt`` over ``t (T,)`` for ``y (T, ...)`` by the trapezoidal rule."""
    dt = jnp.diff(jnp.asarray(t)).reshape((-1,) + (1,) * (y.ndim - 1))
    return jnp.sum(0.5 * dt * (y[1:] + y[:-1]), axis=0)


class Outcome(NamedTuple):
    """Inverse-dynamics outcomes of one motion: ``peak_torque (nq,)`` (max ``|tau_i|``, N m or N),
    ``peak_varus``, ``peak_internal`` (N m, max of the elbow varus and shoulder internal-rotation moments),
    ``contribution (nq, nq + 2)`` (the integral of each source's induced acceleration over the window: rad/s or
    m/s at its end) and ``share (nq, nq + 2)`` (each contribution over the sum of their absolute values)."""

    peak_torque: jnp.ndarray
    peak_varus: jnp.ndarray
    peak_internal: jnp.ndarray
    contribution: jnp.ndarray
    share: jnp.ndarray


@jax.custom_jvp
def _solve(M, R):
    """``M^-1 R`` by Cholesky (``M`` symmetric positive definite)."""
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(M), R)


@_solve.defjvp
def _solve_jvp(primals, tangents):
    # d(M^-1 R) = M^-1 (dR - dM X) with the primal's factor: one factorization, the solves in sequence (XLA's
    # CPU runtime can deadlock on independent batched LAPACK calls, as jax's own rules would make here).
    (M, R), (dM, dR) = primals, tangents
    c = jax.scipy.linalg.cho_factor(M)
    X = jax.scipy.linalg.cho_solve(c, R)
    return X, jax.scipy.linalg.cho_solve(c, dR - dM @ X)


def outcome(model: Model, t, q, qd, qdd) -> Outcome:
    """:class:`Outcome` of the motion ``q, qd, qdd (T, nq)`` at ``t (T,)`` (s, the window ends at release;
    the ball in the hand for ``t < 0``). The induced accelerations are the pipeline's: those of
    :func:`jaxthrow.induced_accelerations`, ``M^-1 [diag(tau), V, g]``, or, for a model with a DOF of
    :data:`jaxthrow.pipeline.PRESCRIBED_DOFS` (``elbow_VV``), :func:`jaxthrow.iaa.prescribed_accelerations`."""
    prescribed = tuple(model.dof_index(d) for d in PRESCRIBED_DOFS if d in model.dof_names)

    def frame(t, q, qd, qdd):
        m = release_ball(model, t >= 0.0)
        tau = rnea(m, q, qd, qdd)
        if prescribed:  # as the pipeline's stage 7: their measured motion is a source, not their torque
            ia = prescribed_accelerations(m, q, qd, qdd, tau, None, prescribed, solve=_solve)[0]
        else:
            V, g = bias_terms(m, q, qd)
            ia = _solve(crba(m, q), jnp.concatenate([jnp.diag(tau), V[:, None], g[:, None]], axis=1))
        return tau, clinical_moments(m, q, qd, qdd), ia

    tau, clin, ia = jax.vmap(frame)(jnp.asarray(t), q, qd, qdd)
    c = trapezoid(t, ia)
    return Outcome(
        jnp.max(jnp.abs(tau), axis=0),
        jnp.max(clin[:, 0]),
        jnp.max(clin[:, 1]),
        c,
        c / jnp.sum(jnp.abs(c), axis=1, keepdims=True),
    )


def sample_factors(key, n: int, spread: Sequence[float] = BSIP_SPREAD) -> Factors:
    """``n`` independent uniform factors ``1 + U(-a, a)`` per segment, ``a = spread`` for (mass, CoM,
    inertia); lengths 1. ``spread = (0, 0, 0)`` gives factors of exactly 1."""
    ks = jax.random.split(key, 3)
    u = [
        1.0 + a * jax.random.uniform(k, (n, len(INERTIAL_SEGMENTS)), minval=-1.0, maxval=1.0)
        for k, a in zip(ks, spread)
    ]
    return Factors(*u, jnp.ones((n, len(INERTIAL_SEGMENTS))))


class Uncertainty(NamedTuple):
    """``nominal`` :class:`Outcome` (all factors 1, by the samples' own batched computation, so that a zero
    spread reproduces it bit for bit); ``samples`` (each field with a leading axis of ``n``); ``std`` (the
    samples' standard deviation) and ``linear_std`` (first order: ``sqrt(sum_k (d out / d f_k)^2 a_k^2 / 3)``
    for the uniform factors ``f_k``)."""

    nominal: Outcome
    samples: Outcome
    std: Outcome
    linear_std: Outcome


@eqx.filter_jit
def _samples(model, t, q, qd, qdd, factors):
    return jax.vmap(lambda f: outcome(scale_model(model, f), t, q, qd, qdd))(factors)


@eqx.filter_jit
def _linear_std(model, t, q, qd, qdd, spread):
    J = jax.jacfwd(lambda f: outcome(scale_model(model, f), t, q, qd, qdd))(Factors.ones())  # out + (4,)
    n = len(INERTIAL_SEGMENTS)
    var = Factors(*(jnp.full(n, a**2 / 3) for a in spread), jnp.zeros(n))
    return jax.tree.map(
        lambda F: jnp.sqrt(sum(jnp.sum(j**2 * v, axis=-1) for j, v in zip(F, var))),
        J,
        is_leaf=lambda x: isinstance(x, Factors),
    )


def bsip_uncertainty(
    model: Model, t, q, qd, qdd, key, n: int = 1000, spread: Sequence[float] = BSIP_SPREAD, batch: int = 50
) -> Uncertainty:
    """Monte-Carlo of :func:`outcome` over ``n`` models with uniform BSIP factors (:func:`sample_factors`),
    ``batch`` models vmapped per call (one call in flight at a time), and the first-order estimate of the
    same spread."""
    t = jnp.asarray(t)
    # One execution in flight at a time: two batched factorizations at once can deadlock XLA's CPU runtime.
    ones = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), Factors.ones())
    nominal = jax.tree.map(lambda x: x[0], jax.block_until_ready(_samples(model, t, q, qd, qdd, ones)))
    factors = sample_factors(key, n, spread)
    chunks = []
    for i in range(0, n, batch):  # chunks of one shape (the last padded with ones), one compilation
        k = min(batch, n - i)
        f = Factors(*(jnp.concatenate([x[i : i + k], jnp.ones((batch - k,) + x.shape[1:])]) for x in factors))
        out = jax.block_until_ready(_samples(model, t, q, qd, qdd, f))
        chunks.append(Outcome(*(x[:k] for x in out)))
    samples = jax.tree.map(lambda *x: jnp.concatenate(x), *chunks)
    std = jax.tree.map(lambda x: jnp.std(x, axis=0), samples)
    lin = jax.block_until_ready(_linear_std(model, t, q, qd, qdd, tuple(float(a) for a in spread)))
    return Uncertainty(nominal, samples, std, lin)
