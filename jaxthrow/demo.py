"""``jaxthrow demo`` (what ``make demo`` runs): the whole pipeline on the embedded synthetic fastball.

The synthetic pitch (:mod:`jaxthrow.synthetic`, on :func:`jaxthrow.synthetic.lab_model`: the seven virtual
markers and Driveline's lab markers) is sampled as a lab records it (markers at 360 Hz, as the bundled
pitches, with 1 mm Gaussian noise and 2 mm of skin motion on the lab markers), analysed by
:func:`jaxthrow.analyze` with :data:`CONFIG` — the default configuration, given the subject's body mass —
and written to ``out/demo/`` (:func:`jaxthrow.report.write`): results, figures and ``report.md``, whose first
section compares the pipeline with the pitch's exact ground truth.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path
from typing import TextIO

import jax
import jax.numpy as jnp
import numpy as np

from . import report
from .analysis.config import Config
from .analysis.pipeline import analyze, clinical_moments
from .throwing.models import release_ball
from .throwing.synthetic import lab_mapping, lab_model, sample_markers, synthetic_pitch

RATE_HZ = 360.0
NOISE_MM = 1.0
SKIN_MM = 2.0
# The default configuration (Driveline's marker names with their lab markers, residual-analysis cutoffs on the
# markers, per-frame IK after the subject calibration, 2000 Hz, de Leva) for what a lab knows of this trial: a
# right-hander (it has no left-arm markers to tell by) of 88 kg, released at the time in its metadata. Its
# mapping, the bundled "driveline", gets RFIN's place on the hand as this lab knows it
# (:func:`jaxthrow.synthetic.lab_mapping`, written into the output folder as ``mapping.toml``).
CONFIG = Config(handedness="right", body_mass_kg=88.0, method="metadata")
ARM_DOFS = ("shoulder_FE", "shoulder_ED", "shoulder_IE", "elbow_EF", "elbow_PS", "wrist_FE", "wrist_UR")
# summary column: (label, unit, compared as an absolute difference rather than relative)
PEAKS = {
    "shoulder_ir_velocity_peak_deg_s": ("shoulder IR velocity peak", "deg/s", False),
    "elbow_extension_velocity_peak_deg_s": ("elbow extension velocity peak", "deg/s", False),
    "shoulder_er_max_deg": ("maximum external rotation", "deg", True),
    "elbow_varus_moment_peak_Nm": ("elbow varus moment peak", "N m", False),
    "shoulder_ir_moment_peak_Nm": ("shoulder IR moment peak", "N m", False),
}


def truth_metrics(pitch, t) -> dict[str, float]:
    """The summary's peaks (:data:`PEAKS`) of the pitch's exact motion and loads at the times ``t`` (s)."""
    model = pitch.model
    q, qd, qdd = (np.asarray(x) for x in pitch.state(jnp.asarray(t)))
    moments = jax.jit(jax.vmap(lambda s, *a: clinical_moments(release_ball(model, s >= 0), *a)))
    m = np.asarray(moments(jnp.asarray(t), q, qd, qdd)).max(0)
    i = model.dof_index
    return {
        "shoulder_ir_velocity_peak_deg_s": float(np.degrees(qd[:, i("shoulder_IE")].max())),
        "elbow_extension_velocity_peak_deg_s": float(np.degrees(-qd[:, i("elbow_EF")].min())),
        "shoulder_er_max_deg": float(np.degrees(-q[:, i("shoulder_IE")].min())),
        "elbow_varus_moment_peak_Nm": float(m[0]),
        "shoulder_ir_moment_peak_Nm": float(m[1]),
    }


def truth_section(pitch, ds, row, window=(-0.2, 0.0), config: Config = CONFIG) -> list[str]:
    """Markdown: the pipeline's torques and peaks (dataset ``ds``, summary ``row``) against the synthetic pitch's
    exact ones."""
    t = ds.time.values
    i = np.rint((t - float(pitch.t[0])) * pitch.rate).astype(int)
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    tau, true = ds.tau.values[sel], np.asarray(pitch.tau)[i][sel]
    qd, qd_true = ds.qd.values, np.asarray(pitch.qd)[i]
    rows, over = [], []
    for d in ARM_DOFS:  # by name: the fit's model may have a DOF the truth's has not (elbow_VV)
        j, k = list(ds.dof.values).index(d), pitch.model.dof_index(d)
        rms = np.sqrt(np.mean(true[:, k] ** 2))
        err = np.sqrt(np.mean((tau[:, j] - true[:, k]) ** 2))
        over += [d] if err > 0.1 * rms else []
        rows.append(
            f"| {d} | {rms:.1f} | {err:.1f} | {100 * err / rms:.1f} % | "
            f"{np.degrees(np.abs(qd_true[:, k]).max()):.0f} | {np.degrees(np.abs(qd[:, j]).max()):.0f} |"
        )
    peaks = []
    for k, v in truth_metrics(pitch, t).items():
        label, unit, absolute = PEAKS[k]
        e = f"{row[k] - v:+.1f} {unit}" if absolute else f"{100 * (row[k] / v - 1):+.1f} %"
        over += [label] if (abs(row[k] - v) > 3.0 if absolute else abs(row[k] / v - 1) > 0.05) else []
        peaks.append(f"| {label} | {v:.0f} {unit} | {row[k]:.0f} {unit} | {e} |")
    method = {
        "frames": "each frame fitted apart",
        "trajectory": "all frames fitted at once, a smoothness prior",
    }
    return [
        "## The pipeline against the ground truth",
        "",
        (
            f"Markers sampled at {RATE_HZ:g} Hz with {NOISE_MM:g} mm noise (and {SKIN_MM:g} mm of skin motion on the "
            f"lab markers); cutoffs `{config.cutoff_hz}`, IK `{config.ik_method}` ({method[config.ik_method]}). "
            f"Torques compared over {1e3 * window[0]:.0f} to {1e3 * window[1]:.0f} ms (RMS), peaks over the "
            "analysed window."
            + (
                " The mapping gives RFIN's place on the hand (this thrower's sits 22 mm off the hand's long axis; "
                "the bundled mapping takes it on the axis, which turns the wrist and reads the moment peaks about "
                "8 points lower)."
                if config.mapping != "driveline"
                else ""
            )
        ),
        "",
        "| DOF | true torque RMS N m | error RMS N m | relative | true peak speed deg/s | pipeline deg/s |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        "| peak | truth | pipeline | error |",
        "|---|---|---|---|",
        *peaks,
        "",
        (
            "Bars (issue 18): each arm DOF's torque error within 10 % of its true RMS, the peaks within 5 % (max ER "
            f"3 deg); {'all met' if not over else 'not met by ' + ', '.join(over)}."
        ),
        "",
    ]


def run(out: str | Path = "out/demo", stream: TextIO | None = None, config: Config = CONFIG) -> list[Path]:
    """Run the demo with ``config`` (default :data:`CONFIG`), write ``out``, print where the files are; returns
    the paths written."""
    stream = sys.stdout if stream is None else stream
    print(
        f"jaxthrow demo: synthetic fastball, markers at {RATE_HZ:g} Hz with {NOISE_MM:g} mm noise",
        file=stream,
    )
    print("(first run: a few minutes, most of it compiling the analysis once)", file=stream)
    pitch = synthetic_pitch(model=lab_model())
    trial = sample_markers(pitch, RATE_HZ, NOISE_MM, skin_mm=SKIN_MM)
    trial = dataclasses.replace(trial, path=Path("synthetic_fastball"))
    print(
        "analysing (filter, resample to 2000 Hz, calibration, IK, dynamics, IAA, decomposition, re-simulation) ...",
        file=stream,
        flush=True,
    )
    with tempfile.TemporaryDirectory() as tmp:  # the mapping is copied into `out` with the results
        if config.mapping == "driveline":
            config = config.replace(mapping=str(lab_mapping(Path(tmp) / "mapping.toml")))
        results = analyze(trial, config)
        print("writing results, figures and the report ...", file=stream, flush=True)
        s = results.summary[0]
        extra = truth_section(pitch, results[0], s, config=config)
        paths = report.write(results, out, extra=extra, title="jaxthrow demo: a synthetic fastball")
    print(
        f"release hand speed {s['release_hand_speed_m_s']:.1f} m/s, shoulder IR velocity peak "
        f"{s['shoulder_ir_velocity_peak_deg_s']:.0f} deg/s, elbow extension peak "
        f"{s['elbow_extension_velocity_peak_deg_s']:.0f} deg/s, marker residual {s['marker_residual_mean_mm']:.1f} mm, "
        f"re-simulation error {s['resimulation_error_max_mm']:.2g} mm",
        file=stream,
    )
    print(f"wrote {len(paths)} files to {Path(out).resolve()}/ ; read {Path(out) / 'report.md'}", file=stream)
    return paths
