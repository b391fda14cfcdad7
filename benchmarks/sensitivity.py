"""Cost of the sensitivity studies on the synthetic fastball and on a real pitch's motion.

* One reverse-mode gradient of release speed (RK4 from ``--start`` ms to release, 0.25 ms steps) with respect
  to every model array the study reports, the segment factors and every DOF's torque amplitude and timing
  (:func:`jaxthrow.sensitivity.release_speed_gradients`), against the forward simulation alone
  (:func:`jaxthrow.sensitivity.release_speed` under one ``jax.jit``, the model's numbers known to the trace, as
  the gradient's are): compile apart; the two interleaved ``--repeats`` times, the ratio the median of the
  repeats' ratios (the machine is shared: a load that comes and goes moves both alike).
* On the synthetic fastball and on the bundled real pitch ``--trial`` (default 3034_1: the default pipeline,
  :func:`jaxthrow.pipeline.prepare` and :func:`jaxthrow.pipeline.run_prepared`, its fitted ``q`` splined onto
  the RK4 stage times by :func:`jaxthrow.sensitivity.simulation_inputs`).
* ``--unfolded``: also the forward simulation with the model an argument of the jit (nothing folded; what the
  first measurement of issue 18 timed).
* The ``--samples`` (1000; 0: skip) BSIP Monte-Carlo through inverse dynamics, clinical moments and
  induced-acceleration integrals over -150 .. 0 ms at 2000 Hz (301 frames), with its first-order estimate
  (:func:`jaxthrow.sensitivity.bsip_uncertainty`): first call (compile + run) and a second call.

    python benchmarks/sensitivity.py [--start -150] [--trial 3034_1] [--samples 0]
    (jaxthrow sets --xla_cpu_use_fusion_emitters=false)
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np
from timing import median_time

from jaxthrow import Config, read_c3d
from jaxthrow import sensitivity as S
from jaxthrow.analysis import pipeline
from jaxthrow.analysis.results import trial_name
from jaxthrow.io import bundled_trials
from jaxthrow.throwing.synthetic import synthetic_pitch


def timed(fn, repeats):
    return median_time(lambda: jax.block_until_ready(fn()), repeats)


def real_motion(name: str):
    """The model, grid times and fitted ``q`` of the bundled real pitch ``name`` (e.g. ``3034_1``), by the default
    pipeline's stages."""
    trials = {trial_name(tr): tr for tr in map(read_c3d, bundled_trials())}
    if name not in trials:
        raise SystemExit(f"--trial {name}: not a bundled pitch ({', '.join(trials)})")
    prepared = pipeline.prepare(trials[name], Config())
    a = pipeline.run_prepared([prepared], Config())[0]
    return prepared.model, np.asarray(a.t), np.asarray(a.q)


def gradient_cost(name, model, t, q, start, repeats, unfolded):
    inp = S.simulation_inputs(model, t, q, t_start=start)
    steps = round(-start / 0.25e-3)
    fwd = jax.jit(lambda tau, q0, qd0: S.release_speed(model, inp.t, tau, q0, qd0, t_start=start))
    run_f = lambda: fwd(inp.tau, inp.q0, inp.qd0)
    run_g = lambda: S.release_speed_gradients(model, inp)
    c_f, c_g = timed(run_f, 1), timed(run_g, 1)
    tf, tg = [], []
    for _ in range(repeats):
        tf.append(timed(run_f, 1))
        tg.append(timed(run_g, 1))
    tf, tg = np.array(tf), np.array(tg)
    print(f"{name}: release speed {float(run_g().speed):.3f} m/s, {steps} RK4 steps")
    print(
        f"  forward simulation: compile+run {c_f:.1f} s, run {1e3 * np.median(tf):.1f} ms (min {1e3 * tf.min():.1f})"
    )
    print(
        f"  gradient (model arrays, factors, 13 amplitudes + 13 shifts): compile+run {c_g:.1f} s, run "
        f"{1e3 * np.median(tg):.1f} ms (min {1e3 * tg.min():.1f}); gradient / forward: median of {repeats} "
        f"ratios {np.median(tg / tf):.2f}, of the minima {tg.min() / tf.min():.2f}"
    )
    if unfolded:
        fwd_u = jax.jit(lambda m, tau, q0, qd0: S.release_speed(m, inp.t, tau, q0, qd0, t_start=start))
        run_u = lambda: fwd_u(model, inp.tau, inp.q0, inp.qd0)
        c_u = timed(run_u, 1)
        print(
            f"  forward, model an argument (nothing folded): compile+run {c_u:.1f} s, "
            f"run {1e3 * timed(run_u, repeats):.1f} ms"
        )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--start", type=float, default=-150.0, help="ms")
    ap.add_argument("--trial", default="3034_1", help="bundled real pitch, subject_trial ('': none)")
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--unfolded", action="store_true")
    a = ap.parse_args()
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}, jax {jax.__version__}")
    pitch = synthetic_pitch()
    model, t = pitch.model, np.asarray(pitch.t)
    start = a.start * 1e-3
    gradient_cost("synthetic fastball", model, t, pitch.q, start, a.repeats, a.unfolded)
    if a.trial:
        t0 = time.perf_counter()
        motion = real_motion(a.trial)
        print(f"(pipeline on {a.trial}: {time.perf_counter() - t0:.0f} s)")
        gradient_cost(f"real pitch {a.trial}", *motion, start, a.repeats, a.unfolded)

    if a.samples:
        sel = (t >= -0.15 - 1e-9) & (t <= 1e-9)
        args = (t[sel], pitch.q[sel], pitch.qd[sel], pitch.qdd[sel])
        c_mc = timed(lambda: S.bsip_uncertainty(model, *args, jax.random.key(0), n=a.samples), 1)
        t_mc = timed(lambda: S.bsip_uncertainty(model, *args, jax.random.key(1), n=a.samples), 3)
        print(
            f"Monte-Carlo, {a.samples} models x {int(sel.sum())} frames: first call {c_mc:.1f} s, "
            f"later call {t_mc:.1f} s ({a.samples * int(sel.sum()) / t_mc / 1e3:.0f} k model-frames/s)"
        )


if __name__ == "__main__":
    main()
