"""A results folder for people: the saved results, figures per trial, and a Markdown report.

:func:`write` saves :class:`jaxthrow.results.Results` (``results.nc``, ``summary.csv``, ``config.toml``), draws
every trial's figures into ``figures/<trial>/`` (:func:`jaxthrow.plots.save_figures`) and writes ``report.md``:
the summary table, each trial's fit, re-simulation check, integrated contributions and whether the paper's
findings hold (:func:`findings`). :func:`regenerate` redraws a saved folder from its ``results.nc`` alone.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np
import xarray as xr

from . import plots
from .analysis.results import Results, load, read_as

DEG = 180.0 / np.pi
KEY_DOFS = ("trunk_FB", "trunk_LR", "shoulder_IE", "elbow_EF", "wrist_FE")
PAPER_DOFS = ("trunk_FB", "trunk_LR", "shoulder_IE", "shoulder_FE", "elbow_EF", "wrist_FE")  # Figs. 4-9


class Finding(NamedTuple):
    """One of the paper's findings, checked on one trial: ``claim``, ``holds``, and the numbers behind it."""

    claim: str
    holds: bool
    evidence: str


def _fmt_sources(ds: xr.Dataset, dof: str, n: int = 3, sign: float = 1.0) -> str:
    linear = plots.is_translation(dof, ds)
    c = ds.contribution.sel(dof=dof).values * (1.0 if linear else DEG)
    unit = "m/s" if linear else "deg/s"
    order = np.argsort(-sign * c)[:n]
    return ", ".join(f"{ds.source.values[i]} {c[i]:+.3g}" for i in order) + f" {unit}"


def _component_window(ds: xr.Dataset, dof: str, start: float, stop: float) -> np.ndarray:
    t = ds.time.values
    k = (t >= start - 1e-9) & (t <= stop + 1e-9)
    return np.trapezoid(ds.component_acceleration.sel(dof=dof).values[k], t[k], axis=0) * DEG


def findings(ds: xr.Dataset) -> list[Finding]:
    """The paper's findings (Hirashima et al. 2008, Sections 3-4) checked on one trial's results."""
    out = []
    sources = list(ds.source.values)
    for dof, what in (
        ("trunk_FB", "trunk forward motion"),
        ("trunk_LR", "trunk leftward rotation"),
        ("shoulder_IE", "shoulder internal rotation"),
    ):
        c = ds.contribution.sel(dof=dof).values
        top = sources[int(np.argmax(c))]
        out.append(
            Finding(
                f"{what} is accelerated mainly by its own torque",
                top == dof,
                f"largest positive contributions: {_fmt_sources(ds, dof)}",
            )
        )
    c = ds.contribution.sel(dof="elbow_EF").values  # extension is negative elbow_EF
    out.append(
        Finding(
            "elbow extension is accelerated mainly by the velocity-dependent torque V",
            sources[int(np.argmin(c))] == "V",
            f"largest extension contributions: {_fmt_sources(ds, 'elbow_EF', sign=-1.0)}",
        )
    )
    c = ds.contribution.sel(dof="wrist_FE").values
    out.append(
        Finding(
            "wrist flexion is accelerated mainly by the velocity-dependent torque V",
            sources[int(np.argmax(c))] == "V",
            f"largest flexion contributions: {_fmt_sources(ds, 'wrist_FE')}",
        )
    )
    names = list(ds.component.values)
    start = float(ds.attrs.get("integral_start_s", -0.2))
    early, late = (
        _component_window(ds, "elbow_EF", start, -0.05),
        _component_window(ds, "elbow_EF", -0.05, 0.0),
    )
    e2 = [names[i] for i in np.argsort(early)[:2]]
    l1 = names[int(np.argmin(late))]
    out.append(
        Finding(
            "B0 and B1 drive early elbow extension (to -50 ms), Bg2 later (-50 to 0 ms)",
            set(e2) == {"B0", "B1"} and l1 == "Bg2",
            f"extension by components, {1e3 * start:.0f} to -50 ms: "
            + ", ".join(f"{names[i]} {early[i]:+.0f}" for i in np.argsort(early)[:3])
            + "; -50 to 0 ms: "
            + ", ".join(f"{names[i]} {late[i]:+.0f}" for i in np.argsort(late)[:3])
            + " deg/s",
        )
    )
    t, tau = ds.time.values, ds.tau.sel(dof="elbow_EF").values
    before = (t >= start) & (t <= 0.0)
    ext = before & (tau < 0)
    last_ext = t[ext].max() if ext.any() else np.nan
    final = (t >= -0.010) & (t <= 0.0)
    holds = bool(ext.any() and np.all(tau[final] > 0))
    out.append(
        Finding(
            "the elbow torque reverses from extension to flexion before release",
            holds,
            f"last extension torque at {1e3 * last_ext:.1f} ms; elbow_EF torque over the last 10 ms "
            f"{tau[final].min():+.1f} to {tau[final].max():+.1f} N m (flexion positive)",
        )
    )
    return out


def contributions(ds: xr.Dataset, dof: str, n: int = 4) -> tuple[list[tuple[str, float]], float, float]:
    """The integrated contributions to ``dof``'s velocity (deg/s; m/s for a translation), ranked by magnitude:
    the ``n`` largest ``(source, value)``, the net total over all 15 sources and the change in the DOF's
    velocity over the same window (``contribution`` sums the induced accelerations, which sum to ``qdd``: the net
    equals the change, to the integration's round-off)."""
    scale = 1.0 if plots.is_translation(dof, ds) else DEG
    c = scale * ds.contribution.sel(dof=dof).values
    order = np.argsort(-np.abs(c), kind="stable")[:n]
    t0, t1 = plots.analysis_window(ds, dof)
    qd = scale * ds.qd.sel(dof=dof).values
    t = ds.time.values
    change = float(np.interp(t1, t, qd) - np.interp(t0, t, qd))
    return [(str(ds.source.values[i]), float(c[i])) for i in order], float(np.sum(c)), change


def _contribution_rows(ds: xr.Dataset) -> list[list[str]]:
    rows = []
    for d in KEY_DOFS:
        top, net, change = contributions(ds, d)
        linear = plots.is_translation(d, ds)
        unit, fmt = ("m/s", "+.3g") if linear else ("deg/s", "+.0f")
        pos, neg = plots.SIGNS[d]
        rows.append(
            [
                d,
                f"+ {pos}, − {neg}",
                ", ".join(f"{plots.source_label(k, ds)} {v:{fmt}}" for k, v in top),
                f"{net:{fmt}} {unit}",
                f"{change:{fmt}} {unit}",
            ]
        )
    return rows


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + [
        "| " + " | ".join(r) + " |" for r in rows
    ]


def trial_section(ds: xr.Dataset, figures: list[Path], folder: Path) -> list[str]:
    """The report's section on one trial."""
    name = ds.attrs["trial"]
    r = ds.marker_residual_mm.values
    lines = [f"## {name}", ""]
    notes = read_as(ds)
    if notes:
        lines += ["Read as:", ""] + [f"- {n}" for n in notes] + [""]
    lines += [
        (
            f"Source `{ds.attrs['source_file']}`, {ds.attrs['handedness']}-handed"
            f"{' (mirrored)' if ds.attrs['handedness'] == 'left' else ''}, "
            f"body mass {ds.attrs['body_mass_kg']:.1f} kg; "
            f"release at {ds.attrs['release_time_s']:.4f} s in the file."
        ),
        "",
        (
            f"Filter: {ds.attrs.get('filter', 'markers')}. IK fits the {ds.attrs.get('ik_markers', 'virtual')} "
            "markers (weight 0: measured but not fitted). Marker fit (mm; offsets in the body frame at q = 0, m):"
        ),
        "",
    ]
    w, off = ds.marker_weight.values, ds.marker_offset.values
    lines += _table(
        [
            [
                str(m),
                "-" if np.isnan(ds.cutoff_hz.values[k]) else f"{ds.cutoff_hz.values[k]:.1f}",
                f"{w[k]:g}",
                f"{np.sqrt(np.mean(r[:, k] ** 2)):.1f}",
                f"{r[:, k].max():.1f}",
                f"{ds.resimulation_error_mm.values[k]:.2g}",
                " ".join(f"{v:+.3f}" for v in off[k]),
            ]
            for k, m in enumerate(ds.marker.values)
        ],
        [
            "marker",
            "cutoff Hz",
            "weight",
            "residual RMS",
            "residual max",
            "re-simulation at release",
            "offset",
        ],
    )
    lines += ["", _subject(ds)]
    dl = ds.driveline_metrics.values
    if np.isfinite(dl).all():
        lines += [
            "",
            (
                f"Driveline's conventions from the lab markers (20 Hz, ISB Y-X-Y; `jaxthrow.isb`): shoulder IR "
                f"velocity {dl[0]:.0f} deg/s, elbow extension velocity {dl[1]:.0f} deg/s, max ER {dl[2]:.1f} deg."
            ),
        ]
    start = 1e3 * float(ds.attrs.get("integral_start_s", -0.2))
    lines += [
        "",
        (
            f"Integrated contributions to each DOF's velocity, from {start:.0f} ms to release (trunk: to its "
            "peak speed), the four largest by magnitude; the sign is the DOF's (its column says which way is "
            "+). The net, over all 15 sources (13 generalized forces, V, g), equals the change in velocity over "
            "the window:"
        ),
        "",
    ]
    lines += _table(
        _contribution_rows(ds), ["DOF", "sign", "largest contributions", "net", "velocity change"]
    )
    lines += ["", "The paper's findings on this trial:", ""]
    lines += _table(
        [[f.claim, "yes" if f.holds else "**no**", f.evidence] for f in findings(ds)],
        ["finding", "holds", "numbers"],
    )
    lines += [""] + [f"![{p.stem}]({p.relative_to(folder).as_posix()})" for p in figures] + [""]
    return lines


def _subject(ds: xr.Dataset) -> str:
    """One line on the subject's model: calibrated (lab markers) or from the virtual markers."""
    s, fa, pa = ds.shoulder_position.values, ds.flexion_axis.values, ds.pronation_axis.values
    static = ds.attrs.get("static_file", "")
    how = (
        f"calibrated from static trial {static} in {ds.attrs['calibration_iterations']} steps; the offsets and the "
        "elbow's axes fitted under their priors, the shoulder centre and the lengths the virtual markers': one "
        "pose shows no joint turning"
        if static and ds.attrs.get("ik_markers") == "lab"
        else f"calibrated in {ds.attrs['calibration_iterations']} steps"
        if ds.attrs.get("ik_markers") == "lab"
        else "from the virtual markers"
    )
    varus = ""
    if "elbow_VV" in ds.dof.values:  # the lab-marker fit's third elbow DOF (docs/architecture.md)
        vv = np.degrees(ds.q.sel(dof="elbow_VV").values)
        varus = (
            f" {ds.sizes['dof']} DOFs: the elbow's varus (elbow_VV) moves {vv.min():+.1f} to {vv.max():+.1f} deg "
            "about the carrying angle."
        )
    return (
        f"Subject model ({how}): shoulder centre ({', '.join(f'{1e3 * v:.0f}' for v in s)}) mm in the trunk frame, "
        f"upper arm {1e3 * float(ds.upper_arm_length):.0f} mm, forearm {1e3 * float(ds.forearm_length):.0f} mm, "
        f"carrying angle {np.degrees(float(ds.carrying_angle)):.1f} deg, flexion axis tilted "
        f"{np.degrees(np.arccos(min(1.0, abs(fa[2])))):.1f} deg and pronation axis "
        f"{np.degrees(np.arccos(min(1.0, abs(pa[1])))):.1f} deg from the model's.{varus}"
    )


SUMMARY_SHOWN = {
    "trial": "trial",
    "release_hand_speed_m_s": "hand speed at release m/s",
    "shoulder_ir_velocity_peak_deg_s": "shoulder IR velocity peak deg/s",
    "elbow_extension_velocity_peak_deg_s": "elbow ext. velocity peak deg/s",
    "shoulder_er_max_deg": "max ER deg",
    "elbow_varus_moment_peak_Nm": "elbow varus peak N m",
    "shoulder_ir_moment_peak_Nm": "shoulder IR moment peak N m",
    "marker_residual_mean_mm": "residual mean mm",
    "resimulation_error_max_mm": "re-sim. error max mm",
}


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "trial"


def write(
    results: Results,
    folder: str | os.PathLike,
    figures: bool = True,
    extra: list[str] = (),
    title: str | None = None,
    save: bool = True,
    dofs=PAPER_DOFS,
) -> list[Path]:
    """Save ``results`` (unless ``save`` is false) and write the figures and ``report.md`` into ``folder``;
    returns the files written. ``dofs``: those drawn as the paper's Figs. 4-9 (``None``: all 13). ``extra``:
    Markdown lines added after the summary (e.g. the demo's comparison with the ground truth). ``title``
    (default: the results' own, else "jaxthrow analysis") is kept in ``results.nc`` for :func:`regenerate`."""
    folder = Path(folder)
    if title is not None:
        results.title = title
    title = results.title or "jaxthrow analysis"
    paths = results.save(folder) if save else []
    lines = [
        f"# {title}",
        "",
        (
            f"{len(results.datasets)} trial(s); configuration in `config.toml`, every array "
            "in `results.nc` (NetCDF, xarray), one row per trial in `summary.csv`."
        ),
        "",
    ]
    if results.failures:
        lines += ["Failed trials:", ""] + [f"- `{k}`: {v}" for k, v in results.failures.items()] + [""]
    rows = [
        [f"{v:.1f}" if isinstance(v, float) else str(v) for k, v in row.items() if k in SUMMARY_SHOWN]
        for row in results.summary
    ]
    lines += _table(rows, list(SUMMARY_SHOWN.values())) + [""] + list(extra)
    for ds in results.datasets:
        figs = (
            plots.save_figures(ds, folder / "figures" / _safe(ds.attrs["trial"]), dofs=dofs)
            if figures
            else []
        )
        paths += figs
        lines += trial_section(ds, figs, folder)
    (folder / "report.md").write_text("\n".join(lines) + "\n")
    return paths + [folder / "report.md"]


def regenerate(folder: str | os.PathLike) -> list[Path]:
    """Redraw the figures and the report of a saved results folder from its ``results.nc`` and config (with the
    title it was written with)."""
    return write(load(folder), folder, save=False)
