"""Shared by the paper experiments: the four trials (the synthetic fastball and the three bundled Driveline
pitches), analysed with the Ae et al. (1992) segment parameters as in Hirashima et al. (2008)."""

from __future__ import annotations

import csv
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

import jaxthrow
from jaxthrow.io import bundled_trials
from jaxthrow.throwing.synthetic import sample_markers, synthetic_pitch

BSIP = "ae1992"
SYNTHETIC_CONFIG = jaxthrow.Config(
    mapping="virtual", handedness="right", body_mass_kg=88.0, method="metadata"
)
REAL_CONFIG = jaxthrow.Config()
POI = Path(jaxthrow.__file__).parent / "data" / "driveline" / "poi_metrics.csv"


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def with_bsip(config: jaxthrow.Config, bsip: str) -> jaxthrow.Config:
    return dataclasses.replace(config, bsip=bsip)


def analyse_all(bsip: str = BSIP):
    """``(pitch, synthetic Results, real Results, trials, bsip used, notes)``: the synthetic fastball (markers
    at 200 Hz, 1 mm noise) and the bundled real pitches, one :func:`jaxthrow.analyze_many` call per config.
    Falls back to de Leva (with a note) if the Ae 1992 table is refused."""
    notes = []
    pitch = synthetic_pitch()
    synth = dataclasses.replace(
        sample_markers(pitch, rate=200.0, noise_mm=1.0), path=Path("synthetic_fastball")
    )
    real = [jaxthrow.read_c3d(p) for p in bundled_trials()]
    try:
        log(f"analysing the synthetic pitch (bsip={bsip}) ...")
        rs = jaxthrow.analyze_many([synth], with_bsip(SYNTHETIC_CONFIG, bsip))
        if rs.failures:
            raise ValueError(next(iter(rs.failures.values())))
    except ValueError as e:
        if bsip == "de_leva":
            raise
        notes.append(f"`bsip='{bsip}'` raised `{e}`; fell back to de Leva (1996).")
        log(notes[-1])
        bsip = "de_leva"
        rs = jaxthrow.analyze_many([synth], with_bsip(SYNTHETIC_CONFIG, bsip))
    log(f"analysing {len(real)} real pitches (bsip={bsip}) ...")
    rr = jaxthrow.analyze_many(real, with_bsip(REAL_CONFIG, bsip))
    for k, v in rr.failures.items():
        notes.append(f"real trial `{k}` failed: {v}")
    return pitch, rs, rr, [synth] + real, bsip, notes


def driveline_metrics() -> dict[str, dict[str, str]]:
    with open(POI, newline="") as f:
        return {row["session_pitch"]: row for row in csv.DictReader(f)}


def session_pitch(ds, trials) -> str | None:
    for tr in trials:
        if str(tr.path) == ds.attrs["source_file"]:
            return tr.metadata.get("session_pitch")
    return None


def pct(ours: float, theirs: float) -> str:
    return f"{100.0 * (ours - theirs) / theirs:+.0f} %"


def truth_peaks(pitch, window=(-0.25, 0.05)) -> dict[str, float]:
    """Peak shoulder-IR and elbow-extension velocities (deg/s) of the synthetic pitch's exact motion."""
    from jaxthrow.throwing.models import HIRASHIMA_DOFS

    t = np.asarray(pitch.t)
    k = (t >= window[0]) & (t <= window[1])
    qd = np.degrees(np.asarray(pitch.qd))[k]
    return {
        "ir": float(qd[:, HIRASHIMA_DOFS.index("shoulder_IE")].max()),
        "ext": float(-qd[:, HIRASHIMA_DOFS.index("elbow_EF")].min()),
    }


def table(rows, header) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + [
        "| " + " | ".join(map(str, r)) + " |" for r in rows
    ]
