"""Sensitivity of release speed and of the joint loads, on the synthetic fastball and the three bundled real
pitches: what release speed depends on (segment parameters, each torque's amplitude and timing), how BSIP
uncertainty moves the peak moments and the induced-acceleration shares, and the torque timing that most raises
release speed at a fixed peak elbow varus (``optimize.py``, run after this script).

    .venv/bin/python experiments/sensitivity/run.py [--quick]

The real pitches: the default configuration (:class:`jaxthrow.Config`), stages 1-8 by
:func:`jaxthrow.pipeline.prepare` and :func:`jaxthrow.pipeline.run_prepared`, so each pitch keeps its calibrated
subject model; release speed is re-simulated under the inverse-dynamics forces of the fitted motion
(:func:`jaxthrow.sensitivity.simulation_inputs`), every DOF driven by its generalized force, ``elbow_VV``'s
too: its force is the varus moment, so in these re-simulations the varus moment stays at its input whatever the
other torques do (``optimize.py``'s varus budget cannot bind on the real pitches), and a change of it is a change
of a constraint's reaction (the pipeline's induced accelerations prescribe ``elbow_VV`` for that reason; see
docs/architecture.md, *The sensitivity studies on the 14-DOF fit*).

Writes ``output/results.pkl``, ``RESULTS.md`` and
``sensitivity.png`` beside this file (``optimize.py`` adds its section and ``tradeoff.png``).
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import jax
import numpy as np

from jaxthrow import Config, read_c3d
from jaxthrow import sensitivity as S
from jaxthrow.analysis import pipeline
from jaxthrow.analysis.results import trial_name
from jaxthrow.io import bundled_trials
from jaxthrow.throwing.synthetic import lab_model, synthetic_pitch

HERE = Path(__file__).parent
SEG = S.INERTIAL_SEGMENTS
FIELDS = ("mass", "com", "inertia", "length")
WIDTH, CENTRE = 0.01, -0.01  # torque window (s): the last 20 ms before release
START = -0.02  # s: the re-simulation window of the gradients reported per DOF and segment
STARTS = (-0.02, -0.05, -0.15)  # windows compared: open-loop sensitivity grows fast with the window
MC_WINDOW = (-0.15, 0.0)  # s, the Monte-Carlo's frames (2000 Hz)
SHARE_DOFS = ("shoulder_IE", "elbow_EF")


def log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def pitches(names=None):
    """``[(name, model, t, q, qd, qdd)]``: the synthetic fastball (its exact motion, on the thrower the demo
    samples, :func:`jaxthrow.synthetic.lab_model`) and the bundled real pitches (the default pipeline's fitted
    motion on its grid, the calibrated subject model); ``names``: only those (``"synthetic"``, ``"3034_1"``, ...)."""
    out = []
    if names is None or "synthetic" in names:
        p = synthetic_pitch(model=lab_model())
        out.append(("synthetic", p.model, np.asarray(p.t), *(np.asarray(x) for x in (p.q, p.qd, p.qdd))))
    trials = [tr for tr in map(read_c3d, bundled_trials()) if names is None or trial_name(tr) in names]
    if trials:
        prepared = [pipeline.prepare(tr, Config()) for tr in trials]
        for pr, a in zip(prepared, pipeline.run_prepared(prepared, Config())):
            out.append((trial_name(pr.trial), pr.model, *(np.asarray(x) for x in (a.t, a.q, a.qd, a.qdd))))
    return out


def study(name, model, t, q, qd, qdd, n_mc):
    """Release speed and its gradients from each of :data:`STARTS`, and the BSIP Monte-Carlo, of one pitch."""
    res = {"name": name, "dof_names": model.dof_names, "grads": {}}
    for st in STARTS:
        t0 = time.perf_counter()
        g = S.release_speed_gradients(model, S.simulation_inputs(model, t, q, t_start=st), WIDTH, CENTRE)
        res["grads"][st] = jax.tree.map(np.asarray, g)
        log(
            f"{name}: from {1e3 * st:.0f} ms, release speed {float(g.speed):.3f} m/s ({time.perf_counter() - t0:.0f} s)"
        )
    k = int(np.argmin(np.abs(t)))
    res["hand_speed"] = float(S.hand_speed(model, q[k], qd[k]))  # the fitted motion's, at release
    sel = (t >= MC_WINDOW[0] - 1e-9) & (t <= MC_WINDOW[1] + 1e-9)
    t0 = time.perf_counter()
    u = S.bsip_uncertainty(model, t[sel], q[sel], qd[sel], qdd[sel], jax.random.key(0), n=n_mc)
    res["mc"] = jax.tree.map(np.asarray, u)
    res["mc_n"] = n_mc
    log(f"{name}: Monte-Carlo of {n_mc} models ({time.perf_counter() - t0:.0f} s)")
    return res


def elasticity(g):
    """``{field: (4,)}``: % change of release speed per +1 % of each segment factor."""
    return {f: np.asarray(getattr(g.factors, f)) / float(g.speed) for f in FIELDS}


def all_dofs(results):
    """Every pitch's DOFs, in the order of the pitch with the most (the real pitches' models have ``elbow_VV``,
    the synthetic thrower's 13-DOF model has not)."""
    longest = max((r["dof_names"] for r in results), key=len)
    return tuple(longest) + tuple(d for r in results for d in r["dof_names"] if d not in longest)


def per_dof(r, x):
    """``{DOF name: x[i]}`` for the pitch ``r``."""
    return dict(zip(r["dof_names"], x))


def amplitude_order(results):
    """All DOFs, the largest |d speed / d amplitude| (over the pitches that have the DOF) first."""
    g = [per_dof(r, np.abs(r["grads"][START].amplitude)) for r in results]
    return sorted(all_dofs(results), key=lambda d: -max(x.get(d, 0.0) for x in g))


def write(results):
    names = [r["name"] for r in results]
    head = "| | " + " | ".join(names) + " |"
    rule = "|---|" + "---|" * len(names)
    L = ["# Sensitivity studies: the synthetic fastball and the three bundled real pitches", ""]
    L += [
        (
            "Real pitches: the default configuration (de Leva BSIP, lab-marker calibration, per-frame IK), each with "
            "its calibrated subject model (14 DOFs: `elbow_VV` is driven by its own torque, the varus moment, in "
            "the re-simulations; `run.py`'s docstring); synthetic: the fastball's exact motion on the thrower the "
            "demo samples "
            "(`synthetic.lab_model`). Release (MP) speed is re-simulated "
            "by RK4 (0.25 ms) under the inverse-dynamics forces of the motion, from the window's start to release; "
            "every gradient is one reverse pass of `sensitivity.release_speed_gradients` (exact: the tests check it "
            "against central differences). The torque perturbations act in a Gaussian window centred "
            f"{1e3 * CENTRE:.0f} ms before release, {1e3 * WIDTH:.0f} ms wide (s.d.)."
        ),
        "",
    ]
    L += [
        "## Release speed and the length of the re-simulation",
        "",
        (
            "Open-loop sensitivity grows fast with the window (the chain under fixed torques is unstable): "
            "largest |elasticity| of release speed to any segment factor, and largest |dv| per +10 % of one DOF's "
            "torque in the window."
        ),
        "",
        "| pitch | hand speed at release (m/s) | re-simulated from -20 ms | "
        + " | ".join(f"max abs elasticity, {1e3 * s:.0f} ms" for s in STARTS)
        + " | "
        + " | ".join(f"max abs dv / +10 % (m/s), {1e3 * s:.0f} ms" for s in STARTS)
        + " |",
        "|---|---|---|" + "---|" * (2 * len(STARTS)),
    ]
    for r in results:
        e = [max(np.max(np.abs(x)) for x in elasticity(r["grads"][s]).values()) for s in STARTS]
        dv = [0.1 * np.max(np.abs(r["grads"][s].amplitude)) for s in STARTS]
        L.append(
            f"| {r['name']} | {r['hand_speed']:.2f} | {float(r['grads'][START].speed):.2f} | "
            + " | ".join(f"{x:.3g}" for x in e)
            + " | "
            + " | ".join(f"{x:.3g}" for x in dv)
            + " |"
        )
    L += [
        "",
        (
            f"## Which segment parameters matter (re-simulation from {1e3 * START:.0f} ms; elasticity: % change "
            "of release speed per +1 % of the factor)"
        ),
        "",
        "| segment, factor | " + " | ".join(names) + " |",
        rule,
    ]
    el = [elasticity(r["grads"][START]) for r in results]
    for k, sname in enumerate(SEG):
        for f in FIELDS:
            L.append(f"| {sname}, {f} | " + " | ".join(f"{e[f][k]:+.3f}" for e in el) + " |")
    L += [
        "",
        (
            f"## Torque amplitude and timing (re-simulation from {1e3 * START:.0f} ms): dv (m/s) per +10 % of "
            "the DOF's torque in the window / per 1 ms later"
        ),
        "",
        head.replace("| |", "| DOF |"),
        rule,
    ]
    amp = [per_dof(r, r["grads"][START].amplitude) for r in results]
    shift = [per_dof(r, r["grads"][START].shift) for r in results]
    for d in amplitude_order(results):
        cells = (f"{0.1 * a[d]:+.2f} / {1e-3 * s[d]:+.2f}" if d in a else "-" for a, s in zip(amp, shift))
        L.append(f"| {d} | " + " | ".join(cells) + " |")
    n = results[0]["mc_n"]
    L += [
        "",
        (
            f"## BSIP uncertainty: {n} models per pitch, uniform factors +-5 % mass, +-2 % CoM offset, "
            "+-10 % inertia per segment, independent; inverse dynamics over "
            f"{1e3 * MC_WINDOW[0]:.0f} .. {1e3 * MC_WINDOW[1]:.0f} ms"
        ),
        "",
        "Nominal value, and the Monte-Carlo standard deviation as % of it (first-order estimate in brackets):",
        "",
        head.replace("| |", "| quantity |"),
        rule,
    ]
    rows = [
        ("peak elbow varus moment (N m)", lambda o, r: o.peak_varus),
        ("peak shoulder IR moment (N m)", lambda o, r: o.peak_internal),
    ]
    for d in ("trunk_LR", "shoulder_IE", "elbow_EF", "wrist_FE"):
        rows.append((f"peak abs tau {d} (N m)", lambda o, r, d=d: o.peak_torque[r["dof_names"].index(d)]))
    for label, get in rows:
        cells = []
        for r in results:
            nom, sd, lin = (float(get(getattr(r["mc"], k), r)) for k in ("nominal", "std", "linear_std"))
            cells.append(f"{nom:.1f}: {100 * sd / nom:.2f} % ({100 * lin / nom:.2f} %)")
        L.append(f"| {label} | " + " | ".join(cells) + " |")
    L += [
        "",
        (
            "Induced-acceleration shares (contribution / sum of |contributions|) of the three largest sources of "
            "shoulder IR and elbow extension velocity: nominal +- Monte-Carlo s.d."
        ),
        "",
        head.replace("| |", "| target |"),
        rule,
    ]
    for d in SHARE_DOFS:
        cells = []
        for r in results:
            i, sources = r["dof_names"].index(d), tuple(r["dof_names"]) + ("V", "g")
            nom, sd = r["mc"].nominal.share[i], r["mc"].std.share[i]
            cells.append(
                ", ".join(f"{sources[j]} {nom[j]:+.2f} +- {sd[j]:.3f}" for j in np.argsort(-np.abs(nom))[:3])
            )
        L.append(f"| {d} | " + " | ".join(cells) + " |")
    L.append("")
    flips = []
    for r in results:
        s, nom = np.asarray(r["mc"].samples.share), np.asarray(r["mc"].nominal.share)
        flips.append(int(np.sum(np.argmax(np.abs(s), axis=2) != np.argmax(np.abs(nom), axis=1)[None])))
    L.append(
        "Largest source of a DOF's velocity changed by the BSIP draw in "
        + ", ".join(f"{f} of {n * len(r['dof_names'])} ({r['name']})" for f, r in zip(flips, results))
        + " (model, DOF) cases."
    )
    L += ["", "![](sensitivity.png)", ""]
    return L


def figure(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["name"] for r in results]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, ax = plt.subplots(1, 3, figsize=(17, 6.2), gridspec_kw={"width_ratios": [1.25, 1.25, 1]})
    # (a) elasticities to each segment's length and inertia, by pitch
    el = [elasticity(r["grads"][START]) for r in results]
    labels = [f"{s} {f}" for s in SEG for f in FIELDS]
    y = np.arange(len(labels))
    h = 0.8 / len(results)
    for k, (e, n) in enumerate(zip(el, names)):
        vals = np.array([e[f][j] for j in range(len(SEG)) for f in FIELDS])
        ax[0].barh(y + (k - (len(results) - 1) / 2) * h, vals, h, label=n, color=colors[k])
    ax[0].set_yticks(y, labels)
    ax[0].invert_yaxis()
    ax[0].axvline(0, color="k", lw=0.6)
    ax[0].set_xlabel("elasticity of release speed (% per +1 %)")
    ax[0].set_title(f"segment factors (re-simulation from {1e3 * START:.0f} ms)")
    ax[0].legend(loc="lower right", fontsize=8)
    # (b) torque amplitude, by DOF and pitch
    order = amplitude_order(results)[:9]
    y = np.arange(len(order))
    for k, (r, n) in enumerate(zip(results, names)):
        a = per_dof(r, r["grads"][START].amplitude)
        vals = np.array([0.1 * a.get(d, np.nan) for d in order])
        ax[1].barh(y + (k - (len(results) - 1) / 2) * h, vals, h, label=n, color=colors[k])
    ax[1].set_yticks(y, order)
    ax[1].invert_yaxis()
    ax[1].axvline(0, color="k", lw=0.6)
    ax[1].set_xlabel("change of release speed per +10 % torque in the window (m/s)")
    ax[1].set_title(f"torque amplitude, window {1e3 * CENTRE:.0f} ms +- {1e3 * WIDTH:.0f} ms")
    # (c) BSIP spread of the peak moments
    x = np.arange(len(results))
    for j, (key, label) in enumerate((("peak_varus", "elbow varus"), ("peak_internal", "shoulder IR"))):
        sd = [100 * float(getattr(r["mc"].std, key)) / float(getattr(r["mc"].nominal, key)) for r in results]
        lin = [
            100 * float(getattr(r["mc"].linear_std, key)) / float(getattr(r["mc"].nominal, key))
            for r in results
        ]
        ax[2].bar(x + (j - 0.5) * 0.38, sd, 0.38, label=f"{label}: Monte-Carlo", color=colors[4 + j])
        ax[2].plot(x + (j - 0.5) * 0.38, lin, "k_", ms=14, mew=2, label="first order" if j else None)
    ax[2].set_xticks(x, names, rotation=15)
    ax[2].set_ylabel("s.d. of the peak moment (% of nominal)")
    ax[2].set_title(f"BSIP Monte-Carlo, {results[0]['mc_n']} models per pitch")
    ax[2].set_ylim(0, 1.3 * ax[2].get_ylim()[1])
    ax[2].legend(fontsize=8, loc="upper center", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def optimization_section(opt):
    s = opt["setting"]
    L = [
        "## The torque timing that most raises release speed at a fixed peak elbow varus (`optimize.py`)",
        "",
        (
            f"Changes of the torques of {', '.join(s['dofs'])} inside a Gaussian window (centre "
            f"{1e3 * s['centre']:.0f} ms, s.d. {1e3 * s['width']:.0f} ms): each shifted in time by at most "
            f"+-{1e3 * s['max_shift']:.0f} ms and scaled by at most +-{100 * s['max_amplitude']:.0f} %; the motion "
            f"re-simulated from {1e3 * s['start']:.0f} ms; release speed maximised (optax Adam) with the peak elbow "
            "varus moment over the re-simulated motion held at most at its nominal value plus a budget. "
            "Binding: the optimum's peak varus sits at the cap (within 0.5 N m) and the unconstrained optimum's is "
            "above it."
        ),
        "",
    ]
    for r in opt["pitches"]:
        L += [
            (
                f"**{r['name']}**: nominal {r['v0']:.2f} m/s, peak varus {r['varus0']:.1f} N m; unconstrained "
                f"optimum {r['free']['v']:.2f} m/s at {r['free']['varus']:.1f} N m."
            ),
            "",
            "| varus budget (N m) | cap (N m) | release speed (m/s) | peak varus (N m) | binds | "
            + " | ".join(f"{d} shift (ms) / amplitude" for d in s["dofs"])
            + " |",
            "|---|---|---|---|---|" + "---|" * len(s["dofs"]),
        ]
        binding = []
        for row in r["rows"]:
            cap = r["varus0"] + row["budget"]
            if not np.isfinite(row["v"]):
                L.append(
                    f"| {row['budget']:+.1f} | {cap:.1f} | - | - | infeasible: no change found within the "
                    "bounds meets the cap |" + " |" * (len(s["dofs"]) - 1)
                )
                continue
            binds = abs(row["varus"] - cap) < 0.5 and r["free"]["varus"] > cap + 0.5
            if binds:
                binding.append(row)
            L.append(
                f"| {row['budget']:+.1f} | {cap:.1f} | {row['v']:.3f} | {row['varus']:.1f} | "
                f"{'yes' if binds else 'no'} | "
                + " | ".join(f"{d:+.2f} / {100 * a:+.1f} %" for d, a in zip(row["d"], row["a"]))
                + " |"
            )
        pts = [(r["free"]["varus"], r["free"]["v"])] + [(x["varus"], x["v"]) for x in binding]
        slope = np.polyfit(*zip(*pts), 1)[0] if len(pts) > 1 else np.nan
        L += [
            "",
            (
                f"Trade-off where the cap binds: {1e3 * slope:+.0f} mm/s of release speed per N m of peak varus "
                f"(least squares over the unconstrained optimum and the {len(binding)} binding caps)."
            ),
            "",
        ]
    L += ["![](tradeoff.png)", ""]
    return L


def tradeoff_figure(opt, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pitches = opt["pitches"]
    fig, ax = plt.subplots(1, len(pitches), figsize=(6.2 * len(pitches), 4.6), squeeze=False)
    for a, r in zip(ax[0], pitches):
        infeasible = [r["varus0"] + x["budget"] for x in r["rows"] if not np.isfinite(x["v"])]
        if infeasible:
            a.text(
                0.5,
                0.5,
                f"{len(infeasible)} caps, {min(infeasible):.0f}-{max(infeasible):.0f} N m:\n"
                "no change within the bounds meets them",
                transform=a.transAxes,
                ha="center",
                va="center",
                color="0.35",
            )
        r = {**r, "rows": [x for x in r["rows"] if np.isfinite(x["v"])]}
        caps = [r["varus0"] + x["budget"] for x in r["rows"]]
        a.plot(
            [x["varus"] for x in r["rows"]], [x["v"] for x in r["rows"]], "o-", label="optimum at each budget"
        )
        for c in caps:
            a.axvline(c, color="0.85", lw=0.8, zorder=0)
        a.plot([r["varus0"]], [r["v0"]], "ks", label="nominal")
        a.plot([r["free"]["varus"]], [r["free"]["v"]], "r^", label="unconstrained optimum")
        a.set_xlabel("peak elbow varus moment (N m); grey: the caps")
        a.set_ylabel("release speed (m/s)")
        a.set_title(f"{r['name']}: release speed against the varus budget")
        a.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


NOTES = """## The cost of a gradient (issue 18)

One reverse pass of `release_speed_gradients` from -150 ms (600 RK4 steps: release speed's gradient with respect
to the five model arrays it reports, the 16 segment factors and 13 torque amplitudes + 13 shifts) against the
jitted forward simulation (`release_speed`), `benchmarks/sensitivity.py` on the shared 2-core machine, each run
the median of 9 interleaved repeats, three runs:

| | forward (ms) | gradient (ms) | gradient / forward |
|---|---|---|---|
| before, synthetic fastball | 7.9-17.0 (model a jit argument) | 438-918 | 44 (issue), 39-109 here |
| before, 3034_1 | 8.9-16.7 | 439-834 | 130 (issue), 49-93 here |
| now, synthetic fastball | 9.3, 5.4, 5.2 | 29.2, 18.9, 22.9 | 3.50, 3.55, 4.24 |
| now, 3034_1 | 5.9, 4.9, 8.0 | 29.8, 25.0, 34.8 | 4.54, 3.82, 3.83 |

The synthetic fastball here is `synthetic_pitch()` on the default model, as the issue measured. Old and new in
one process, interleaved (the previous `simulate.py` and `sensitivity.py` loaded beside the new ones, 5 repeats):
synthetic 438 ms -> 26.3 ms (17x),
3034_1 439 ms -> 20.3 ms (22x); the old gradient was 86-88x the new forward simulation, 39-49x its own. The
forward simulation itself now folds the model's 0 / +-1 entries when the model is known to the trace (~2x: 5 ms
against 9-14 ms with the model a jit argument, which is not folded). Compile: 27-41 s (was 46-60 s). Every
reported gradient agrees with the old path's to 3.2e-13 (synthetic) and 1.9e-13 (3034_1) relative to its
largest entry; the tests hold them against central differences (also at entries that are 0 and an asymmetric
inertia change) and against reverse mode through the world-frame path.

How (`jaxthrow.simulate`): the discrete adjoint of RK4. The forward pass stores each stage's state, the backward
pass runs the steps in reverse, and each stage is one fused loop of the scalar algorithms: `mu = M^-1 ct`, then
reverse mode through the RNEA at fixed `qdd` for the state, and the RK4 sums by hand. The model parameters'
cotangents are computed once, vmapped over all 2401 stage evaluations, only for the numbers that depend on a
differentiated array; `release_speed_gradients` differentiates only the arrays it reports.

## Notes

* **What release speed depends on.** Geometry, not mass: the forearm's length (elasticity +0.63 to +0.69 on the
  real pitches, +0.29 on the synthetic) and the hand's (+0.22 to +0.34), at the same joint motion and forces over
  the last 20 ms. Inertial factors stay within +-0.07 on the real pitches; the hand's mass and CoM lower it (-0.02
  to -0.21). Per +10 % of one torque in the window, release speed moves by at most 0.29 m/s (the synthetic
  pitch's pronation torque). On the real pitches the largest is `elbow_VV`'s (-0.15 to -0.21 m/s), the varus
  moment, which in these re-simulations is an input: read it as what a weaker varus restraint would do, not as a
  muscle's (docs/architecture.md, *The sensitivity studies on the 14-DOF fit*); of the muscles', shoulder_ED's
  (+0.10 to +0.11 on 3034_1 and 3132_1) and elbow_EF's (+0.12 on 1562_1). 1 ms of timing moves release speed
  by at most 0.21 m/s (shoulder_ED, 1562_1). On the 13-DOF fit before (the tilted pronation axis), the pronation
  torque had seemed to matter most on the real pitches (-0.12 to -0.24 m/s); on the 14-DOF fit it is within
  +-0.04.
* **Window length.** Open loop, the chain under fixed forces is unstable: from -150 ms the largest elasticity is
  5.0 on the synthetic pitch and 0.6-1.8 on the real ones (0.63-0.69 from -20 ms). Read the long windows'
  gradients as exact derivatives of an unstable map, not as effects.
* **BSIP Monte-Carlo.** The peak varus and IR moments move 1.8-2.2 % (1 s.d.) on every pitch, the first-order
  estimate within 3 % of the sampled s.d.; the shares of the three largest sources by at most 0.018 (any share:
  0.023). The induced accelerations prescribe `elbow_VV`, as the pipeline's do: driven by its torque, it came out
  the second source of shoulder IR velocity (share -0.25 to -0.40), the artefact the pipeline avoids. The largest
  source of a DOF's velocity changes in 106 (3034_1), 0 (1562_1) and 217 (3132_1) of 14,000 (model, DOF) cases:
  where two sources are nearly tied, the ranking is not robust to the BSIP table.
* **Optimization.** On the synthetic pitch the speed-optimal change lowers the peak varus a little (-0.8 N m for
  +3.7 m/s, 27.0 -> 30.8), so a budget at or above the nominal peak never binds; below it the budget binds for
  every cap down to -30 N m, at +120 mm/s of release speed per N m of peak varus (least squares over the
  unconstrained optimum and the 9 binding caps). On 3034_1 the unconstrained optimum reaches 30.7 m/s (+7.9) at
  the nominal peak varus (125.5 N m), and every cap below nominal is infeasible: in these re-simulations the varus
  moment is `elbow_VV`'s input torque, which no change of the five DOFs' torques moves. So a binding budget on a
  real pitch, which issue 18 asks for, is not shown; it needs a re-simulation that prescribes `elbow_VV`
  (docs/architecture.md). On the 13-DOF fit before, the budget bound on 3034_1 only between ~113 and 116.8 N m.
  The open-loop gains are large (+35 % on 3034_1 from +-10 % and +-5 ms of five torques): exact optima of an
  unstable map, not gains a pitcher could make. The problem has many local optima, hence the two sweeps.
* Run `run.py` (the study, ~10 min), then `optimize.py` (~10 min); `output/results.pkl` and `optimize.pkl` keep the
  numbers, `run.render()` rewrites this file and the figures from them.
""".splitlines()


def render():
    """``RESULTS.md`` and the figures from ``results.pkl`` (and ``optimize.pkl``, where ``optimize.py`` wrote it)."""
    with open(HERE / "output" / "results.pkl", "rb") as f:
        results = pickle.load(f)
    figure(results, HERE / "sensitivity.png")
    lines = write(results)
    if (HERE / "output" / "optimize.pkl").exists():
        with open(HERE / "output" / "optimize.pkl", "rb") as f:
            opt = pickle.load(f)
        tradeoff_figure(opt, HERE / "tradeoff.png")
        lines += optimization_section(opt)
    (HERE / "RESULTS.md").write_text("\n".join(lines + NOTES) + "\n")
    log("wrote RESULTS.md and the figures")


def main(quick=False):
    results = []
    for name, model, t, q, qd, qdd in pitches():
        results.append(study(name, model, t, q, qd, qdd, 200 if quick else 1000))
    (HERE / "output").mkdir(exist_ok=True)  # git ignores it: absent on a fresh clone
    with open(HERE / "output" / "results.pkl", "wb") as f:
        pickle.dump(results, f)
    render()


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    main(ap.parse_args().quick)
