"""Liu & Gao (ISBS): shoulder, elbow and wrist torques during the pitch (their Figs. 3-5), on the synthetic
fastball and the three bundled Driveline pitches, with the 13-DOF model (:func:`jaxthrow.plots.fig_joint_torques`).

Liu & Gao give no numbers, only the shape of each torque; this script measures that shape (peak magnitudes,
their times, the sign at release, the last sign change before it) and checks each of their statements.
Optionally (``--kane``) the 7-DOF arm of Liu & Gao by Kane's method at one frame per real trial, through
:func:`jaxthrow.preview.preview`, next to the 13-DOF torques of the same frame.

Run from the repository root: ``.venv/bin/python experiments/liu_gao/run.py [--out DIR] [--kane]``
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import matplotlib as mpl
import numpy as np
from common import analyse_all, log, session_pitch, table

from jaxthrow import plots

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


def kane_rows(trials):
    """The 7-DOF arm (Kane) and the 13-DOF model at one frame per real trial (jaxthrow.preview)."""
    from jaxthrow import preview

    rows = []
    for tr in trials:
        p = preview.preview(tr)
        names13 = list(p.model.dof_names)
        names7 = list(p.arm.dof_names)
        t_ms = 1e3 * (p.frame - p.peak_frame) / tr.rate
        g = lambda names, x, d: f"{x[names.index(d)]:+.0f}" if d in names else "-"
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
        log("7-DOF Kane arm at one frame per real trial (jaxthrow.preview) ...")
        lines += [
            "## The 7-DOF arm (Kane) against the 13-DOF model at one frame",
            "",
            (
                "`jaxthrow.preview.preview`: its own provisional filter (20 Hz) and IK, the frame 20 ms before the "
                "peak MP speed; 13-DOF torques vs the 7-DOF arm's torques about its joint axes (N m); clinical "
                "moments 13-DOF / 7-DOF; the last column checks Kane against RNEA on the arm."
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
