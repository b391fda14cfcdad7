"""Throughput of the subject calibration and of IK to lab markers, batched over trials.

Work: ``--trials`` (8) synthetic throwers (:func:`jaxthrow.synthetic.lab_model`: Driveline-named lab markers,
an elbow unlike the model's), markers with 1 mm noise on the 601-frame analysis grid (-250..+50 ms at
2000 Hz), the 13 lab markers fitted. Calibration: :func:`jaxthrow.calibration.calibrate` on 60 frames per
trial, ``jax.vmap``-ed over the trials in one compiled call; IK: :func:`jaxthrow.inverse_kinematics` with
every frame's own start (``q0 (T, nq)``), vmapped over the trials. Frames/s counts the grid frames (601 per
trial) over calibration + IK; compile time apart; median of ``--repeats`` runs. The fitted model has the
pipeline's three-DOF elbow (``elbow_VV`` and its priors; ``--elbow-dofs 2``: the 13-DOF model's), the
markers come from the 13-DOF truth.

    python benchmarks/calibration.py [--trials 8] [--repeats 5] [--elbow-dofs 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import median_time


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--elbow-dofs",
        type=int,
        choices=(2, 3),
        default=3,
        help="the fitted model's elbow: 3 (elbow_VV, as the pipeline fits lab markers) or 2 (the 13-DOF model)",
    )
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    import jaxthrow as jt
    from jaxthrow import synthetic
    from jaxthrow.analysis import calibration
    from jaxthrow.throwing.models import HIRASHIMA_MARKERS

    truth = synthetic.lab_model()
    varus = args.elbow_dofs == 3
    model = synthetic.lab_model(jt.models.hirashima2008(carrying_angle=np.deg2rad(12.0), elbow_varus=varus))
    vv = model.dof_index(jt.models.ELBOW_VARUS) if varus else None
    t = np.arange(-500, 101) / 2000.0
    X, Q = [], []
    for i in range(args.trials):
        traj = synthetic.trajectory(seed=i)
        q = np.asarray(synthetic.evaluate(traj, t)[0])
        x = np.asarray(synthetic._markers(truth, jnp.asarray(q)))
        X.append(x + np.random.default_rng(100 + i).normal(0.0, 1e-3, x.shape))
        Q.append(np.insert(q, vv, 0.0, axis=1) + np.deg2rad(2.0) if varus else q + np.deg2rad(2.0))
    X, Q = np.stack(X), np.stack(Q)
    W = np.array([0.0 if n in HIRASHIMA_MARKERS else 1.0 for n in model.marker_names])
    idx = np.linspace(0, len(t) - 1, 60).round().astype(int)
    # the pipeline's defaults: a weight-1 marker 10 mm, elbow_VV 5 deg, the pronation axis 2 deg
    held, cw = np.full(model.nq, np.inf), np.zeros(model.nq)
    if varus:
        held[vv], cw[vv] = np.deg2rad(5.0), (1e-2 / np.deg2rad(5.0)) ** 2
    sd = np.full((len(W), 3), 1e-2)
    prior = calibration.Prior(1e-2, 1e-2, np.deg2rad(10.0), sd, np.deg2rad(2.0), held)
    models = jax.tree.map(lambda *m: jnp.stack(m), *[model] * args.trials)

    cal = jax.jit(jax.vmap(lambda m, x, q: calibration.calibrate(m, x, W, q, prior)))
    ik = jax.jit(
        jax.vmap(lambda m, x, q: jt.inverse_kinematics(m, x, weights=W, q0=q, coordinate_weights=cw))
    )
    t0 = time.perf_counter()
    c = jax.block_until_ready(cal(models, X[:, idx], Q[:, idx]))
    r = jax.block_until_ready(ik(c.model, X, Q))
    compile_s = time.perf_counter() - t0

    t_cal = median_time(lambda: jax.block_until_ready(cal(models, X[:, idx], Q[:, idx])), args.repeats)
    t_ik = median_time(lambda: jax.block_until_ready(ik(c.model, X, Q)), args.repeats)
    frames = args.trials * len(t)
    print(
        f"{args.trials} trials x {len(t)} frames, 13 lab markers, {model.nq} DOFs; compile + first run "
        f"{compile_s:.1f} s"
    )
    print(
        f"calibration (60 frames each, {float(np.mean(c.iterations)):.0f} steps): {t_cal:.3f} s, "
        f"{t_cal / args.trials:.3f} s per trial"
    )
    print(
        f"IK ({float(np.mean(r.iterations)):.1f} steps per frame, {float(np.mean(r.converged)):.3f} converged): "
        f"{t_ik:.3f} s, {frames / t_ik:,.0f} frames/s"
    )
    print(f"calibration + IK: {frames / (t_cal + t_ik):,.0f} frames/s")


if __name__ == "__main__":
    main()
