"""Marker trajectories from C3D files (via ``ezc3d``), and the real pitches bundled with jaxthrow.

A :class:`Trial` holds NumPy arrays in SI units; it is read once at the edge and never traced.
Units: ``POINT:UNITS`` of ``m``, ``cm`` or ``mm`` are converted to metres (a file without the
parameter is taken to be in mm, the C3D default, and the trial's ``notes`` say so). Labels lose
any subject prefix (``Subject:RSHO``, ``Skeleton_001_RSHO`` -> ``RSHO``). Gaps (NaN, or a marker at
exactly (0, 0, 0), which is how many systems write a missing sample) become NaN and are listed by
:meth:`Trial.gaps`. Body mass and height come from the bundled Driveline ``metadata.csv`` when the
file's name is listed there (:func:`jaxthrow.metadata.bundled`), else they are ``None``; a table of one's own
is applied by the pipeline (``subject.metadata``, :mod:`jaxthrow.metadata`).
"""

from __future__ import annotations

import os
import re
from importlib import resources
from pathlib import Path

import ezc3d
import numpy as np

from ..throwing import metadata
from ..throwing.trial import UNITS, Trial

_PREFIX = re.compile(r"^(?:.*:)?(?:Skeleton_\d+_)?")


def strip_prefixes(raw) -> tuple[tuple[str, ...], list[str]]:
    """Labels without their subject prefixes (``Subject:RSHO``, ``Skeleton_001_RSHO`` -> ``RSHO``), and the
    note that says which prefixes went (empty if none)."""
    labels = tuple(_PREFIX.sub("", s.strip()) for s in raw)
    gone = sorted({s.strip()[: len(s.strip()) - len(x)] for s, x in zip(raw, labels) if s.strip() != x})
    n = sum(s.strip() != x for s, x in zip(raw, labels))
    return labels, ([f"stripped the prefix {', '.join(map(repr, gone))} from {n} labels"] if n else [])


def driveline_dir() -> Path:
    """The folder of the bundled Driveline OpenBiomechanics pitches (licence notice in its README.md)."""
    return Path(str(resources.files("jaxthrow") / "data" / "driveline"))


def bundled_trials() -> tuple[Path, ...]:
    """Paths of the bundled real pitches (C3D), sorted by name."""
    return tuple(sorted(driveline_dir().glob("*.c3d")))


def read_c3d(path: str | os.PathLike) -> Trial:
    """Read the markers of a C3D file into a :class:`Trial` (metres; see the module docstring).

    Raises ``ValueError`` naming the file for: a missing file, a file ezc3d cannot parse (not a C3D,
    truncated), unknown ``POINT:UNITS``, a non-positive rate, no markers, and empty or duplicate labels.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as e:  # ezc3d raises OSError/RuntimeError with its own wording
        raise ValueError(f"{path}: not a readable C3D file ({e})") from None
    point = c["parameters"]["POINT"]
    rate = float(c["header"]["points"]["frame_rate"])
    if not rate > 0:
        raise ValueError(f"{path}: point rate {rate} Hz, expected > 0")
    xyz = np.asarray(c["data"]["points"][:3], dtype=np.float64).transpose(2, 1, 0)
    if xyz.shape[1] == 0 or xyz.shape[0] == 0:
        raise ValueError(f"{path}: no marker data (shape {xyz.shape}), expected frames x markers")

    notes = []
    if "UNITS" in point and point["UNITS"]["value"]:
        units = str(point["UNITS"]["value"][0]).strip()
    else:
        units = "mm"
        notes.append("POINT:UNITS missing; assumed mm (the C3D default)")
    if units.lower() not in UNITS:
        raise ValueError(f"{path}: POINT:UNITS is {units!r}, expected one of {', '.join(UNITS)}")
    if units.lower() != "m":
        notes.append(f"converted {units} to m")

    raw = [s for key in ("LABELS", "LABELS2", "LABELS3") if key in point for s in point[key]["value"]]
    labels, stripped = strip_prefixes(raw[: xyz.shape[1]])
    notes += stripped
    if len(labels) != xyz.shape[1] or "" in labels:
        raise ValueError(
            f"{path}: {xyz.shape[1]} markers but labels {labels}, expected one non-empty label each"
        )
    dup = sorted({s for s in labels if labels.count(s) > 1})
    if dup:
        raise ValueError(f"{path}: duplicate marker labels after stripping prefixes: {', '.join(dup)}")

    zero = np.all(xyz == 0.0, axis=2)
    if zero.any():
        notes.append(f"{int(zero.sum())} marker samples at exactly (0, 0, 0) treated as gaps")
    xyz = xyz * UNITS[units.lower()]
    xyz[zero] = np.nan
    xyz.flags.writeable = False

    trial = Trial(path=path, labels=labels, markers=xyz, rate=rate, units=units, notes=tuple(notes))
    return metadata.apply(trial, metadata.bundled().find(path))
