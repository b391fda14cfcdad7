"""``jaxthrow demo`` (what ``make demo`` runs): the whole pipeline on the embedded synthetic fastball.

The synthetic pitch (:mod:`jaxthrow.synthetic`) is sampled as a lab would record it (markers at 200 Hz, as
Hirashima et al., with 1 mm Gaussian noise), analysed by :func:`jaxthrow.analyze` with :data:`CONFIG`, and
written to ``out/demo/`` (:func:`jaxthrow.report.write`): results, figures and ``report.md``, whose first
section compares the pipeline with the pitch's exact ground truth.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import TextIO

import numpy as np

from . import report
from .config import Config
from .pipeline import analyze
from .synthetic import sample_markers, synthetic_pitch

RATE_HZ = 200.0
NOISE_MM = 1.0
# Virtual markers by name, a right-hander of 88 kg (the default model), release known (the synthetic trial's
# metadata); IK of the unfiltered markers and the joint angles low-passed at 40 Hz (filtering the markers
# instead, the paper's way, triples the torque errors against the ground truth; jaxthrow.config), 2000 Hz, de Leva.
CONFIG = Config(mapping="virtual", handedness="right", body_mass_kg=88.0, method="metadata", domain="angles",
                cutoff_hz=40.0)  # fmt: skip
ARM_DOFS = ("shoulder_FE", "shoulder_ED", "shoulder_IE", "elbow_EF", "elbow_PS", "wrist_FE", "wrist_UR")


def truth_section(pitch, ds, window=(-0.2, 0.0)) -> list[str]:
    """Markdown: the pipeline against the synthetic pitch's exact torques and peaks."""
    t = ds.time.values
    i = np.rint((t - float(pitch.t[0])) * pitch.rate).astype(int)
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    tau, true = ds.tau.values[sel], np.asarray(pitch.tau)[i][sel]
    qd, qd_true = ds.qd.values, np.asarray(pitch.qd)[i]
    rows = []
    for d in ARM_DOFS:
        j = list(ds.dof.values).index(d)
        rms = np.sqrt(np.mean(true[:, j] ** 2))
        err = np.sqrt(np.mean((tau[:, j] - true[:, j]) ** 2))
        rows.append(f"| {d} | {rms:.1f} | {err:.1f} | {100 * err / rms:.0f} % | "
                    f"{np.degrees(np.abs(qd_true[:, j]).max()):.0f} | {np.degrees(np.abs(qd[:, j]).max()):.0f} |")
    return [
        "## The pipeline against the ground truth",
        "",
        f"Markers sampled at {RATE_HZ:g} Hz with {NOISE_MM:g} mm noise; torques compared over "
        f"{1e3 * window[0]:.0f} to {1e3 * window[1]:.0f} ms (RMS), peak speeds over the analysed window.",
        "",
        "| DOF | true torque RMS N m | error RMS N m | relative | true peak speed deg/s | pipeline deg/s |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        "The synthetic pitch's last 20 ms before release carry most of the torque (its hand speed peaks 8 ms",
        "before release); the 40 Hz low-pass that removes the noise also takes some of that. Filtering the",
        "markers before IK (the paper's way; `filter.domain = \"markers\"`) gives 3 to 6 times these errors.",
        "",
    ]


def run(out: str | Path = "out/demo", stream: TextIO | None = None) -> list[Path]:
    """Run the demo, write ``out``, print where the files are; returns the paths written."""
    stream = sys.stdout if stream is None else stream
    print(f"jaxthrow demo: synthetic fastball, markers at {RATE_HZ:g} Hz with {NOISE_MM:g} mm noise", file=stream)
    print("(first run: ~1 minute, most of it compiling the analysis once)", file=stream)
    pitch = synthetic_pitch()
    trial = dataclasses.replace(sample_markers(pitch, RATE_HZ, NOISE_MM), path=Path("synthetic_fastball"))
    print("analysing (filter, resample to 2000 Hz, IK, dynamics, IAA, decomposition, re-simulation) ...",
          file=stream, flush=True)  # fmt: skip
    results = analyze(trial, CONFIG)
    print("writing results, figures and the report ...", file=stream, flush=True)
    paths = report.write(results, out, extra=truth_section(pitch, results[0]), title="jaxthrow demo: a synthetic fastball")
    s = results.summary[0]
    print(
        f"release hand speed {s['release_hand_speed_m_s']:.1f} m/s, shoulder IR velocity peak "
        f"{s['shoulder_ir_velocity_peak_deg_s']:.0f} deg/s, elbow extension peak "
        f"{s['elbow_extension_velocity_peak_deg_s']:.0f} deg/s, marker residual {s['marker_residual_mean_mm']:.1f} mm, "
        f"re-simulation error {s['resimulation_error_max_mm']:.2g} mm",
        file=stream,
    )
    print(f"wrote {len(paths)} files to {Path(out).resolve()}/ ; read {Path(out) / 'report.md'}", file=stream)
    return paths
