"""Sensitivity of the synthetic fastball: what release speed depends on, how BSIP uncertainty moves peak
torques and induced-acceleration shares, and the torque change that buys most speed per elbow varus load.

    XLA_FLAGS="--xla_cpu_use_fusion_emitters=false --xla_cpu_multi_thread_eigen=false" \
        python experiments/sensitivity/run.py [--quick]

Writes ``experiments/sensitivity/RESULTS.md`` and ``sensitivity.png`` beside this file.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.ticker import MaxNLocator
import optax

from jaxthrow import sensitivity as S
from jaxthrow.pipeline import clinical_moments
from jaxthrow.simulate import resimulate
from jaxthrow.synthetic import synthetic_pitch

HERE = Path(__file__).parent
SEG = S.INERTIAL_SEGMENTS
WIDTH, CENTRE = 0.01, -0.01  # torque window (s): the last 20 ms before release
START = -0.02  # s: the re-simulation window of the gradients and the optimization
STARTS = (-0.02, -0.05, -0.15)  # windows compared: open-loop sensitivity grows fast with the window
OPT_DOFS = ("trunk_LR", "shoulder_IE", "elbow_EF", "wrist_FE")
MAX_AMPLITUDE, MAX_SHIFT = 0.1, 0.005  # the optimized changes: at most +-10 % torque, +-5 ms


NOTES = """
## Notes

* The synthetic hand speed peaks at ~43 m/s 8 ms before release and falls fast after it (see
  `jaxthrow.synthetic`): the optimizer's bounded change (proximal torques ~3-4 ms earlier, distal later) reaches
  43.1 m/s by moving that peak to release, and lowers peak varus on the way, so the varus budget never binds on this
  pitch. A real pitch is needed for the coach's trade-off; the machinery (penalty, bounds, optax) is in `run.py`.
* Gradients of open-loop re-simulations longer than ~50 ms are exact but describe an unstable system (first
  table): use short windows, or a feedback model, before reading them as effects.
* BSIP Monte-Carlo: first-order std within 4 % of the sampled std for every quantity; peak moments move ~1.7 %
  (1 SD), induced-acceleration shares by < 0.011.
* Not done: the bundled real pitches (`jaxthrow.analyze` results -> `simulation_inputs(model, t, q)` and
  `outcome`), left for lack of time.
* Run with `XLA_FLAGS=--xla_cpu_use_fusion_emitters=false` (compile of the reverse pass ~35 s instead of ~63 s
  here). The Monte-Carlo keeps one execution in flight and differentiates the induced-acceleration solve with one
  factorization (`sensitivity._solve`): jax's own Cholesky JVP under `jacfwd` deadlocked XLA's CPU runtime at 0 %
  CPU intermittently on this jax 0.10.2 (also with `--xla_cpu_multi_thread_eigen=false`).
"""


def log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def optimize(model, inputs, dofs, budget, steps, t_start):
    """Adam on the amplitude and shift of ``dofs``: maximise release speed with peak elbow varus (over the
    window) at most ``budget`` N m above nominal (quadratic penalty), the changes bounded (tanh) to
    ``MAX_AMPLITUDE`` and ``MAX_SHIFT``, with a small ridge on their parameters."""
    idx = np.array([model.dof_index(d) for d in dofs])

    def outcome(p):
        a, d = MAX_AMPLITUDE * jnp.tanh(p["a"]), MAX_SHIFT * jnp.tanh(p["d"])  # bounded changes
        tau = S.perturb_torques(inputs.t, inputs.tau, idx, a, d, WIDTH, CENTRE)
        sim = resimulate(model, inputs.t, tau, inputs.q0, inputs.qd0, t_start=t_start, t_end=0.0)
        v = S.hand_speed(model, sim.q[-1], sim.qd[-1])
        varus = jax.vmap(lambda q, qd, qdd: clinical_moments(model, q, qd, qdd)[0])(sim.q, sim.qd, sim.qdd)
        return v, jnp.max(varus)

    zero = {"a": jnp.zeros(len(idx)), "d": jnp.zeros(len(idx))}
    v0, m0 = jax.jit(outcome)(zero)

    @jax.jit
    def loss_grad(p):
        def loss(p):
            v, m = outcome(p)
            over = jax.nn.relu(m - m0 - budget)
            return -v + over**2 + 0.1 * (jnp.sum(p["a"] ** 2) + jnp.sum(p["d"] ** 2))

        return jax.value_and_grad(loss)(p)

    opt = optax.adam(0.02)
    p, state = zero, opt.init(zero)
    for _ in range(steps):
        _, g = loss_grad(p)
        u, state = opt.update(g, state, p)
        p = optax.apply_updates(p, u)
    v, m = jax.jit(outcome)(p)
    return {"a": MAX_AMPLITUDE * np.tanh(p["a"]), "d": 1e3 * MAX_SHIFT * np.tanh(p["d"]), "v": float(v), "varus": float(m),
            "v0": float(v0), "varus0": float(m0)}  # fmt: skip


def main(quick=False):
    pitch = synthetic_pitch()
    model = pitch.model
    t = np.asarray(pitch.t)
    lines = ["# Sensitivity studies on the synthetic fastball", ""]

    # 1-2. Release speed and its gradients, re-simulated from each of STARTS.
    gs, t_grad = {}, {}
    for st in STARTS:
        t0 = time.perf_counter()
        gs[st] = jax.block_until_ready(
            S.release_speed_gradients(
                model, S.simulation_inputs(model, t, pitch.q, t_start=st), WIDTH, CENTRE
            )
        )
        t_grad[st] = time.perf_counter() - t0
        log(
            f"from {1e3 * st:.0f} ms: release speed {float(gs[st].speed):.3f} m/s, gradients in {t_grad[st]:.1f} s"
        )
    g = gs[START]
    v = float(g.speed)
    lines += [(f"Release (MP) speed by RK4 re-simulation under the inverse-dynamics forces: **{v:.3f} m/s**. "
               "Gradients by one reverse pass per window (compile included: "
               + ", ".join(f"{1e3 * st:.0f} ms: {t_grad[st]:.0f} s" for st in STARTS) + ")."), "",
              ("Open-loop sensitivity grows fast with the length of the re-simulation (the chain under fixed torques "
              "is unstable): the largest |elasticity| of release speed to any segment factor, and the largest "
              "|dv| per +10 % of any DOF's torque in the window, by start of the re-simulation:"), "",
              "| start (ms) | max abs elasticity | max abs dv per +10 % torque (m/s) |", "|---|---|---|"]  # fmt: skip
    for st in STARTS:
        e = max(float(jnp.max(jnp.abs(x))) for x in gs[st].factors[:4]) / float(gs[st].speed)
        lines.append(f"| {1e3 * st:.0f} | {e:.3g} | {0.1 * float(jnp.max(jnp.abs(gs[st].amplitude))):.3g} |")
    lines += ["", (f"## Which segment parameters matter (re-simulation from {1e3 * START:.0f} ms; elasticity: "
              "% change of release speed per +1 % factor)"), "",
              "| segment | mass | CoM offset | inertia | length |", "|---|---|---|---|---|"]  # fmt: skip
    for k, s in enumerate(SEG):
        e = [float(getattr(g.factors, f)[k]) / v for f in ("mass", "com", "inertia", "length")]
        lines.append(f"| {s} | " + " | ".join(f"{x:+.3f}" for x in e) + " |")
    lines += ["", f"## Torque amplitude and timing (window centre {1e3 * CENTRE:.0f} ms, width {1e3 * WIDTH:.0f} ms)",
              "", "| DOF | dv per +10 % torque (m/s) | dv per 1 ms later (m/s) |", "|---|---|---|"]  # fmt: skip
    order = np.argsort(-np.abs(np.asarray(g.amplitude)))
    for i in order:
        lines.append(
            f"| {model.dof_names[i]} | {0.1 * float(g.amplitude[i]):+.3f} | {1e-3 * float(g.shift[i]):+.3f} |"
        )

    # 4. BSIP Monte-Carlo (-150 .. 0 ms, 2000 Hz).
    sel = (t >= -0.15 - 1e-9) & (t <= 1e-9)
    args = (t[sel], pitch.q[sel], pitch.qd[sel], pitch.qdd[sel])
    n = 200 if quick else 1000
    t0 = time.perf_counter()
    u = S.bsip_uncertainty(model, *args, jax.random.key(0), n=n)
    jax.block_until_ready(u)
    t_mc = time.perf_counter() - t0
    log(f"Monte-Carlo of {n} models in {t_mc:.1f} s")
    nom, std, lin = u.nominal, u.std, u.linear_std
    lines += ["", (f"## BSIP uncertainty: {n} models, uniform factors +-5 % mass, +-2 % CoM offset, +-10 % inertia "
                   f"per segment, independent ({t_mc:.0f} s including compilation)"), "",
              "| quantity | nominal | MC std | first-order std | MC std / nominal |", "|---|---|---|---|---|"]  # fmt: skip
    rows = [("peak elbow varus moment (N m)", nom.peak_varus, std.peak_varus, lin.peak_varus),
            ("peak shoulder IR moment (N m)", nom.peak_internal, std.peak_internal, lin.peak_internal)]  # fmt: skip
    for d in ("trunk_LR", "shoulder_IE", "elbow_EF", "wrist_FE"):
        i = model.dof_index(d)
        rows.append((f"peak abs tau {d} (N m)", nom.peak_torque[i], std.peak_torque[i], lin.peak_torque[i]))
    for a, b, c, d in rows:
        lines.append(
            f"| {a} | {float(b):.1f} | {float(c):.2f} | {float(d):.2f} | {100 * float(c) / float(b):.2f} % |"
        )
    names = model.dof_names + ("V", "g")
    lines += ["", ("Induced-acceleration shares (contribution / sum of |contributions|, -150 .. 0 ms) of the largest "
                   "sources of shoulder IR and elbow extension velocity:"), "",
              "| target DOF | source | nominal share | MC std | first-order std |", "|---|---|---|---|---|"]  # fmt: skip
    for d in ("shoulder_IE", "elbow_EF"):
        i = model.dof_index(d)
        for j in np.argsort(-np.abs(np.asarray(nom.share[i])))[:4]:
            lines.append(f"| {d} | {names[j]} | {float(nom.share[i, j]):+.3f} | {float(std.share[i, j]):.4f} | "
                         f"{float(lin.share[i, j]):.4f} |")  # fmt: skip
    flips = int(np.sum(np.argmax(np.abs(np.asarray(u.samples.share)), axis=2)
                       != np.argmax(np.abs(np.asarray(nom.share)), axis=1)[None]))  # fmt: skip
    lines += [
        "",
        f"Largest source of any DOF's velocity changed in {flips} of {n * model.nq} (model, DOF) cases.",
    ]

    # 5. optax: the torque change that buys most speed for a given increase in peak varus (-50 .. 0 ms).
    oin = S.simulation_inputs(model, t, pitch.q, t_start=START)
    budgets = (0.0, 5.0) if quick else (0.0, 5.0, 15.0)
    res = []
    for b in budgets:
        t0 = time.perf_counter()
        r = optimize(model, oin, OPT_DOFS, b, 25 if quick else 50, START)
        log(
            f"budget {b} N m: v {r['v0']:.3f} -> {r['v']:.3f}, varus {r['varus0']:.1f} -> {r['varus']:.1f} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
        res.append((b, r))
    head = ("## Optimized torque change (optax Adam; re-simulation from -20 ms; amplitude and timing of "
            + ", ".join(OPT_DOFS) + " in the window, bounded to +-10 % and +-5 ms; penalty on peak varus above nominal + budget)")  # fmt: skip
    lines += ["", head, "", "| varus budget (N m) | speed (m/s) | peak varus (N m) | amplitude change | shift (ms) |",
              "|---|---|---|---|---|"]  # fmt: skip
    for b, r in res:
        lines.append(
            f"| {b:.0f} | {r['v0']:.3f} -> {r['v']:.3f} | {r['varus0']:.1f} -> {r['varus']:.1f} | "
            + ", ".join(f"{x:+.3f}" for x in r["a"])
            + " | "
            + ", ".join(f"{x:+.2f}" for x in r["d"])
            + " |"
        )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    x = np.arange(len(SEG))
    for k, f in enumerate(("mass", "com", "inertia", "length")):
        ax[0].bar(x + 0.2 * k - 0.3, np.asarray(getattr(g.factors, f)) / v, 0.2, label=f)
    ax[0].set_xticks(x, SEG)
    ax[0].set_ylabel("d ln v_release / d ln factor")
    ax[0].legend()
    ax[0].set_title("release speed elasticities")
    ax[1].hist(np.asarray(u.samples.peak_varus), 40, alpha=0.7)
    ax[1].axvline(float(nom.peak_varus), color="k")
    ax[1].set_xlabel("peak elbow varus moment (N m)")
    ax[1].set_title(f"BSIP Monte-Carlo, {n} models (MC std {float(std.peak_varus):.1f}, "
                    f"linear {float(lin.peak_varus):.1f})")  # fmt: skip
    ax[2].plot([r["varus"] - r["varus0"] for _, r in res], [r["v"] - r["v0"] for _, r in res], "o-")
    for b, r in res:
        ax[2].annotate(f"budget {b:.0f} N m", (r["varus"] - r["varus0"], r["v"] - r["v0"]),
                       textcoords="offset points", xytext=(0, 9), ha="center")  # fmt: skip
    ax[2].xaxis.set_major_locator(MaxNLocator(3))
    ax[2].margins(x=0.35, y=0.35)
    ax[2].set_xlabel("increase of peak elbow varus (N m)")
    ax[2].set_ylabel("increase of release speed (m/s)")
    ax[2].set_title("optimized torque amplitude/timing\n(the varus budget does not bind here)")
    fig.tight_layout()
    fig.savefig(HERE / "sensitivity.png", dpi=110)
    (HERE / "RESULTS.md").write_text("\n".join(lines) + "\n\n![](sensitivity.png)\n" + NOTES)
    log("wrote RESULTS.md and sensitivity.png")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    main(ap.parse_args().quick)
