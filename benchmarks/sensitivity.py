"""Cost of the sensitivity studies on the synthetic fastball.

* One reverse-mode gradient of release speed (RK4 from ``--start`` ms to release, 0.25 ms steps) with respect
  to every model array, the segment factors and every DOF's torque amplitude and timing
  (:func:`jaxthrow.sensitivity.release_speed_gradients`), against the forward simulation alone
  (:func:`jaxthrow.sensitivity.release_speed` under one ``jax.jit``): compile apart, medians of ``--repeats``.
* The ``--samples`` (1000) BSIP Monte-Carlo through inverse dynamics, clinical moments and induced-acceleration
  integrals over -150 .. 0 ms at 2000 Hz (301 frames), with its first-order estimate
  (:func:`jaxthrow.sensitivity.bsip_uncertainty`): first call (compile + run) and a second call.

    python benchmarks/sensitivity.py [--start -150]   (jaxthrow sets --xla_cpu_use_fusion_emitters=false)
"""

from __future__ import annotations

import argparse
import os

import jax
import numpy as np
from timing import median_time

from jaxthrow import sensitivity as S
from jaxthrow.synthetic import synthetic_pitch


def timed(fn, repeats):
    return median_time(lambda: jax.block_until_ready(fn()), repeats)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--start", type=float, default=-150.0, help="ms")
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}, jax {jax.__version__}")
    pitch = synthetic_pitch()
    model, t = pitch.model, np.asarray(pitch.t)
    start = a.start * 1e-3
    inp = S.simulation_inputs(model, t, pitch.q, t_start=start)
    steps = round(-start / 0.25e-3)

    fwd = jax.jit(lambda m, tau, q0, qd0: S.release_speed(m, inp.t, tau, q0, qd0, t_start=start))
    c = timed(lambda: fwd(model, inp.tau, inp.q0, inp.qd0), 1)
    tf = timed(lambda: fwd(model, inp.tau, inp.q0, inp.qd0), a.repeats)
    c_g = timed(lambda: S.release_speed_gradients(model, inp), 1)
    tg = timed(lambda: S.release_speed_gradients(model, inp), a.repeats)
    print(f"forward simulation ({steps} RK4 steps): compile+run {c:.1f} s, run {1e3 * tf:.1f} ms")
    print(f"gradient (all model arrays, factors, 13 amplitudes + 13 shifts): compile+run {c_g:.1f} s, "
          f"run {1e3 * tg:.1f} ms, ratio gradient / forward {tg / tf:.1f}")  # fmt: skip

    sel = (t >= -0.15 - 1e-9) & (t <= 1e-9)
    args = (t[sel], pitch.q[sel], pitch.qd[sel], pitch.qdd[sel])
    c_mc = timed(lambda: S.bsip_uncertainty(model, *args, jax.random.key(0), n=a.samples), 1)
    t_mc = timed(lambda: S.bsip_uncertainty(model, *args, jax.random.key(1), n=a.samples), a.repeats)
    print(f"Monte-Carlo, {a.samples} models x {int(sel.sum())} frames: first call {c_mc:.1f} s, "
          f"later call {t_mc:.1f} s ({a.samples * int(sel.sum()) / t_mc / 1e3:.0f} k model-frames/s)")  # fmt: skip


if __name__ == "__main__":
    main()
