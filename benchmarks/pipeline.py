"""Throughput of the whole analysis pipeline on synthetic trials, and of its dynamics stage beside Pinocchio.

Work: ``--trials`` (100) synthetic pitches (``synthetic_pitch(seed=i)``, markers at 360 Hz with 1 mm noise,
``sample_markers(seed=1000 + i)``), analysed with ``Config(mapping="virtual", handedness="right",
body_mass_kg=88.0, method="metadata")``: 601 frames per trial on the 2000 Hz grid from -250 to +50 ms.

* ``prepare`` (stages 1-5, per trial: mapping, residual-analysis filter, release, spline resampling, subject
  model, start pose): trials/s over all trials; the first call (which compiles the filter and spline) apart.
* ``run_prepared`` (stages 6-8, ``--chunk`` trials vmapped per call: IK, derivatives, inverse dynamics,
  induced accelerations, velocity decomposition, integrals, RK4 re-simulation): trials/s over all trials;
  the first call of a chunk (compile + run) apart from a later call of the same chunk.
* The dynamics stage alone on the same frames (one jitted ``jax.vmap(pipeline._frame, in_axes=(None, 0, 0,
  0, 0))`` call per trial, the trial's own model; and a lighter ``rnea`` + ``induced_accelerations`` per
  frame) beside Pinocchio (the URDF export, a Python loop over frames: ``rnea``, ``crba``,
  ``nonLinearEffects``, ``computeGeneralizedGravity`` and one Cholesky factorization of ``M`` shared by the
  15 right-hand sides ``[diag(tau), V, g]``, SciPy ``cho_solve``; the ball in the hand before release, as in
  the pipeline). Pinocchio's ``V = -(nle - g_pin)`` and ``g = -g_pin`` give jaxthrow's seed convention
  ``M qdd = tau + V + g``; its induced accelerations are checked against the pipeline's.

Times are medians of ``--repeats`` runs; ratios are jaxthrow / Pinocchio (higher is better for jaxthrow).

    python benchmarks/pipeline.py [--trials 100] [--chunk 8] [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from timing import median_time

CONFIG = {"mapping": "virtual", "handedness": "right", "body_mass_kg": 88.0, "method": "metadata"}




def make_trials(n):
    from jaxthrow.synthetic import sample_markers, synthetic_pitch

    return [
        sample_markers(synthetic_pitch(seed=i), rate=360.0, noise_mm=1.0, seed=1000 + i) for i in range(n)
    ]


def bench_pipeline(trials, config, chunk, repeats):
    from jaxthrow.pipeline import prepare, run_prepared

    out = {}
    t = time.perf_counter()
    prepare(trials[0], config)
    out["prepare_first_s"] = time.perf_counter() - t
    prepared = []

    def prep():
        prepared[:] = [prepare(tr, config) for tr in trials]

    out["prepare_s"] = median_time(prep, repeats)
    first = prepared[: min(chunk, len(prepared))]
    t = time.perf_counter()
    run_prepared(first, config, chunk)
    out["run_first_s"] = time.perf_counter() - t
    out["run_chunk_s"] = median_time(lambda: run_prepared(first, config, chunk), repeats)
    analyses = []

    def run():
        analyses[:] = run_prepared(prepared, config, chunk)

    out["run_s"] = median_time(run, repeats)
    return out, prepared, analyses


def bench_dynamics(prepared, analyses, repeats):
    """The dynamics stage of every frame of every trial: ``_frame`` (all of stage 7) and ID + IAA only."""
    import jax

    import jaxthrow as jt
    from jaxthrow.models import release_ball
    from jaxthrow.pipeline import _frame

    def id_iaa(model, t, q, qd, qdd):
        m = release_ball(model, t >= 0.0)
        tau = jt.rnea(m, q, qd, qdd)
        return tau, jt.induced_accelerations(m, q, qd, tau)

    args = [(p.model, a.t, a.q, a.qd, a.qdd) for p, a in zip(prepared, analyses)]
    frames = sum(a.t.shape[0] for a in analyses)
    # As in run_prepared: the model an argument (traced), its structure assumed (both sides of release).
    known = jt.dynamics.common_structure([m for p in prepared for m in (p.model, release_ball(p.model))])
    out = {}
    for name, f in (("stage 7 (_frame)", _frame), ("ID + IAA", id_iaa)):

        def assuming(*a, f=f):
            with jt.dynamics.assume_structure(known):
                return jax.vmap(f, in_axes=(None, 0, 0, 0, 0))(*a)

        fn = jax.jit(assuming)
        t = time.perf_counter()
        compiled = fn.lower(*args[0]).compile()
        tc = time.perf_counter() - t

        def loop(compiled=compiled):
            jax.block_until_ready([compiled(*a) for a in args])

        dt = median_time(loop, repeats)
        out[name] = (frames / dt, tc)
    ia = [np.asarray(compiled(*a)[1]) for a in args]
    return out, frames, ia


def bench_pinocchio(prepared, analyses, repeats, ia_ref):
    import pinocchio as pin
    from scipy.linalg import cho_factor, cho_solve

    import jaxthrow as jt
    from jaxthrow.models import release_ball

    work = []
    for p, a in zip(prepared, analyses):
        pms = []
        for released in (False, True):
            m = release_ball(p.model, released)
            pm = pin.buildModelFromXML(jt.to_urdf(m))
            pm.gravity.linear = np.asarray(m.gravity)
            assert [pm.names[i] for i in range(1, pm.njoints)] == list(m.dof_names)
            pms.append((pm, pm.createData()))
        work.append((pms, np.asarray(a.t), np.asarray(a.q), np.asarray(a.qd), np.asarray(a.qdd)))
    frames = sum(len(w[1]) for w in work)
    nq = work[0][2].shape[1]
    results = []

    def loop():
        results.clear()
        for pms, t, Q, Qd, Qdd in work:
            ia = np.empty((len(t), nq, nq + 2))
            for k in range(len(t)):
                pm, pd = pms[int(t[k] >= 0.0)]
                q, qd = Q[k], Qd[k]
                tau = pin.rnea(pm, pd, q, qd, Qdd[k])
                M = pin.crba(pm, pd, q)  # upper triangle; cho_factor reads only that
                gp = pin.computeGeneralizedGravity(pm, pd, q)
                V = gp - pin.nonLinearEffects(pm, pd, q, qd)
                rhs = np.column_stack([np.diag(tau), V, -gp])
                ia[k] = cho_solve(cho_factor(M), rhs)
            results.append(ia)

    dt = median_time(loop, repeats)
    err = max(float(np.abs(x - y).max() / (1.0 + np.abs(y).max())) for x, y in zip(results, ia_ref))
    return frames / dt, err


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="4 trials, chunk 2, 1 repeat")
    args = ap.parse_args(argv)
    if args.quick:
        args.trials, args.chunk, args.repeats = 4, 2, 1

    import jax

    from jaxthrow.config import Config

    config = Config(**CONFIG)
    trials = make_trials(args.trials)
    pipe, prepared, analyses = bench_pipeline(trials, config, args.chunk, args.repeats)
    dyn, frames, _ = bench_dynamics(prepared, analyses, args.repeats)
    pin_fps, pin_err = bench_pinocchio(
        prepared, analyses, args.repeats, [a.induced_acceleration for a in analyses]
    )

    n, c = args.trials, min(args.chunk, args.trials)
    T = frames // n
    print(f"pipeline, {n} synthetic trials (360 Hz, 1 mm noise) -> {T} frames each at {config.rate_hz:g} Hz, "
          f"chunk {c}, float64, jax {jax.__version__}, {os.cpu_count()} cores; median of {args.repeats}")  # fmt: skip
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}\n")
    print(f"{'stage':<44}{'trials/s':>10}{'s/trial':>10}{'first call s':>14}{'later call s':>14}")
    print(f"{'prepare (stages 1-5, NumPy + jitted filter)':<44}{n / pipe['prepare_s']:>10.2f}"
          f"{pipe['prepare_s'] / n:>10.3f}{pipe['prepare_first_s']:>14.2f}{pipe['prepare_s'] / n:>14.3f}")  # fmt: skip
    print(f"{f'run_prepared (stages 6-8, chunks of {c})':<44}{n / pipe['run_s']:>10.2f}{pipe['run_s'] / n:>10.3f}"
          f"{pipe['run_first_s']:>14.2f}{pipe['run_chunk_s']:>14.2f}")  # fmt: skip
    total = pipe["prepare_s"] + pipe["run_s"]
    print(f"{'whole pipeline (after compilation)':<44}{n / total:>10.2f}{total / n:>10.3f}")
    print(f"  run_prepared compile ~ {pipe['run_first_s'] - pipe['run_chunk_s']:.1f} s (first call of a chunk "
          f"minus a later one); prepare's first call {pipe['prepare_first_s']:.2f} s vs "
          f"{pipe['prepare_s'] / n:.3f} s later\n")  # fmt: skip
    print(f"dynamics stage, {frames:,} frames (one call per trial, {T} frames each)")
    print(f"{'work':<44}{'frames/s':>12}{'compile s':>11}   ratio to Pinocchio (ID + IAA, Python loop)")
    for name, (fps, tc) in dyn.items():
        print(f"{'jaxthrow ' + name:<44}{fps:>12,.0f}{tc:>11.2f}   {fps / pin_fps:6.2f}x")
    print(f"{'Pinocchio ID + IAA (Python loop)':<44}{pin_fps:>12,.0f}")
    print(f"  Pinocchio's induced accelerations vs jaxthrow's: max |diff| / (1 + max |ia|) = {pin_err:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
