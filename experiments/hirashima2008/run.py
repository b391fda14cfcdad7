"""Hirashima et al. (2008) on the synthetic fastball and the three bundled Driveline pitches.

Figures 4-10 (per-DOF induced accelerations and the decomposition of the velocity-dependent torque), Table 1
(mean inverse-kinematics marker residual), Table 2 (forward re-simulation marker error at release), the
paper's findings (:func:`jaxthrow.report.findings`) and the peak shoulder-IR / elbow-extension velocities
against Driveline's own metrics. Writes the figures into ``--out`` (default ``output/`` beside this file)
and ``RESULTS.md`` beside this file.

Run from the repository root: ``.venv/bin/python experiments/hirashima2008/run.py``
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import numpy as np
from common import analyse_all, driveline_metrics, log, pct, session_pitch, table, truth_peaks

from jaxthrow import plots, report

# Figs. 4-9 of the paper, by DOF (Fig. 7 is the shoulder's horizontal flexion), then Fig. 10.
FIG_DOFS = {"trunk_FB": 4, "trunk_LR": 5, "shoulder_IE": 6, "shoulder_FE": 7, "elbow_EF": 8, "wrist_FE": 9}
MARKERS = ("T-LOW", "T-UP", "SHO", "ELB", "WR-U", "WR-R", "MP")  # the paper's column order
PAPER_TABLE1 = (1.11, 6.30, 5.22, 6.19, 3.12, 2.72, 3.21)  # average over subjects A-F
PAPER_TABLE1_RANGE = (
    (0.62, 2.14),
    (3.85, 9.23),
    (4.12, 7.49),
    (4.21, 7.95),
    (2.25, 4.02),
    (2.09, 3.38),
    (2.46, 3.94),
)
PAPER_TABLE2 = (2.41, 1.35, 1.35, 2.05, 4.82, 5.82, 4.01)
SHORT = (
    "trunk forward",
    "trunk leftward",
    "shoulder IR",
    "elbow ext. by V",
    "wrist flex. by V",
    "B0, B1 early / Bg2 late",
    "elbow torque reversal",
)


def rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path, start)).as_posix()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "output", help="folder for figures and results")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)

    pitch, rs, rr, trials, bsip, notes = analyse_all()
    datasets = list(rs.datasets) + list(rr.datasets)
    names = [ds.attrs["trial"] for ds in datasets]
    short = ["synthetic"] + [session_pitch(ds, trials) or ds.attrs["trial"] for ds in rr.datasets]
    rs.save(out / "synthetic")
    rr.save(out / "real")

    log("drawing figures ...")
    figs: dict[str, list[Path]] = {}
    for ds, s in zip(datasets, short):
        figs[s] = plots.save_figures(ds, out / "figures" / s, dofs=list(FIG_DOFS))

    # Table 1 and Table 2, in the paper's marker order
    t1, t2 = [], []
    for ds, s in zip(datasets, short):
        r = ds.marker_residual_mm.mean("time")
        e = ds.resimulation_error_mm
        t1.append([s, *(f"{float(r.sel(marker=m)):.2f}" for m in MARKERS), f"{float(r.mean()):.2f}"])
        t2.append([s, *(f"{float(e.sel(marker=m)):.1e}" for m in MARKERS), f"{float(e.max()):.1e}"])
    t1.append(["paper, average of 6", *(f"{v:.2f}" for v in PAPER_TABLE1), f"{np.mean(PAPER_TABLE1):.2f}"])
    t1.append(["paper, range", *(f"{a:.2f}-{b:.2f}" for a, b in PAPER_TABLE1_RANGE), ""])
    t2.append(["paper, average of 6", *(f"{v:.2f}" for v in PAPER_TABLE2), f"{max(PAPER_TABLE2):.2f}"])

    # findings
    found = {s: report.findings(ds) for ds, s in zip(datasets, short)}
    claims = [f.claim for f in next(iter(found.values()))]
    ftab = [[c, *("yes" if found[s][i].holds else "**no**" for s in short)] for i, c in enumerate(claims)]
    evidence = []
    for i, c in enumerate(claims):
        evidence += [f"- **{c}**"] + [
            f"  - {s}: {'holds' if found[s][i].holds else 'does not hold'} — {found[s][i].evidence}"
            for s in short
        ]

    # diagnostic: elbow extension integrated to its own peak (as the paper does for the trunk)
    etab = []
    for ds, s in zip(datasets, short):
        t = ds.time.values
        qd = np.degrees(ds.qd.sel(dof="elbow_EF").values)
        k0 = (t >= -0.2 - 1e-9) & (t <= 0.0 + 1e-9)
        kp = int(np.argmin(np.where(k0, qd, np.inf)))
        k = (t >= -0.2 - 1e-9) & (t <= t[kp] + 1e-9)
        ia = np.degrees(np.trapezoid(ds.induced_acceleration.sel(dof="elbow_EF").values[k], t[k], axis=0))
        src = list(ds.source.values)
        top = np.argsort(ia)[:3]
        etab.append(
            [
                s,
                f"{qd[int(np.argmin(np.abs(t)))]:+.0f}",
                f"{qd[kp]:+.0f} at {1e3 * t[kp]:+.0f} ms",
                ", ".join(f"{src[i]} {ia[i]:+.0f}" for i in top),
                f"{ia[src.index('V')]:+.0f}",
            ]
        )

    # peak velocities against Driveline (real) and the exact motion (synthetic)
    poi = driveline_metrics()
    vtab = []
    for _ds, s, row in zip(datasets, short, rs.summary + rr.summary):
        ir, ext = row["shoulder_ir_velocity_peak_deg_s"], row["elbow_extension_velocity_peak_deg_s"]
        if s == "synthetic":
            ref, label = truth_peaks(pitch), "exact motion"
            rir, rext = ref["ir"], ref["ext"]
        else:
            p, label = poi.get(s), "Driveline"
            if p is None:
                vtab.append([s, f"{ir:.0f}", "n/a", "", f"{ext:.0f}", "n/a", ""])
                continue
            rir, rext = (
                float(p["max_shoulder_internal_rotational_velo"]),
                float(p["max_elbow_extension_velo"]),
            )
        vtab.append(
            [
                f"{s} ({label})",
                f"{ir:.0f} ({row['shoulder_ir_velocity_peak_time_ms']:+.0f} ms)",
                f"{rir:.0f}",
                pct(ir, rir),
                f"{ext:.0f} ({row['elbow_extension_velocity_peak_time_ms']:+.0f} ms)",
                f"{rext:.0f}",
                pct(ext, rext),
            ]
        )
    ktab = []
    for s, row in zip(short[1:], rr.summary):
        p = poi.get(s)
        if p is None:
            continue
        ktab.append(
            [
                s,
                p["pitch_speed_mph"],
                f"{row['release_hand_speed_m_s']:.1f}",
                f"{row['shoulder_er_max_deg']:.0f}",
                f"{float(p['max_shoulder_external_rotation']):.0f}",
                f"{row['elbow_varus_moment_peak_Nm']:.0f}",
                f"{float(p['elbow_varus_moment']):.0f}",
                f"{row['shoulder_ir_moment_peak_Nm']:.0f}",
                f"{float(p['shoulder_internal_rotation_moment']):.0f}",
            ]
        )

    md = HERE / "RESULTS.md"
    f0 = figs["synthetic"]
    f1 = figs[short[1]] if len(short) > 1 else f0
    fig = lambda fs, stem: next(p for p in fs if p.stem == stem)
    lines = [
        "# Hirashima et al. (2008) reproduced",
        "",
        "Generated by `experiments/hirashima2008/run.py`; do not edit by hand.",
        "",
        (
            f"Trials: the synthetic fastball (`jaxthrow.synthetic`, 88 kg right-hander, markers sampled at 200 Hz "
            f"with 1 mm noise, release from its metadata) and {len(rr.datasets)} bundled Driveline pitches "
            "(360 Hz C3D, default configuration: Driveline mapping, handedness auto, body mass from metadata, "
            "residual-analysis cutoffs, release = peak MP speed + 7 ms). Segment parameters: "
            f"`bsip='{bsip}'`{' (Ae et al. 1992, as in the paper)' if bsip == 'ae1992' else ''}. "
            f"Trials in order: {', '.join(f'`{n}`' for n in names)}."
        ),
        "",
        *(f"> {n}" for n in notes),
        "",
        "## The paper's findings",
        "",
        *table(ftab, ["finding", *short]),
        "",
        (
            "The numbers behind each entry (`jaxthrow.report.findings`; contributions are the induced accelerations "
            "integrated from -200 ms to release, trunk to its peak speed; deg/s, trunk_FB m/s):"
        ),
        "",
        *evidence,
        "",
        (
            "Diagnostic for the elbow: its velocity at release, and the contributions integrated from -200 ms to the "
            "elbow's own peak extension velocity before release (as the paper does for the trunk), deg/s, "
            "extension negative:"
        ),
        "",
        *table(
            etab,
            [
                "trial",
                "elbow_EF velocity at release",
                "peak extension (to release)",
                "largest extension contributions to the peak",
                "V",
            ],
        ),
        "",
        "## Peak velocities against Driveline",
        "",
        (
            "Peak over the analysed window (-250 to +50 ms); time of the peak from release in brackets. "
            "Synthetic: against the exact motion."
        ),
        "",
        *table(
            vtab,
            [
                "trial",
                "shoulder IR deg/s (ours)",
                "reference",
                "diff.",
                "elbow ext. deg/s (ours)",
                "reference",
                "diff.",
            ],
        ),
        "",
        "Other Driveline metrics, for context:",
        "",
        *table(
            ktab,
            [
                "trial",
                "pitch speed mph",
                "our hand speed at release m/s",
                "max ER deg (ours)",
                "Driveline",
                "elbow varus N m (ours)",
                "Driveline",
                "shoulder IR moment N m (ours)",
                "Driveline",
            ],
        ),
        "",
        "## Table 1: mean marker residual of the inverse kinematics (mm)",
        "",
        *table(t1, ["trial", *MARKERS, "all"]),
        "",
        "## Table 2: forward re-simulation marker error at release (mm)",
        "",
        (
            "Forward dynamics from -150 ms with the inverse-dynamics torques, markers at release vs the IK "
            "kinematics (paper: Runge-Kutta, 0.25 ms step; 1.35-5.82 mm on average per marker, 10.53 mm worst)."
        ),
        "",
        *table(t2, ["trial", *MARKERS, "max"]),
        "",
        "## Figures",
        "",
        (
            f"Per trial in `{rel(out / 'figures', HERE)}/<trial>/`: `dof_<DOF>.png` (Fig. 4 trunk_FB, 5 trunk_LR, "
            "6 shoulder_IE, 7 shoulder_FE, 8 elbow_EF, 9 wrist_FE), `decomposition.png` (Fig. 10), plus "
            "`joint_torques.png` and `residuals.png`."
        ),
        "",
        f"![synthetic elbow (Fig. 8)]({rel(fig(f0, 'dof_elbow_EF'), HERE)})",
        "",
        f"![synthetic decomposition (Fig. 10)]({rel(fig(f0, 'decomposition'), HERE)})",
        "",
        f"![{short[1]} elbow (Fig. 8)]({rel(fig(f1, 'dof_elbow_EF'), HERE)})",
        "",
        f"![{short[1]} shoulder IR (Fig. 6)]({rel(fig(f1, 'dof_shoulder_IE'), HERE)})",
        "",
        f"![{short[1]} decomposition (Fig. 10)]({rel(fig(f1, 'decomposition'), HERE)})",
        "",
    ]
    notes_file = HERE / "NOTES.md"
    if notes_file.exists():
        lines += notes_file.read_text().splitlines() + [""]
    md.write_text("\n".join(lines) + "\n")
    log(f"wrote {md} and {sum(map(len, figs.values()))} figures under {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
