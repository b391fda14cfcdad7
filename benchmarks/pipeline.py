"""Throughput of the whole analysis pipeline, stage by stage, on the bundled real pitches and on synthetic ones,
and of its dynamics stage beside Pinocchio.

Work:

* **real**: the bundled Driveline pitches (``jaxthrow/data/driveline/*.c3d``, 360 Hz, lab markers) replicated to
  ``--real`` (96) trials, analysed with the default ``Config()`` (the driveline mapping, lab markers, subject
  calibration, IK of all frames at once from the calibration's poses);
* **synthetic**: ``--trials`` (100) synthetic pitches (``synthetic_pitch(seed=i)``, markers at 360 Hz with 1 mm
  noise, ``sample_markers(seed=1000 + i)``), ``Config(mapping="virtual", handedness="right", body_mass_kg=88.0,
  method="metadata")``: the seven virtual markers, IK frame after frame (``lax.scan``).

Both: 601 frames per trial on the 2000 Hz grid from -250 to +50 ms. Stages, each timed apart (trials/s, the
median of ``--repeats`` runs, after a first call that compiles):

* ``prepare`` (stages 1-5, per trial, one thread: mapping, gaps, filter, release, resampling, subject model and
  calibration, start poses, plausibility checks);
* ``IK``, ``dynamics`` (RNEA with the ball until release, joint loads, clinical moments, hand speed), ``IAA``
  (induced accelerations, the 15 velocity components and their accelerations), ``re-simulation`` (inverse
  dynamics at every RK4 stage time, RK4 from -150 ms, marker errors): each alone, vmapped over ``--chunk``
  trials as in ``run_prepared``, chunk after chunk on one thread; the model's structure folded and checked
  as in the pipeline;
* ``run_prepared`` (stages 6-8 together, as the pipeline runs them: chunks on one thread per core), and on
  one thread, beside the sum of its stages;
* ``write`` (``trial_dataset`` and ``Results.save`` of one trial's folder, atomically, as ``jaxthrow batch``
  does);
* the whole, steady state: ``prepare + run_prepared + write`` per trial.

The dynamics stage beside Pinocchio (synthetic trials; ``--no-pinocchio`` skips it): one jitted ``jax.vmap(
pipeline._frame, in_axes=(None, 0, 0, 0, 0))`` call per trial, the trial's own model, and a lighter ``rnea``
+ ``induced_accelerations`` per frame, against Pinocchio (the URDF export, a Python loop over frames:
``rnea``, ``crba``, ``nonLinearEffects``, ``computeGeneralizedGravity`` and one Cholesky factorization of
``M`` shared by the 15 right-hand sides ``[diag(tau), V, g]``, SciPy ``cho_solve``). Pinocchio's ``V = -(nle
- g_pin)`` and ``g = -g_pin`` give jaxthrow's seed convention ``M qdd = tau + V + g``; its induced
accelerations are checked against the pipeline's.

    python benchmarks/pipeline.py [--real 96] [--trials 100] [--chunk 8] [--repeats 3] [--quick] [--no-pinocchio]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import median_time

CONFIG = {"mapping": "virtual", "handedness": "right", "body_mass_kg": 88.0, "method": "metadata"}


def make_trials(n):
    from jaxthrow.synthetic import sample_markers, synthetic_pitch

    return [
        sample_markers(synthetic_pitch(seed=i), rate=360.0, noise_mm=1.0, seed=1000 + i) for i in range(n)
    ]


def real_trials(n):
    """The bundled pitches, replicated to ``n`` trials (each a file of its own name, so the results do not clash)."""
    from jaxthrow.io import bundled_trials, read_c3d

    files = [read_c3d(p) for p in bundled_trials()]
    return [
        dataclasses.replace(files[i % len(files)], path=Path(f"{i:03d}_{files[i % len(files)].path.name}"))
        for i in range(n)
    ]


def _stages(config, known):
    """Stages 6-8 apart, each ``filter_jit(filter_vmap(...))`` over trials as ``pipeline._batch``, in the
    pipeline's structure assumption and check collection."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from jaxthrow import _guards
    from jaxthrow import pipeline as pl
    from jaxthrow.dynamics import assume_structure, joint_loads, rnea
    from jaxthrow.iaa import induced_and_component_accelerations
    from jaxthrow.ik import inverse_kinematics
    from jaxthrow.kinematics import marker_positions
    from jaxthrow.models import release_ball
    from jaxthrow.signal import spline_eval, spline_fit
    from jaxthrow.simulate import marker_errors_mm, resimulate

    def ik(model, X, q0, W):
        return inverse_kinematics(model, X, weights=W, q0=q0, iterations=config.iterations).q

    def dynamics(model, t, q, qd, qdd):
        mp = model.marker_index("MP")

        def frame(t, q, qd, qdd):
            m = release_ball(model, t >= 0.0)
            tau = rnea(m, q, qd, qdd)
            loads = joint_loads(m, q, qd, qdd, frame="proximal")
            clinical = pl._clinical(m, q, loads.moment, None, pl.CLINICAL_DOFS[13])
            v = jax.jvp(lambda q: marker_positions(model, q)[mp], (q,), (qd,))[1]
            return tau, loads.moment, loads.force, clinical, jnp.linalg.norm(v)

        return jax.vmap(frame)(t, q, qd, qdd)

    def iaa(model, t, q, qd, tau):
        return jax.vmap(lambda t, *a: induced_and_component_accelerations(release_ball(model, t >= 0.0), *a))(
            t, q, qd, tau
        )

    def resim(model, t, q):
        s = spline_fit(t, q)
        start = config.resimulation_start_s
        ts = start + np.arange(round(-start / pl.RESIM_DT) * 2 + 1) * (pl.RESIM_DT / 2)
        qs, qds, qdds = (spline_eval(s, ts, d) for d in (0, 1, 2))
        tau_s = jax.vmap(lambda *a: rnea(model, *a))(qs, qds, qdds)
        sim = resimulate(model, ts, tau_s, qs[0], qds[0], t_start=start, t_end=0.0, dt=pl.RESIM_DT)
        zero = int(np.argmin(np.abs(np.asarray(pl.grid_times(config)))))
        return marker_errors_mm(model, sim.q[-1], q[zero])

    def batched(fn):
        def one(model, *a):
            with _guards.collect() as flags, assume_structure(known, models=(model, release_ball(model))):
                out = fn(model, *a)
                return out, flags()

        return eqx.filter_jit(eqx.filter_vmap(one))

    return {
        "IK": batched(ik),
        "dynamics": batched(dynamics),
        "IAA": batched(iaa),
        "re-simulation": batched(resim),
    }


def bench(trials, config, chunk, repeats, label):
    """Every stage of ``trials`` (module docstring): ``(rows, prepared, analyses)``; rows ``(stage, trials/s,
    first call s)``."""
    import jax
    import jax.numpy as jnp

    from jaxthrow import batch, checks
    from jaxthrow.dynamics import common_structure
    from jaxthrow.models import release_ball
    from jaxthrow.pipeline import prepare, run_prepared
    from jaxthrow.results import Results, trial_dataset

    n, rows = len(trials), []
    t = time.perf_counter()
    checks.check_prepared(prepare(trials[0], config), config)
    first = time.perf_counter() - t
    prepared = []

    def prep():
        prepared[:] = [checks.check_prepared(prepare(tr, config), config) for tr in trials]

    dt = median_time(prep, repeats)
    rows.append(("prepare", n / dt, first))
    parts = [prepared[i : i + chunk] for i in range(0, n, chunk)]
    parts = [p + [p[0]] * (chunk - len(p)) for p in parts]  # the last chunk padded, as run_prepared does
    known = common_structure([m for p in prepared for m in (p.model, release_ball(p.model))])
    t = time.perf_counter()
    analyses = run_prepared(prepared, config, chunk)
    run_first = time.perf_counter() - t

    def stack(x):
        return jnp.asarray(np.stack(x))

    def model_of(part):
        return jax.tree.map(lambda *x: jnp.stack(x), *[p.model for p in part])

    by = {id(p): a for p, a in zip(prepared, analyses)}
    args = {
        "IK": [
            (
                model_of(p),
                stack([q.markers for q in p]),
                stack([q.q0 for q in p]),
                stack([q.weights for q in p]),
            )
            for p in parts
        ],
        "dynamics": [
            (model_of(p), *(stack([getattr(by[id(q)], k) for q in p]) for k in ("t", "q", "qd", "qdd")))
            for p in parts
        ],
        "IAA": [
            (model_of(p), *(stack([getattr(by[id(q)], k) for q in p]) for k in ("t", "q", "qd", "tau")))
            for p in parts
        ],
        "re-simulation": [
            (model_of(p), *(stack([getattr(by[id(q)], k) for q in p]) for k in ("t", "q"))) for p in parts
        ],
    }
    total = 0.0
    for name, fn in _stages(config, known).items():
        t = time.perf_counter()
        jax.block_until_ready(fn(*args[name][0]))
        first = time.perf_counter() - t
        dt = median_time(
            lambda fn=fn, name=name: [jax.block_until_ready(fn(*a)) for a in args[name]], repeats
        )
        total += dt
        rows.append((name, n / dt, first))
    rows.append(("stages 6-8 apart, summed (one thread)", n / total, None))
    dt1 = median_time(lambda: run_prepared(prepared, config, chunk, threads=1, first_alone=False), repeats)
    rows.append(("run_prepared, one thread", n / dt1, run_first))
    dt_run = median_time(lambda: run_prepared(prepared, config, chunk, first_alone=False), repeats)
    threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    rows.append((f"run_prepared, {threads} threads (stages 6-8)", n / dt_run, None))
    out = Path(tempfile.mkdtemp(prefix="jaxthrow-bench-"))
    try:

        def write():
            for k, (p, a) in enumerate(zip(prepared, analyses)):
                ds = trial_dataset(p, a, config, f"trial_{k}")
                batch.save_trial(Results([ds], config), out / f"trial_{k}")

        t = time.perf_counter()
        write()
        first = time.perf_counter() - t
        dt_write = median_time(write, repeats)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    rows.append(("write (trial_dataset + Results.save)", n / dt_write, first))
    prep_dt = n / rows[0][1]
    rows.append(("whole, steady state (prepare + run + write)", n / (prep_dt + dt_run + dt_write), None))
    return rows, prepared, analyses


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


def report(label, rows, n, chunk, repeats):
    print(f"{label}: {n} trials, chunk {chunk}, median of {repeats}")
    print(f"{'stage':<48}{'trials/s':>10}{'ms/trial':>10}{'first call s':>14}")
    for name, rate, first in rows:
        f = "" if first is None else f"{first:.2f}"
        print(f"{name:<48}{rate:>10.2f}{1e3 / rate:>10.1f}{f:>14}")
    print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--real", type=int, default=96, help="bundled real pitches, replicated to this many trials"
    )
    ap.add_argument("--trials", type=int, default=100, help="synthetic trials")
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-pinocchio", action="store_true", help="skip the dynamics stage beside Pinocchio")
    ap.add_argument("--quick", action="store_true", help="6 real and 4 synthetic trials, chunk 2, 1 repeat")
    args = ap.parse_args(argv)
    if args.quick:
        args.real, args.trials, args.chunk, args.repeats = 6, 4, 2, 1

    import jax

    from jaxthrow.config import Config

    threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(
        f"float64, jax {jax.__version__}, {threads} cores; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}; "
        f"601 frames per trial (2000 Hz, -250 .. +50 ms)\n"
    )
    if args.real:
        rows, _, _ = bench(real_trials(args.real), Config(), args.chunk, args.repeats, "real")
        report(
            "bundled real pitches (default configuration: lab markers, calibration)",
            rows,
            args.real,
            args.chunk,
            args.repeats,
        )
    if args.trials:
        config = Config(**CONFIG)
        rows, prepared, analyses = bench(
            make_trials(args.trials), config, args.chunk, args.repeats, "synthetic"
        )
        report(
            "synthetic pitches (virtual markers, IK frame after frame)",
            rows,
            args.trials,
            args.chunk,
            args.repeats,
        )
        if not args.no_pinocchio:
            dyn, frames, _ = bench_dynamics(prepared, analyses, args.repeats)
            pin_fps, pin_err = bench_pinocchio(
                prepared, analyses, args.repeats, [a.induced_acceleration for a in analyses]
            )
            T = frames // args.trials
            print(f"dynamics stage, {frames:,} frames (one call per trial, {T} frames each)")
            print(
                f"{'work':<44}{'frames/s':>12}{'compile s':>11}   ratio to Pinocchio (ID + IAA, Python loop)"
            )
            for name, (fps, tc) in dyn.items():
                print(f"{'jaxthrow ' + name:<44}{fps:>12,.0f}{tc:>11.2f}   {fps / pin_fps:6.2f}x")
            print(f"{'Pinocchio ID + IAA (Python loop)':<44}{pin_fps:>12,.0f}")
            print(
                f"  Pinocchio's induced accelerations vs jaxthrow's: max |diff| / (1 + max |ia|) = {pin_err:.1e}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
