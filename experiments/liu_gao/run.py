"""Liu & Gao (ISBS): shoulder, elbow and wrist torques during the pitch (their Figs. 3-5), on the synthetic
fastball and the three bundled Driveline pitches, with the 13-DOF model (:func:`jaxthrow.plots.fig_joint_torques`).

Liu & Gao give no numbers, only the shape of each torque; this script measures that shape (peak magnitudes,
their times, the sign at release, the last sign change before it) and checks each of their statements.
Optionally (``--kane``) the 7-DOF arm of Liu & Gao by Kane's method at one frame per real trial
(:func:`one_frame`), next to the 13-DOF torques of the same frame.

Run from the repository root: ``.venv/bin/python experiments/liu_gao/run.py [--out DIR] [--kane]``
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import NamedTuple

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib as mpl
import numpy as np
from common import analyse_all, log, session_pitch, table

import jaxthrow as jt
from jaxthrow import kane, plots
from jaxthrow.analysis.ik import initial_pose, levenberg_marquardt, tait_bryan
from jaxthrow.analysis.pipeline import CLINICAL_DOFS
from jaxthrow.analysis.signal import filtfilt
from jaxthrow.rbd.model import PRISMATIC
from jaxthrow.throwing.mapping import map_markers
from jaxthrow.throwing.models import hirashima2008_from_markers, liu_gao_from_hirashima

# (DOF, positive direction, negative direction) of the torques Liu & Gao plot
TORQUES = (
    ("shoulder_FE", "horizontal flexion", "horizontal extension"),
    ("shoulder_ED", "elevation", "depression"),
    ("shoulder_IE", "internal rotation", "external rotation"),
    ("elbow_EF", "flexion", "extension"),
    ("wrist_FE", "flexion", "extension"),
)
WINDOW = (-0.25, 0.0)  # peaks up to release


def shape(ds, dof):
    """Peaks (value N m, time ms) of each sign up to release, the value at release, and the last sign change."""
    t = ds.time.values
    tau = ds.tau.sel(dof=dof).values
    k = (t >= WINDOW[0] - 1e-9) & (t <= WINDOW[1] + 1e-9)
    tk, yk = t[k], tau[k]
    ip, im = int(np.argmax(yk)), int(np.argmin(yk))
    zero = int(np.argmin(np.abs(t)))
    s = np.sign(yk)
    change = np.nonzero(s[1:] != s[:-1])[0]
    last = 1e3 * tk[change[-1] + 1] if change.size else np.nan
    return {
        "max": (yk[ip], 1e3 * tk[ip]),
        "min": (yk[im], 1e3 * tk[im]),
        "release": tau[zero],
        "last_change": last,
    }


def claims(ds):
    """Liu & Gao's statements (Results and Discussion), checked on one trial: (claim, holds, numbers)."""
    t = ds.time.values
    tau = {d: ds.tau.sel(dof=d).values for d, _, _ in TORQUES}
    sh, el, wr = shape(ds, "shoulder_FE"), shape(ds, "elbow_EF"), shape(ds, "wrist_FE")
    early = (t >= -0.25) & (t <= -0.15)
    out = []
    out.append(
        (
            (
                "shoulder: horizontal-extension torque at the end of horizontal adduction, largest at release "
                "(min of shoulder_FE within 10 ms of release)"
            ),
            sh["min"][0] < 0 and sh["min"][1] >= -10.0,
            (
                f"shoulder_FE min {sh['min'][0]:+.0f} N m at {sh['min'][1]:+.1f} ms; max (flexion) "
                f"{sh['max'][0]:+.0f} N m at {sh['max'][1]:+.1f} ms; at release {sh['release']:+.0f} N m"
            ),
        )
    )
    out.append(
        (
            (
                "shoulder: significant horizontal-flexion torque while the arm adducts horizontally "
                "(flexion peak before the extension peak)"
            ),
            sh["max"][0] > 0 and sh["max"][1] < sh["min"][1],
            f"flexion peak {sh['max'][0]:+.0f} N m at {sh['max'][1]:+.1f} ms",
        )
    )
    out.append(
        (
            "elbow: flexion torque early (-250 to -150 ms, mean > 0)",
            float(tau["elbow_EF"][early].mean()) > 0,
            f"mean elbow_EF {tau['elbow_EF'][early].mean():+.1f} N m over -250 to -150 ms",
        )
    )
    out.append(
        (
            "elbow: then an extension torque, which turns into flexion at release",
            el["min"][0] < 0 and el["min"][1] < el["max"][1] and el["release"] > 0,
            (
                f"extension peak {el['min'][0]:+.0f} N m at {el['min'][1]:+.1f} ms; flexion peak "
                f"{el['max'][0]:+.0f} N m at {el['max'][1]:+.1f} ms; at release {el['release']:+.0f} N m; "
                f"last sign change {el['last_change']:+.1f} ms"
            ),
        )
    )
    out.append(
        (
            "wrist: small flexion torque, turning into extension at release",
            wr["max"][0] > 0 and wr["release"] < 0,
            (
                f"flexion peak {wr['max'][0]:+.0f} N m at {wr['max'][1]:+.1f} ms; extension peak "
                f"{wr['min'][0]:+.0f} N m at {wr['min'][1]:+.1f} ms; at release {wr['release']:+.0f} N m; "
                f"last sign change {wr['last_change']:+.1f} ms"
            ),
        )
    )
    return out


# --- The 7-DOF arm (Kane) and the 13-DOF model at one frame of a real pitch (--kane) ---------------------------
# Not the pipeline's subject: liu_gao_from_hirashima copies a hirashima2008 model's segments and joint placements,
# not a calibrated elbow's tilted axes, so the 13-DOF model here is hirashima2008_from_markers, fitted to the
# virtual markers alone.
CUTOFF_HZ = 20.0  # the virtual markers low-passed as Driveline does (zero-lag 4th-order Butterworth)
LEAD_S = 0.020  # the frame: this long before the peak speed of MP
HALF_WINDOW = 2  # frames fitted either side of it; qd, qdd by central differences
ARM_MARKERS = ("ELB", "WR-R", "WR-U", "MP")


class Fit(NamedTuple):
    """A marker fit at F frames: ``q (F, nq)``, per-marker errors ``error (F, nm)`` (m), ``converged (F,)``."""

    q: jnp.ndarray
    error: jnp.ndarray
    converged: jnp.ndarray


class OneFrame(NamedTuple):
    """One trial at its frame: the models, the frame and the peak's (trial frames), the 13-DOF ``tau (13,)``,
    the arm's ``tau7 (7,)`` about its joint axes, ``|tau7 - rnea|_inf`` and ``clinical (2 models, 2)``: elbow
    varus, shoulder IR (N m)."""

    model: jt.Model
    arm: jt.Model
    frame: int
    peak_frame: int
    tau: np.ndarray
    tau7: np.ndarray
    kane_vs_rnea: float
    clinical: np.ndarray


def _arm_markers(arm, offsets, q7, base):
    """ELB, WR-R, WR-U, MP ``(4, 3)`` of the 7-DOF arm; ``offsets (2, 3)`` of WR-R, WR-U on the forearm."""
    k = jt.forward_kinematics(arm, q7, base=base)
    fa, hand = arm.dof_index("elbow_FE"), arm.dof_index("wrist_FE")
    mp = arm.marker_offset[arm.marker_index("MP")]
    wr = k.p[fa] + offsets @ k.R[fa].T
    return jnp.concatenate([k.p[fa][None], wr, (k.p[hand] + k.R[hand] @ mp)[None]])


@eqx.filter_jit
def fit_arm(model, Q, X):
    """The 7-DOF arm on the 13-DOF trunk of ``Q (F, 13)``, fitted to ``X (F, 4, 3)`` (``ARM_MARKERS``).

    Its shoulder angles are those of the 13-DOF upper arm in the trunk (X-Y-Z), which fixes the twist the
    markers cannot see (they see only the upper arm's twist plus ``elbow_PS``); the other four are fitted to
    the markers frame after frame, started at ``(0, elbow_EF, wrist_UR, wrist_FE)``, on the 13-DOF trunk as the
    base. Returns the arm (``liu_gao_from_hirashima``) and its :class:`Fit`.
    """
    z = jnp.zeros(model.nq)
    arm = liu_gao_from_hirashima(model, Q[0], z, z)[0]
    offsets = model.marker_offset[jnp.array([model.marker_index("WR-R"), model.marker_index("WR-U")])]
    i = model.dof_index
    trunk, sh, ua = i("trunk_LR"), i("shoulder_FE"), i("shoulder_IE")

    def frame(x, inputs):
        q, target = inputs
        k = jt.forward_kinematics(model, q)  # the base pose of liu_gao_from_hirashima: the shoulder_FE frame
        R = k.R[trunk] @ model.joint_rotation[sh]
        base = jt.BaseMotion(rotation=R, position=k.p[trunk] + k.R[trunk] @ model.joint_position[sh])
        q123 = tait_bryan(R.T @ k.R[ua], (0, 1, 2))

        def error(x):
            return _arm_markers(arm, offsets, jnp.concatenate([q123, x]), base) - target

        x, _, ok = levenberg_marquardt(lambda x: error(x).ravel(), x)
        return x, Fit(jnp.concatenate([q123, x]), jnp.linalg.norm(error(x), axis=1), ok)

    x0 = jnp.stack([jnp.zeros(()), Q[0, i("elbow_EF")], Q[0, i("wrist_UR")], Q[0, i("wrist_FE")]])
    return arm, jax.lax.scan(frame, x0, (Q, X))[1]


@eqx.filter_jit
def dynamics(model, q, qd, qdd, q7, qd7, qdd7):
    """``tau (13,)`` by RNEA, the arm's ``tau7 (7,)`` by Kane's method (about its joint axes), ``|tau7 -
    rnea|_inf`` on the arm, and the clinical moments ``(2, 2)`` of each model, at one frame."""
    tau = jt.rnea(model, q, qd, qdd)
    arm, base = liu_gao_from_hirashima(model, q, qd, qdd)
    k = kane.torques(arm, q7, qd7, qdd7, speeds=kane.liu_gao_speeds, base=base)
    check = jnp.max(jnp.abs(k.tau_qd - jt.rnea(arm, q7, qd7, qdd7, base=base)))
    clinical = jnp.stack(
        [jt.clinical_moments(model, q, qd, qdd, None, CLINICAL_DOFS[13]),
         jt.clinical_moments(arm, q7, qd7, qdd7, base, CLINICAL_DOFS[7])]
    )  # fmt: skip
    return tau, k.tau_qd, check, clinical


def _differences(Q, types, rate):
    """``q, qd, qdd`` at the middle row of ``Q (F, n)`` by central differences (angles unwrapped)."""
    Q = np.where([t == PRISMATIC for t in types], Q, np.unwrap(Q, axis=0))
    c = len(Q) // 2
    return Q[c], (Q[c + 1] - Q[c - 1]) * rate / 2.0, (Q[c + 1] - 2.0 * Q[c] + Q[c - 1]) * rate**2


def one_frame(trial) -> OneFrame:
    """Both models at the frame ``LEAD_S`` before the peak speed of MP (the markers smoothed at ``CUTOFF_HZ``):
    the 13-DOF pose by :func:`jaxthrow.inverse_kinematics` at ``2 HALF_WINDOW + 1`` frames, the arm's by
    :func:`fit_arm`."""
    vm = map_markers(trial, None)
    model = hirashima2008_from_markers(vm.markers, trial.body_mass)
    smooth = {n: np.asarray(filtfilt(x, CUTOFF_HZ, trial.rate)) for n, x in vm.markers.items()}
    speed = np.linalg.norm(np.gradient(smooth["MP"], 1.0 / trial.rate, axis=0), axis=1)
    peak = int(np.argmax(speed))
    t0 = peak - int(round(LEAD_S * trial.rate))
    window = np.arange(t0 - HALF_WINDOW, t0 + HALF_WINDOW + 1)
    X = np.stack([smooth[n][window] for n in model.marker_names], axis=1)
    q0 = initial_pose(model, {n: smooth[n][window[0]] for n in model.marker_names})
    Q = np.asarray(jt.inverse_kinematics(model, X, q0=q0).q)
    arm, arm_fit = fit_arm(model, Q, X[:, [model.marker_index(n) for n in ARM_MARKERS]])
    Q7 = np.asarray(arm_fit.q)
    if not (np.isfinite(Q).all() and np.isfinite(Q7).all()):
        raise ValueError(
            f"{trial.path}: a marker fit gave a non-finite pose at frames {window[0]}-{window[-1]}"
        )
    q, qd, qdd = _differences(Q, model.joint_types, trial.rate)
    q7, qd7, qdd7 = _differences(Q7, arm.joint_types, trial.rate)
    tau, tau7, check, clinical = (np.asarray(a) for a in dynamics(model, q, qd, qdd, q7, qd7, qdd7))
    return OneFrame(model, arm, int(t0), peak, tau, tau7, float(check), clinical)


def kane_rows(trials):
    """The 7-DOF arm (Kane) and the 13-DOF model at one frame per real trial (:func:`one_frame`)."""
    rows = []
    for tr in trials:
        p = one_frame(tr)
        names13 = list(p.model.dof_names)
        names7 = list(p.arm.dof_names)
        t_ms = 1e3 * (p.frame - p.peak_frame) / tr.rate

        def g(names, x, d):
            return f"{x[names.index(d)]:+.0f}" if d in names else "-"

        rows.append(
            [
                tr.metadata.get("session_pitch", tr.path.name),
                f"{t_ms:+.0f}",
                g(names13, p.tau, "shoulder_IE"),
                g(names7, p.tau7, "shoulder_IE"),
                g(names13, p.tau, "shoulder_FE"),
                g(names7, p.tau7, "shoulder_FE"),
                g(names13, p.tau, "elbow_EF"),
                g(names7, p.tau7, "elbow_FE"),
                g(names13, p.tau, "wrist_FE"),
                g(names7, p.tau7, "wrist_FE"),
                f"{p.clinical[0, 0]:.0f} / {p.clinical[1, 0]:.0f}",
                f"{p.clinical[0, 1]:.0f} / {p.clinical[1, 1]:.0f}",
                f"{p.kane_vs_rnea:.1e}",
            ]
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "output", help="folder for the figures")
    ap.add_argument("--kane", action="store_true", help="also the 7-DOF Kane arm at one frame per real trial")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)

    _pitch, rs, rr, trials, bsip, notes = analyse_all()
    datasets = list(rs.datasets) + list(rr.datasets)
    short = ["synthetic"] + [session_pitch(ds, trials) or ds.attrs["trial"] for ds in rr.datasets]

    log("drawing figures ...")
    figs = []
    for ds, s in zip(datasets, short):
        path = out / f"joint_torques_{s}.png"
        with mpl.rc_context(plots.STYLE):
            plots.fig_joint_torques(ds).savefig(path, dpi=150)
        figs.append(path)

    peaks = []
    for ds, s in zip(datasets, short):
        for d, pos, neg in TORQUES:
            r = shape(ds, d)
            peaks.append(
                [
                    s,
                    d,
                    f"{r['max'][0]:+.0f} at {r['max'][1]:+.0f}",
                    f"{r['min'][0]:+.0f} at {r['min'][1]:+.0f}",
                    f"{r['release']:+.0f}",
                    f"{r['last_change']:+.1f}",
                    f"+ {pos} / - {neg}",
                ]
            )
    moments = []
    for ds, s in zip(datasets, short):
        t = ds.time.values
        k = (t >= WINDOW[0]) & (t <= WINDOW[1])
        for name in ("elbow_varus_moment", "shoulder_ir_moment"):
            y = ds[name].values[k]
            i = int(np.argmax(y))
            moments.append([s, name, f"{y[i]:.0f}", f"{1e3 * t[k][i]:+.0f}"])
    found = {s: claims(ds) for ds, s in zip(datasets, short)}
    names = [c for c, _, _ in next(iter(found.values()))]
    ctab = [[c, *("yes" if found[s][i][1] else "**no**" for s in short)] for i, c in enumerate(names)]
    evidence = []
    for i, c in enumerate(names):
        evidence += [f"- **{c}**"] + [f"  - {s}: {found[s][i][2]}" for s in short]

    lines = [
        "# Liu & Gao: joint torques of the pitching arm, reproduced on the 13-DOF model",
        "",
        "Generated by `experiments/liu_gao/run.py`; do not edit by hand.",
        "",
        (
            "Trials: the synthetic fastball (markers at 200 Hz, 1 mm noise) and the bundled Driveline pitches "
            f"(360 Hz), analysed by `jaxthrow.analyze_many` with `bsip='{bsip}'` (the Hirashima experiment's setup). "
            "Torques are the 13-DOF generalized forces `tau` (sign: + as named in the last column; flexion positive "
            "at elbow and wrist). Liu & Gao report no numbers (their Figs. 3-5 have no values in the text), so the "
            "comparison is with the shape they describe."
        ),
        "",
        *(f"> {n}" for n in notes),
        "",
        "## Liu & Gao's statements, checked",
        "",
        *table(ctab, ["statement", *short]),
        "",
        *evidence,
        "",
        "## Peaks up to release (N m, ms from release)",
        "",
        *table(peaks, ["trial", "DOF", "max", "min", "at release", "last sign change ms", "sign"]),
        "",
        "Clinical moments (peak up to release):",
        "",
        *table(moments, ["trial", "moment", "peak N m", "time ms"]),
        "",
    ]
    if args.kane:
        log("7-DOF Kane arm at one frame per real trial ...")
        lines += [
            "## The 7-DOF arm (Kane) against the 13-DOF model at one frame",
            "",
            (
                "`one_frame` in `run.py`: the virtual markers low-passed at 20 Hz, the 13-DOF model fitted to them "
                "(`hirashima2008_from_markers`, not the pipeline's calibrated subject: the 7-DOF arm takes an "
                "uncalibrated model's geometry) by `jaxthrow.inverse_kinematics` at 5 frames around the frame 20 ms "
                "before the peak MP speed, qd and qdd by central differences; 13-DOF torques vs the 7-DOF arm's "
                "torques about its joint axes (N m); clinical moments 13-DOF / 7-DOF; the last column checks Kane "
                "against RNEA on the arm."
            ),
            "",
            *table(
                kane_rows(trials[1:]),
                [
                    "trial",
                    "frame ms from peak",
                    "sh. IE 13",
                    "sh. IE 7",
                    "sh. FE 13",
                    "sh. FE 7",
                    "elbow EF 13",
                    "elbow FE 7",
                    "wrist FE 13",
                    "wrist FE 7",
                    "varus 13/7",
                    "sh. IR 13/7",
                    "Kane-RNEA",
                ],
            ),
            "",
        ]
    lines += ["## Figures (Liu & Gao Figs. 3-5: shoulder, elbow, wrist)", ""]
    lines += [f"![{s}]({Path(os.path.relpath(p, HERE)).as_posix()})\n" for s, p in zip(short, figs)]
    notes_file = HERE / "NOTES.md"
    if notes_file.exists():
        lines += notes_file.read_text().splitlines() + [""]
    (HERE / "RESULTS.md").write_text("\n".join(lines) + "\n")
    log(f"wrote {HERE / 'RESULTS.md'} and {len(figs)} figures under {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
