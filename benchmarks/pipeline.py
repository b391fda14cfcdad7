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
* ``run_prepared`` (stages 6-8 together, as the pipeline runs them: one chunk at a time), beside the sum of its
  stages;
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

* ``--cluster``: instead, batches on Dask (:mod:`jaxthrow.cluster`, issue 16) beside the in-process path, all
  on the bundled pitches copied to ``--cluster-trials`` (24) files with a metadata table, read, analysed and
  written as ``jaxthrow batch`` does (the trials' folders, not the end-of-batch summary and combined results):
  in this process one chunk at a time (``batch.run_step``); the steps of the thread pool that ``run_prepared``
  had before (stages 6-8 of ``chunk`` x 2 trials, prepared one after another, on 2 threads, and the same on 1);
  a local cluster of 1 and of 2 worker processes (one thread each), once its workers have read the programs. The
  paths run in turn, ``--repeats`` times, so that the machine's other load falls on each alike: trials/s (median),
  the ratio to the in-process path and CPU seconds per trial (this process and the workers). Then the per-task
  overhead (a no-op task's round trip, 200 no-op tasks at once, and a batch task's wall time on the client less
  its own), the bytes per trial in and out, and each worker's compilation (its first task's time less a warm
  task's) without a persistent cache, with a shared one that starts empty (the first task alone fills it), and
  with it filled.

    python benchmarks/pipeline.py [--real 96] [--trials 100] [--chunk 8] [--repeats 3] [--quick] [--no-pinocchio]
    python benchmarks/pipeline.py --cluster [--cluster-trials 24] [--chunk 4] [--repeats 3]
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
    from jaxthrow.throwing.synthetic import sample_markers, synthetic_pitch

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

    from jaxthrow.analysis import pipeline as pl
    from jaxthrow.analysis.iaa import induced_and_component_accelerations
    from jaxthrow.analysis.ik import inverse_kinematics
    from jaxthrow.analysis.signal import spline_eval, spline_fit
    from jaxthrow.analysis.simulate import marker_errors_mm, resimulate
    from jaxthrow.rbd import _guards
    from jaxthrow.rbd.dynamics import assume_structure, joint_loads, rnea
    from jaxthrow.rbd.kinematics import marker_positions
    from jaxthrow.throwing.models import release_ball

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

    from jaxthrow import batch
    from jaxthrow.analysis import checks
    from jaxthrow.analysis.pipeline import prepare, run_prepared
    from jaxthrow.analysis.results import Results, trial_dataset
    from jaxthrow.rbd.dynamics import common_structure
    from jaxthrow.throwing.models import release_ball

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
    dt_run = median_time(lambda: run_prepared(prepared, config, chunk), repeats)
    rows.append(("run_prepared (stages 6-8, one chunk at a time)", n / dt_run, run_first))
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
    from jaxthrow.analysis.pipeline import _frame
    from jaxthrow.throwing.models import release_ball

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
    from jaxthrow.throwing.models import release_ball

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


def cluster_inputs(n):
    """The bundled pitches copied to ``n`` files of their own names in a temporary folder, with a metadata table
    (the OBP layout) that gives each its pitch's bundled row under a name of its own: ``(root, files, table)``."""
    import csv

    from jaxthrow.io import bundled_trials

    root = Path(tempfile.mkdtemp(prefix="jaxthrow-cluster-"))
    (root / "in").mkdir()
    src = bundled_trials()
    with open(src[0].parent / "metadata.csv", newline="") as f:
        reader = csv.DictReader(f)
        fields, bundled = reader.fieldnames, {r["filename_new"]: r for r in reader}
    rows = []
    for i in range(n):
        p = src[i % len(src)]
        name = f"k{i:03d}_{p.name}"
        shutil.copy(p, root / "in" / name)
        rows.append(
            {
                **bundled[p.name],
                "filename_new": name,
                "session_pitch": f"{bundled[p.name]['session_pitch']}_{i}",
            }
        )
    with open(root / "metadata.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    return root, sorted((root / "in").iterdir()), root / "metadata.csv"


def _thread_steps(files, out, config, read, chunk, threads):
    """A batch as ``jaxthrow batch`` ran it before issue 16: steps of ``chunk`` x ``threads`` trials read and
    prepared one after another, their stages 6-8 a chunk per thread (``ThreadPoolExecutor``, as ``run_prepared``
    did), then written."""
    from concurrent.futures import ThreadPoolExecutor

    from jaxthrow import batch
    from jaxthrow.analysis import pipeline
    from jaxthrow.analysis.results import Results

    step = chunk * threads
    with ThreadPoolExecutor(threads) as pool:
        for i in range(0, len(files), step):
            prepared, _ = pipeline.prepare_many([read(p) for p in files[i : i + step]], config)
            parts = [prepared[k : k + chunk] for k in range(0, len(prepared), chunk)]
            analyses = [
                a
                for r in pool.map(lambda q: pipeline.run_prepared(q, config, chunk, pad=True), parts)
                for a in r
            ]
            for ds in pipeline.trial_datasets(prepared, analyses, config):
                batch.save_trial(Results([ds], config), batch.trial_folder(out, ds.attrs["source_file"]))


def _cluster_tasks(client, files, out, config, read, chunk):
    """The batch tasks of ``files`` on ``client`` (:func:`jaxthrow.cluster.run_batch`'s order: the first alone):
    their :class:`jaxthrow.cluster.Task` s."""
    from jaxthrow import cluster

    parts = [[str(p) for p in files[i : i + chunk]] for i in range(0, len(files), chunk)]
    tasks = []

    def done(k, result):
        if isinstance(result, Exception):
            raise result
        assert not result.failures, result.failures
        tasks.append(result)

    cluster._tasks(client, cluster.batch_task, parts, (str(out), config, read, chunk), done)
    return tasks


def _first_tasks(env, files, out, config, read, chunk, alone):
    """A fresh 2-worker cluster with the workers' environment ``env``: one task of ``chunk`` trials on each worker,
    the second after the first (``alone``) or both at once; each worker's first task's wall time (s), in order."""
    from jaxthrow import cluster

    with cluster.local_cluster(2, env=env) as client:
        workers = sorted(client.scheduler_info()["workers"])
        args = (str(out), config, read, chunk)
        parts = [[str(p) for p in files[k * chunk : (k + 1) * chunk]] for k in range(2)]
        if alone:
            return [
                client.submit(cluster.batch_task, q, *args, workers=[w], pure=False).result().seconds
                for q, w in zip(parts, workers)
            ]
        futures = [
            client.submit(cluster.batch_task, q, *args, workers=[w], pure=False)
            for q, w in zip(parts, workers)
        ]
        return [f.result().seconds for f in futures]


def _cpu(client=None) -> float:
    """CPU seconds (user + system) used so far by this process and, with ``client``, its workers."""
    t = os.times()
    if client is None:
        return t.user + t.system
    return t.user + t.system + sum(client.run(lambda: sum(os.times()[:2])).values())


def bench_cluster(n, chunk, repeats):
    """The ``--cluster`` section (module docstring); prints its tables."""
    import distributed
    import jax

    from jaxthrow import batch, cluster
    from jaxthrow.analysis.config import Config
    from jaxthrow.cli import read_trial
    from jaxthrow.rbd import _cache

    root, files, table = cluster_inputs(n)
    config = Config(metadata=str(table))
    out = root / "out"
    cache = jax.config.jax_compilation_cache_dir
    print(
        f"cluster: {n} bundled pitches as files, chunk {chunk}, median of {repeats}; dask {distributed.__version__}; "
        f"compilation cache {cache}"
    )

    def in_process():
        for i in range(0, n, chunk):
            batch.run_step(files[i : i + chunk], out, config, read_trial, chunk)

    t = time.perf_counter()
    in_process()  # compiles, or reads the programs
    first = {"in this process, one chunk at a time": time.perf_counter() - t}
    last, overhead = {}, {}
    with cluster.local_cluster(1) as c1, cluster.local_cluster(2) as c2:
        clients = {1: c1, 2: c2}
        for workers, client in clients.items():  # each worker reads the programs
            t = time.perf_counter()
            _cluster_tasks(client, files[: chunk * workers], out, config, read_trial, chunk)
            first[f"local cluster, {workers} worker process(es)"] = time.perf_counter() - t

        def on_cluster(workers):
            last[workers] = _cluster_tasks(clients[workers], files, out, config, read_trial, chunk)

        paths = [
            ("in this process, one chunk at a time", in_process, None),
            *[
                (
                    f"before: stages 6-8 of a step on {k} thread(s)",
                    lambda k=k: _thread_steps(files, out, config, read_trial, chunk, k),
                    None,
                )
                for k in (1, 2)
            ],
            *[
                (f"local cluster, {w} worker process(es)", lambda w=w: on_cluster(w), clients[w])
                for w in (1, 2)
            ],
        ]
        walls, cpus = {name: [] for name, _, _ in paths}, {name: [] for name, _, _ in paths}
        for _ in range(repeats):  # the paths in turn, so that the machine's other load falls on each alike
            for name, fn, client in paths:
                c, t = _cpu(client), time.perf_counter()
                fn()
                walls[name].append(time.perf_counter() - t)
                cpus[name].append(_cpu(client) - c)
                if client is c1:  # the client's wall time of a batch task less the task's own
                    tasks = last[1]
                    overhead.setdefault("batch task (1 worker): client's wall - task's wall", []).append(
                        (walls[name][-1] - sum(x.seconds for x in tasks)) / len(tasks)
                    )
        warm_task = float(np.median([x.seconds for x in last[1]]))
        one = time.perf_counter()
        for _ in range(50):
            c2.submit(int, 0, pure=False).result()
        overhead["no-op task, submit + result, one at a time"] = [(time.perf_counter() - one) / 50]
        one = time.perf_counter()
        distributed.wait([c2.submit(int, i, pure=False) for i in range(200)])
        overhead["no-op task, 200 at once (per task)"] = [(time.perf_counter() - one) / 200]
    base = n / np.median(walls[paths[0][0]])
    print(f"{'path':<52}{'trials/s':>10}{'ratio':>8}{'CPU s/trial':>13}{'first s':>9}")
    for name, _, _ in paths:
        rate, cpu = n / np.median(walls[name]), np.median(cpus[name]) / n
        f = f"{first[name]:.1f}" if name in first else ""
        print(f"{name:<52}{rate:>10.2f}{rate / base:>7.2f}x{cpu:>13.2f}{f:>9}")
    print(
        "  (CPU s: of this process and the workers; 'first s': the first batch, compiling or reading the programs)"
    )
    print(f"per-task overhead (a task of {chunk} trials takes {warm_task:.2f} s on a warm worker)")
    for name, dt in overhead.items():
        print(f"  {name:<60}{1e3 * np.median(dt):>8.1f} ms")

    size_in = float(np.mean([p.stat().st_size for p in files]))
    folders = [batch.trial_folder(out, p) for p in files]
    size_out = float(np.mean([sum(f.stat().st_size for f in d.rglob("*") if f.is_file()) for d in folders]))
    print(
        f"bytes per trial: in (C3D) {size_in / 1e6:.2f} MB, out (its results folder) {size_out / 1e6:.2f} MB"
    )

    print("compilation per worker: its first task less a warm task, 2 workers (s)")
    flags = {"XLA_FLAGS": os.environ.get("XLA_FLAGS", "")}
    for label, env, alone in (
        ("no persistent cache, both at once", {_cache.ENV: "off", **flags}, False),
        (
            "shared cache, empty: first alone, then the second",
            {_cache.ENV: str(root / "shared"), **flags},
            True,
        ),
        ("shared cache, filled (a fresh cluster)", {_cache.ENV: str(root / "shared"), **flags}, False),
    ):
        firsts = _first_tasks(env, files, out, config, read_trial, chunk, alone)
        print(f"  {label:<52}" + "  ".join(f"{x - warm_task:7.1f}" for x in firsts))
    shutil.rmtree(root, ignore_errors=True)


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
    ap.add_argument(
        "--cluster", action="store_true", help="batches on a local Dask cluster beside this process"
    )
    ap.add_argument("--cluster-trials", type=int, default=24, help="trial files of the --cluster section")
    args = ap.parse_args(argv)
    if args.quick:
        args.real, args.trials, args.chunk, args.repeats = 6, 4, 2, 1

    import jax

    from jaxthrow.analysis.config import Config

    threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(
        f"float64, jax {jax.__version__}, {threads} cores; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}; "
        f"601 frames per trial (2000 Hz, -250 .. +50 ms)\n"
    )
    if args.cluster:
        bench_cluster(args.cluster_trials, args.chunk, args.repeats)
        return 0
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
