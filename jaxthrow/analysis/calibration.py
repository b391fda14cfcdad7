"""Subject calibration by gradient: a thrower's segment lengths, shoulder centre and marker offsets, fitted
together with the poses of many frames.

Unknowns of the 13-DOF model: ``theta = (s, l_u, l_f, c, a, o)`` — the shoulder joint centre ``s (3,)`` in the
trunk frame, the upper arm ``l_u`` (shoulder -> elbow centre) and forearm ``l_f`` (elbow -> wrist centre)
lengths, the elbow's anatomy ``c, a``: its carrying angle (:func:`jaxthrow.models.hirashima2008`) and the
tilts of the flexion axis (toward the humerus, 1) and of the pronation axis (2) in their bodies, and every
marker's offset ``o_m (3,)``
in its body — and the poses ``q_k`` of ``K`` frames. A hinge normal to the humerus and a pronation axis along
the forearm, which real arms do not have, would make the fit twist the humerus to follow the forearm: on the
bundled pitches that inflated the shoulder's internal-rotation speed by 10-30 %; the axes alone were not enough,
and the pipeline's model also has the elbow's varus (docs/architecture.md, *The elbow's third freedom*). The cost

    C = sum_k sum_m w_m |x_m(q_k; theta) - X_km|^2 / sigma_x^2                    (the markers)
        + |s - s0|^2 / sigma_l^2 + sum_(l_u, l_f) (l - l0)^2 / sigma_l^2         (near the measured lengths)
        + |(c, a_f) - (c0, a_f0)|^2 / sigma_c^2 + |a_p - a_p0|^2 / sigma_p^2     (near the guessed anatomy)
        + sum_m |o_m - o_m0|^2 / sigma_o^2                                         (near the guessed offsets)
        + sum_k sum_j q_kj^2 / sigma_j^2                     (a DOF held near 0, optional: the elbow's varus)

is minimised by Levenberg-Marquardt over everything at once. Its normal equations are reduced to ``theta`` by
the Schur complement of the per-frame blocks: with ``A_k = J_qk^T J_qk`` (nq x nq), ``B_k = J_qk^T J_theta,k``
and ``C = sum_k J_theta,k^T J_theta,k`` + the prior,

    (C - sum_k B_k^T A_k^-1 B_k) d_theta = -g_theta + sum_k B_k^T A_k^-1 g_k,   d_q_k = -A_k^-1 (g_k + B_k d_theta),

so a step costs ``K`` solves of nq x nq and one of the size of ``theta``. The priors fix what the markers leave
free: a marker set rigid with the trunk does not say where the trunk frame's origin is (the offsets and ``s``
can move together), so those directions stay at their guesses.

Everything is a pure function of arrays: :func:`calibrate` is jitted once and ``jax.vmap``-s over trials
(stack the models, markers and starts).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd.kinematics import marker_positions, world_poses
from ..rbd.model import Model
from ..throwing.models import rot_x

ITERATIONS = 100  # Levenberg-Marquardt steps at most
RTOL = 1e-7  # converged when a step lowers the cost by less than this fraction
_JOINTS = ("shoulder_FE", "elbow_EF", "wrist_FE", "elbow_PS")  # s; l_u, l_f: -y of the elbow, wrist; c
N_SUBJECT = 9  # the entries of theta before the marker offsets


class Prior(NamedTuple):
    """Standard deviations of :func:`calibrate`'s cost: ``marker`` (m) the expected misfit of a marker of weight
    1 (noise and skin motion), ``length`` (m) of the shoulder centre and the two arm lengths about their
    measured values, ``angle`` (rad) of the carrying angle and the flexion axis's tilt about their guesses,
    ``offset (nm, 3)`` (m) of each coordinate of each marker's offset about its guess, ``pronation`` (rad) of
    the pronation axis's two tilts from the forearm's long axis (``None``: ``angle``), ``coordinate (nq,)`` (rad or
    m) of each frame's DOFs about 0 (``inf``: free; ``None``: all free)."""

    marker: float
    length: float
    angle: float
    offset: jnp.ndarray
    pronation: float | None = None
    coordinate: jnp.ndarray | None = None


class Calibration(NamedTuple):
    """A calibrated subject: ``model`` (the input model with the calibrated placements and offsets), the poses
    ``q (K, nq)`` of the calibration frames, ``shoulder_position (3,)``, ``upper_arm_length``,
    ``forearm_length`` (m), ``marker_offset (nm, 3)`` (m, body frames), ``rms_mm (nm,)`` each marker's RMS
    residual over the frames, the final ``cost``, the ``iterations`` taken and whether it ``converged``."""

    model: Model
    q: jnp.ndarray
    shoulder_position: jnp.ndarray
    upper_arm_length: jnp.ndarray
    forearm_length: jnp.ndarray
    carrying_angle: jnp.ndarray
    marker_offset: jnp.ndarray
    rms_mm: jnp.ndarray
    cost: jnp.ndarray
    iterations: jnp.ndarray
    converged: jnp.ndarray


def parameters(model: Model) -> jnp.ndarray:
    """``theta`` of ``model`` as one vector: ``[s (3), l_u, l_f, c, a_f, a_p (2), o (nm * 3)]``, with the
    flexion axis ``~ (0, a_f, 1)`` and the pronation axis ``~ (a_p0, 1, a_p1)`` (normalized). The flexion axis
    does not turn about the humerus: that turn, with the markers' offsets turned alike, would fit the markers
    as well and only move the zero of ``shoulder_IE``, which is the flexion axis's (normal to the humerus)."""
    sh, el, wr, ps = (model.dof_index(n) for n in _JOINTS)
    p, R, a = model.joint_position, model.joint_rotation[ps], model.joint_axis
    c = jnp.arctan2(R[1, 2], R[1, 1])  # Rx(-c)
    af, ap = a[el, 1:2] / a[el, 2], jnp.stack([a[ps, 0], a[ps, 2]]) / a[ps, 1]
    return jnp.concatenate([p[sh], -p[el, 1:2], -p[wr, 1:2], c[None], af, ap, model.marker_offset.ravel()])


def with_parameters(model: Model, theta) -> Model:
    """``model`` with the shoulder centre, arm lengths and marker offsets of ``theta`` (:func:`parameters`)."""
    sh, el, wr, ps = (model.dof_index(n) for n in _JOINTS)
    p = model.joint_position.at[sh].set(theta[:3]).at[el, 1].set(-theta[3]).at[wr, 1].set(-theta[4])
    R = model.joint_rotation.at[ps].set(rot_x(-theta[5]))
    af = jnp.stack([0.0, theta[6], 1.0])
    ap = jnp.stack([theta[7], 1.0, theta[8]])
    a = model.joint_axis.at[el].set(af / jnp.linalg.norm(af)).at[ps].set(ap / jnp.linalg.norm(ap))
    offsets = theta[N_SUBJECT:].reshape(-1, 3)
    return eqx.tree_at(
        lambda m: (m.joint_position, m.joint_rotation, m.joint_axis, m.marker_offset),
        model,
        (p, R, a, offsets),
    )


def estimate_offsets(model: Model, X, q, frame_weight=None) -> jnp.ndarray:
    """Each marker's offset in its body ``(nm, 3)`` from markers ``X (K, nm, 3)`` and poses ``q (K, nq)``: the
    weighted mean over frames (``frame_weight (K,)``, default 1) of ``R_b^T (X_m - p_b)``."""
    R, p = jax.vmap(lambda qk: world_poses(model, qk))(jnp.asarray(q))
    b = np.asarray(model.marker_body)
    local = jnp.einsum("kmji,kmj->kmi", R[:, b], jnp.asarray(X) - p[:, b])
    w = jnp.ones(len(q)) if frame_weight is None else jnp.asarray(frame_weight)
    return jnp.einsum("k,kmi->mi", w, local) / jnp.sum(w)


@eqx.filter_jit
def calibrate(model: Model, X, W, q_init, prior: Prior, iterations: int = ITERATIONS) -> Calibration:
    """Fit ``theta`` (module docstring) and the poses of ``K`` frames of markers ``X (K, nm, 3)`` (m, order of
    ``model.marker_names``), weights ``W (nm,)`` (0: not fitted), from the poses ``q_init (K, nq)`` and the
    guesses in ``model`` (``theta0 = parameters(model)``), under ``prior``."""
    theta0 = parameters(model)
    # theta: 5 lengths (s, l_u, l_f), 4 angles (c, a_f; a_p), then the offsets
    ps = prior.angle if prior.pronation is None else prior.pronation
    sd = jnp.concatenate(
        [jnp.full(5, prior.length), jnp.full(2, prior.angle), jnp.full(2, ps), jnp.ravel(prior.offset)]
    )
    sw = jnp.repeat(jnp.sqrt(jnp.asarray(W)) / prior.marker, 3)
    held = None if prior.coordinate is None else 1.0 / jnp.asarray(prior.coordinate)

    def residual(q, theta, x):
        r = sw * (marker_positions(with_parameters(model, theta), q) - x).ravel()
        return r if held is None else jnp.concatenate([r, held * q])

    def cost(q, theta):
        r = jax.vmap(residual, in_axes=(0, None, 0))(q, theta, X)
        return jnp.sum(r**2) + jnp.sum(((theta - theta0) / sd) ** 2)

    def normal(q, theta, x):
        r = residual(q, theta, x)
        Jq, Jt = jax.jacfwd(residual, argnums=(0, 1))(q, theta, x)
        return Jq.T @ Jq, Jq.T @ Jt, Jt.T @ Jt, Jq.T @ r, Jt.T @ r

    def step(s):
        q, theta, lam, c, k, _ = s
        A, B, C, g, gt = jax.vmap(normal, in_axes=(0, None, 0))(q, theta, X)
        C = jnp.sum(C, 0) + jnp.diag(1.0 / sd**2)
        gt = jnp.sum(gt, 0) + (theta - theta0) / sd**2
        nq = q.shape[1]
        A = A + lam * (A * jnp.eye(nq)) + 1e-9 * jnp.eye(nq)
        C = C + lam * (C * jnp.eye(C.shape[0]))
        AiB = jnp.linalg.solve(A, B)
        Aig = jnp.linalg.solve(A, g[..., None])[..., 0]
        S = C - jnp.einsum("kip,kiq->pq", B, AiB)
        dt = jnp.linalg.solve(S, -gt + jnp.einsum("kip,ki->p", B, Aig))
        dq = -(Aig + AiB @ dt)
        cn = cost(q + dq, theta + dt)
        ok = cn < c
        done = (ok & (c - cn < RTOL * c)) | (lam > 1e8)
        return (
            jnp.where(ok, q + dq, q),
            jnp.where(ok, theta + dt, theta),
            jnp.where(ok, lam / 3.0, lam * 4.0),
            jnp.where(ok, cn, c),
            k + 1,
            done,
        )

    q = jnp.asarray(q_init)
    s = (q, theta0, jnp.asarray(1e-3), cost(q, theta0), jnp.asarray(0), jnp.asarray(False))
    q, theta, _, c, k, done = jax.lax.while_loop(lambda s: (s[4] < iterations) & ~s[5], step, s)
    fitted = with_parameters(model, theta)
    e = jax.vmap(lambda qk, x: marker_positions(fitted, qk) - x)(q, X)
    rms = 1e3 * jnp.sqrt(jnp.mean(jnp.sum(e**2, -1), 0))
    offsets = theta[N_SUBJECT:].reshape(-1, 3)
    return Calibration(fitted, q, theta[:3], theta[3], theta[4], theta[5], offsets, rms, c, k, done)
