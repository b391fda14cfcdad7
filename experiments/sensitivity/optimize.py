"""The torque timing that most raises release speed at a fixed peak elbow varus moment, and the trade-off curve
(release speed against the varus budget), on the synthetic fastball and one real pitch.

    .venv/bin/python experiments/sensitivity/optimize.py [--quick]   (after run.py, whose pitches it reuses)

Decision variables: the timing shift (within +-``MAX_SHIFT``) and the relative amplitude change (within
+-``MAX_AMPLITUDE``) of the torques of :data:`DOFS` inside a Gaussian window (:func:`jaxthrow.sensitivity.
perturb_torques`); the motion re-simulated from ``START`` to release under the changed forces. Objective: the
hand's (MP) speed at release; constraint: the peak elbow varus moment over the re-simulated motion at most the
nominal peak plus a budget (N m), by a quadratic penalty whose weight grows in stages, so that a binding budget
is met to a fraction of a N m. The open-loop problem has many local optima, so the budgets are tightened in turn
from the unconstrained optimum, each started from the last optimum, then loosened again, each started from the
best optimum found within it; each budget reports the fastest optimum found within it (0.5 N m of slack), and the
"unconstrained" one is the fastest found at all.
Adam (optax) on the unbounded parameters of ``tanh`` bounds. Writes ``output/optimize.pkl``; then re-renders
``RESULTS.md`` and the figure (``run.render``).
"""

from __future__ import annotations

import argparse
import pickle
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from run import HERE, log, pitches, render

from jaxthrow import sensitivity as S
from jaxthrow.analysis.pipeline import clinical_moments
from jaxthrow.analysis.simulate import resimulate

DOFS = ("trunk_LR", "shoulder_FE", "shoulder_IE", "elbow_EF", "wrist_FE")
MAX_AMPLITUDE, MAX_SHIFT = 0.1, 0.005  # +-10 % torque, +-5 ms
START, CENTRE, WIDTH = -0.08, -0.025, 0.02  # s: re-simulation from; the window of the changes (centre, s.d.)
# The peak varus over every 2nd RK4 step (0.5 ms): its world-frame derivatives dominate a step.
VARUS_EVERY = 2
# N m above the nominal peak varus
BUDGETS = (5.0, 0.0, -2.5, -5.0, -7.5, -10.0, -12.5, -15.0, -20.0, -25.0, -30.0)
PITCHES = ("synthetic", "3034_1")
PENALTY = (1.0, 10.0, 100.0)  # (m/s) per (N m)^2 over the cap, in stages
LEARNING_RATE = 0.02


def problem(model, inputs, dofs):
    """``f(p) -> (release speed, peak varus)`` for the parameters ``p = {"a", "d"}`` (unbounded, ``tanh``'d)."""
    idx = np.array([model.dof_index(d) for d in dofs])

    def f(p):
        a, d = MAX_AMPLITUDE * jnp.tanh(p["a"]), MAX_SHIFT * jnp.tanh(p["d"])
        tau = S.perturb_torques(inputs.t, inputs.tau, idx, a, d, WIDTH, CENTRE)
        sim = resimulate(model, inputs.t, tau, inputs.q0, inputs.qd0, t_start=START, t_end=0.0)
        k = slice(None, None, VARUS_EVERY)
        varus = jax.vmap(lambda q, qd, qdd: clinical_moments(model, q, qd, qdd)[0])(
            sim.q[k], sim.qd[k], sim.qdd[k]
        )
        return S.hand_speed(model, sim.q[-1], sim.qd[-1]), jnp.max(varus)

    return f


def optimizer(f):
    """``run(p, w, cap, steps) -> p``: ``steps`` of Adam on ``-v + w relu(varus - cap)^2`` (and a small ridge),
    compiled once."""
    opt = optax.adam(LEARNING_RATE)

    def loss(p, w, cap):
        v, m = f(p)
        return -v + w * jax.nn.relu(m - cap) ** 2 + 1e-3 * sum(jnp.sum(x**2) for x in p.values())

    @jax.jit
    def step(p, state, w, cap):
        u, state = opt.update(jax.grad(loss)(p, w, cap), state, p)
        return optax.apply_updates(p, u), state

    def run(p, w, cap, steps):
        state = opt.init(p)
        for _ in range(steps):
            p, state = step(p, state, w, cap)
        return p

    return run


def study(name, model, t, q, steps):
    inputs = S.simulation_inputs(model, t, q, t_start=START)
    f = problem(model, inputs, DOFS)
    fj, run = jax.jit(f), optimizer(f)
    bounded = lambda p: {
        "a": MAX_AMPLITUDE * np.tanh(np.asarray(p["a"])),
        "d": 1e3 * MAX_SHIFT * np.tanh(np.asarray(p["d"])),
    }
    zero = {"a": jnp.zeros(len(DOFS)), "d": jnp.zeros(len(DOFS))}
    v0, m0 = (float(x) for x in fj(zero))
    t0 = time.perf_counter()
    # Every optimum found, each a candidate for every budget it meets.
    found = [run(zero, 0.0, jnp.inf, 5 * steps)]

    def best(cap):  # the fastest candidate within the cap (0.5 N m of slack), and its (v, varus)
        scored = [(tuple(float(x) for x in fj(p)), p) for p in found]
        ok = [s for s in scored if cap is None or s[0][1] <= cap + 0.5]
        return max(ok, key=lambda s: s[0][0]) if ok else None

    def solve(cap, p):
        for w in PENALTY:
            p = run(p, w, cap, steps)
        found.append(p)

    # Two sweeps: the caps tightened in turn from the unconstrained optimum, then loosened from each tighter one's
    # optimum (feasible for the looser cap): the open-loop problem has many local optima.
    caps = [m0 + b for b in sorted(BUDGETS, reverse=True)]
    for k, cap in enumerate(caps):
        solve(cap, best(None)[1] if k == 0 else found[-1])
    for cap in caps[::-1]:
        start = best(cap)
        solve(cap, found[-1] if start is None else start[1])
    (vf, mf), free = best(None)
    rows = []
    for cap in caps:
        b = cap - m0
        s = best(cap)
        if s is None:
            rows.append(
                {
                    "budget": b,
                    "v": np.nan,
                    "varus": np.nan,
                    "a": np.full(len(DOFS), np.nan),
                    "d": np.full(len(DOFS), np.nan),
                }
            )
        else:
            rows.append({"budget": b, "v": s[0][0], "varus": s[0][1], **bounded(s[1])})
        log(f"{name}: budget {b:+.1f} N m: {rows[-1]['v']:.3f} m/s, varus {rows[-1]['varus']:.1f} N m")
    log(
        f"{name}: nominal {v0:.3f} m/s, varus {m0:.1f} N m; best found {vf:.3f} m/s, varus {mf:.1f} N m "
        f"({time.perf_counter() - t0:.0f} s, {len(found)} optimizations)"
    )
    return {
        "name": name,
        "v0": v0,
        "varus0": m0,
        "rows": rows,
        "free": {"v": vf, "varus": mf, **bounded(free)},
    }


def main(quick=False):
    out = []
    for name, model, t, q, *_ in pitches(names=PITCHES):
        out.append(study(name, model, t, q, 60 if quick else 200))
    setting = {
        "dofs": DOFS,
        "start": START,
        "centre": CENTRE,
        "width": WIDTH,
        "max_amplitude": MAX_AMPLITUDE,
        "max_shift": MAX_SHIFT,
    }
    (HERE / "output").mkdir(exist_ok=True)  # git ignores it: absent on a fresh clone
    with open(HERE / "output" / "optimize.pkl", "wb") as fh:
        pickle.dump({"setting": setting, "pitches": out}, fh)
    render()


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    main(ap.parse_args().quick)
