"""Throughput of the dynamics core on the 13-DOF throwing model, beside Pinocchio and MuJoCo.

Work: a batch of 100 trials x 1000 frames (100,000 states), float64: RNEA; CRBA; CRBA, factorization
and a solve with 15 right-hand sides; the induced accelerations (the same with the 15 sources of
Eq. 4-5: 13 torques, V, g); forward dynamics. jaxthrow runs jit + vmap: ``lax.map`` over chunks of
``--chunk`` states (default 1000, one trial), each chunk vmapped; compile time (tracing included) is
reported apart. It runs twice: with the model a constant of the compiled function (its exact 0 and +-1
entries folded when traced, ``jaxthrow.dynamics.structure``), and with the model an argument (traced,
nothing folded: what a model with general axes and inertias, or a batch of subjects' models, gets).
Smaller chunks keep each chunk's outputs in cache: CRBA writes 169 values per frame and measured
0.92-1.02 M frames/s at 1000 against 0.82-0.89 M at 5000 here. The same work in Pinocchio (a
Python loop over states, and ``rneaInParallel`` where available) and MuJoCo (a Python loop of
``mj_inverse`` / ``mj_fullM``) runs in the same process. Each figure is the median of ``--repeats``
runs; ratios are jaxthrow / reference (higher is better for jaxthrow).

    python benchmarks/dynamics.py [--frames 100000] [--chunk 1000] [--repeats 5]

The XLA flags of the jaxthrow runs are printed; ``--xla-flags "..."`` re-runs the jaxthrow part in
a subprocess with other flags (for example ``--xla_disable_hlo_passes=fusion``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from timing import median_time


def states(n, nq=13, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (n, nq)), rng.normal(0, 5, (n, nq)), rng.normal(0, 50, (n, nq))


def bench_jaxthrow(n, chunk, repeats, traced=False):
    """Frames/s and compile time (tracing included) of each work. The model is a constant of the compiled
    function, so its numbers are known when it is traced (``jaxthrow.dynamics.structure``: its 0 and +-1
    entries folded), or with ``traced`` an argument of it, as under ``vmap`` over subjects' models."""
    import jax
    import jax.numpy as jnp

    import jaxthrow as jt

    model = jt.models.hirashima2008()
    nq = model.nq
    Q, Qd, Qdd = (jnp.asarray(x.reshape(n // chunk, chunk, nq)) for x in states(n))
    rhs = jnp.asarray(np.random.default_rng(1).normal(size=(nq, nq + 2)))
    per_frame = {
        "rnea": lambda m, q, qd, qdd: jt.rnea(m, q, qd, qdd),
        "crba": lambda m, q, qd, qdd: jt.crba(m, q),
        "crba+factor+15 solves": lambda m, q, qd, qdd: jt.mass_matrix_solve(m, q, rhs),
        "induced accelerations": lambda m, q, qd, qdd: jt.induced_accelerations(m, q, qd, qdd),
        "forward dynamics": lambda m, q, qd, qdd: jt.forward_dynamics(m, q, qd, qdd),
    }
    out = {}
    for name, fn in per_frame.items():

        def batch(m, Q, Qd, Qdd, fn=fn):
            return jax.lax.map(lambda x: jax.vmap(lambda *y: fn(m, *y))(*x), (Q, Qd, Qdd))

        if traced:
            f, args = jax.jit(batch), (model, Q, Qd, Qdd)
        else:
            f, args = jax.jit(lambda *x, batch=batch: batch(model, *x)), (Q, Qd, Qdd)
        t = time.perf_counter()
        compiled = f.lower(*args).compile()
        tc = time.perf_counter() - t
        dt = median_time(lambda c=compiled, a=args: jax.block_until_ready(c(*a)), repeats, warmup=True)
        out[name] = (n / dt, tc)
    return out


def bench_pinocchio(n, repeats):
    import pinocchio as pin

    import jaxthrow as jt

    model = jt.models.hirashima2008()
    pm = pin.buildModelFromXML(jt.to_urdf(model))
    pm.gravity.linear = np.asarray(model.gravity)
    pd = pm.createData()
    Q, Qd, Qdd = states(n)
    rhs = np.random.default_rng(1).normal(size=(13, 15))
    out = {}

    def rnea_loop():
        for k in range(n):
            pin.rnea(pm, pd, Q[k], Qd[k], Qdd[k])

    def crba_loop():
        for k in range(n):
            pin.crba(pm, pd, Q[k])

    def solve_loop():
        for k in range(n):
            pin.crba(pm, pd, Q[k])
            pin.cholesky.decompose(pm, pd)
            pin.cholesky.computeMinv(pm, pd) @ rhs  # solve() takes one vector; M^-1 then 15 columns

    def iaa_loop():  # M^-1 [diag(tau), V, g]: V = g_pin - nle, g = -g_pin
        for k in range(n):
            pin.crba(pm, pd, Q[k])
            pin.cholesky.decompose(pm, pd)
            gp = pin.computeGeneralizedGravity(pm, pd, Q[k])
            V = gp - pin.nonLinearEffects(pm, pd, Q[k], Qd[k])
            pin.cholesky.computeMinv(pm, pd) @ np.column_stack([np.diag(Qdd[k]), V, -gp])

    def aba_loop():
        for k in range(n):
            pin.aba(pm, pd, Q[k], Qd[k], Qdd[k])

    out["rnea"] = n / median_time(rnea_loop, repeats, warmup=True)
    out["crba"] = n / median_time(crba_loop, repeats, warmup=True)
    out["crba+factor+15 solves"] = n / median_time(solve_loop, repeats, warmup=True)
    out["induced accelerations"] = n / median_time(iaa_loop, repeats, warmup=True)
    out["forward dynamics (aba)"] = n / median_time(aba_loop, repeats, warmup=True)
    if hasattr(pin, "rneaInParallel"):
        threads = os.cpu_count() or 1
        pool = pin.ModelPool(pm, threads)
        tau = np.zeros((13, n))
        Qt, Qdt, Qddt = (np.asfortranarray(x.T) for x in (Q, Qd, Qdd))
        out[f"rnea (rneaInParallel, {threads} threads)"] = n / median_time(
            lambda: pin.rneaInParallel(threads, pool, Qt, Qdt, Qddt, tau), repeats, warmup=True
        )
    return out


def bench_mujoco(n, repeats):
    try:
        import mujoco
    except ImportError:
        return {}
    import jaxthrow as jt

    model = jt.models.hirashima2008()
    mm = mujoco.MjModel.from_xml_string(jt.to_mjcf(model))
    md = mujoco.MjData(mm)
    Q, Qd, Qdd = states(n)
    M = np.zeros((13, 13))

    def inverse_loop():
        for k in range(n):
            md.qpos[:], md.qvel[:], md.qacc[:] = Q[k], Qd[k], Qdd[k]
            mujoco.mj_inverse(mm, md)

    def mass_loop():
        for k in range(n):
            md.qpos[:] = Q[k]
            mujoco.mj_kinematics(mm, md)
            mujoco.mj_comPos(mm, md)
            mujoco.mj_crb(mm, md)
            mujoco.mj_fullM(mm, md, M)

    return {
        "rnea": n / median_time(inverse_loop, repeats, warmup=True),
        "crba": n / median_time(mass_loop, repeats, warmup=True),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--xla-flags", default=None, help="also run jaxthrow with these XLA_FLAGS")
    ap.add_argument("--jaxthrow-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    n = args.frames - args.frames % args.chunk

    jx = bench_jaxthrow(n, args.chunk, args.repeats)
    if args.jaxthrow_only:
        for k, (fps, tc) in jx.items():
            print(f"{k}\t{fps}\t{tc}")
        return 0
    print(
        f"13-DOF throwing model, {n:,} states (lax.map over chunks of {args.chunk:,}, vmapped), float64, "
        f"median of {args.repeats} runs, {os.cpu_count()} cores"
    )
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}\n")
    refs = {
        "Pinocchio (Python loop)": bench_pinocchio(n, args.repeats),
        "MuJoCo (Python loop)": bench_mujoco(n, args.repeats),
    }
    variants = {
        "jaxthrow": jx,
        "jaxthrow, model traced (no entries known)": bench_jaxthrow(n, args.chunk, args.repeats, traced=True),
    }
    if args.xla_flags:
        env = dict(os.environ, XLA_FLAGS=args.xla_flags)
        cmd = [
            sys.executable,
            __file__,
            "--frames",
            str(n),
            "--chunk",
            str(args.chunk),
            "--repeats",
            str(args.repeats),
            "--jaxthrow-only",
        ]
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        variants[f"jaxthrow [{args.xla_flags}]"] = {
            k: (float(a), float(b))
            for k, a, b in (line.split("\t") for line in res.stdout.strip().splitlines())
        }
    print(f"{'work':<34}{'frames/s':>12}{'compile s':>11}   ratio to references")
    for vname, res in variants.items():
        print(f"-- {vname}")
        for work, (fps, tc) in res.items():
            ratios = []
            for rname, ref in refs.items():
                for rk, rfps in ref.items():
                    if rk.split(" (")[0] == work:
                        ratios.append(f"{fps / rfps:5.2f}x {rname.split(' ')[0]}{rk[len(work) :]}")
            print(f"{work:<34}{fps:>12,.0f}{tc:>11.2f}   " + "; ".join(ratios))
    for rname, ref in refs.items():
        print(f"-- {rname}")
        for work, fps in ref.items():
            print(f"{work:<34}{fps:>12,.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
