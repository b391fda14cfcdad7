"""Marker trajectories from text files: TRC (OpenSim / Motion Analysis) and a simple CSV.

Both return the same :class:`~jaxthrow.io.c3d.Trial` as :func:`~jaxthrow.io.c3d.read_c3d`: metres,
labels without subject prefixes, gaps as NaN listed by :meth:`Trial.gaps`.

TRC (tab-separated): line 1 ``PathFileType 4 (X/Y/Z) name``; line 2 the keys ``DataRate CameraRate
NumFrames NumMarkers Units ...`` and line 3 their values; line 4 ``Frame# Time`` and the marker names
(each followed by two empty cells); line 5 ``X1 Y1 Z1 X2 ...``; then one row per frame, ``Frame# Time
x y z ...``. Blank lines are skipped. ``Units`` (m, cm or mm) is converted to metres; a ``units=``
argument overrides it, and ``default_units=`` (the mapping's ``meta.units``) serves a header without one.

CSV (comma-separated, one header row): a ``time`` column (s), an optional ``frame`` column (ignored),
and three columns per marker named ``<marker>_x``, ``<marker>_y``, ``<marker>_z`` (``.x``/``.X`` and
``_X`` also accepted). The rate is ``1 / median time step`` unless given.

In both, an empty or non-numeric coordinate (or a non-finite one, or a marker at exactly (0, 0, 0))
is a gap: NaN in the whole sample, counted in the trial's ``notes``. Time must increase strictly
and evenly (within 1 % of the sampling interval); the trial's own ``time`` counts from its first frame.
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

import numpy as np

from ..throwing.trial import UNITS, Trial
from .c3d import strip_prefixes

_AXIS = re.compile(r"^(.+)[_.]([xyzXYZ])$")


def _number(cell: str) -> float:
    try:
        return float(cell)
    except ValueError:
        return np.nan


def _unit(path: Path, units: str | None, source: str) -> float:
    if units is None or units.strip().lower() not in UNITS:
        raise ValueError(f"{path}: {source} is {units!r}, expected one of {', '.join(UNITS)}")
    return UNITS[units.strip().lower()]


def _trial(path, labels, rows, lines, units, scale, rate, notes) -> Trial:
    """The :class:`Trial` from rows ``(time, x1, y1, z1, ...)`` read from ``lines`` (1-based line numbers)."""
    data = np.array(rows, dtype=np.float64).reshape(len(rows), -1)
    if data.shape[0] < 2:
        raise ValueError(f"{path}: {data.shape[0]} frames of data, expected at least 2")
    t = data[:, 0]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ValueError(f"{path}: line {lines[bad[0]]} (frame {bad[0]}): time is missing or not a number")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(
            f"{path}: time does not increase at frame {k} (line {lines[k]}): {t[k]} s after {t[k - 1]} s"
        )
    if rate is None:
        rate = 1.0 / float(np.median(step))
    if not rate > 0:
        raise ValueError(f"{path}: rate {rate} Hz, expected > 0")
    bad = np.flatnonzero(np.abs(step * rate - 1.0) > 0.01)
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(
            f"{path}: time step {step[k - 1]:.6g} s before frame {k} (line {lines[k]}), expected "
            f"1/{rate:g} Hz (evenly sampled; fill dropped frames first)"
        )
    if t[0] != 0:
        notes.append(f"file time starts at {t[0]:g} s; Trial.time counts from the first frame")

    xyz = data[:, 1:].reshape(len(rows), len(labels), 3) * scale
    gap = ~np.isfinite(xyz).all(axis=2) | np.all(xyz == 0.0, axis=2)
    if gap.any():
        notes.append(f"{int(gap.sum())} missing, non-numeric or (0, 0, 0) marker samples read as gaps (NaN)")
    xyz[gap] = np.nan
    xyz.flags.writeable = False
    dup = sorted({s for s in labels if labels.count(s) > 1})
    if dup or "" in labels:
        raise ValueError(f"{path}: marker labels {labels}, expected distinct non-empty names")
    return Trial(
        path=path, labels=tuple(labels), markers=xyz, rate=float(rate), units=units, notes=tuple(notes)
    )


def read_trc(path: str | os.PathLike, units: str | None = None, default_units: str | None = None) -> Trial:
    """Read a TRC file into a :class:`Trial` (metres; format in the module docstring).

    ``units`` (m, cm, mm) overrides the header's ``Units``; ``default_units`` is taken where the header has
    none (the header wins over it, as a C3D's ``POINT:UNITS`` does). ``ValueError`` naming the file (and the
    line or frame) for: a missing file, a header that is not TRC, a bad ``DataRate``, unknown units,
    a marker-name count other than ``NumMarkers``, a ragged row, fewer or more rows than
    ``NumFrames`` (a truncated file), and time that is missing or does not increase evenly.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    lines = path.read_text().splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise ValueError(f"{path}: not a TRC file (expected 5 header lines, the first 'PathFileType ...')")
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    header = dict(zip((k.strip() for k in keys), (v.strip() for v in values)))
    for key in ("DataRate", "NumFrames", "NumMarkers"):
        if key not in header:
            raise ValueError(f"{path}: line 2 has no {key!r}, expected the TRC header keys")
    notes = []
    if units is None and not header.get("Units") and default_units is not None:
        units = default_units
        scale = _unit(path, units, "units")
        notes.append(f"no Units in the header; read as {units} (the mapping's or the configuration's units)")
    elif units is None:
        units = header.get("Units")
        scale = _unit(path, units, "the header's Units (line 3)")
    else:
        scale = _unit(path, units, "units")
        notes.append(f"units {units} given; header's Units {header.get('Units')!r} ignored")
    if units.strip().lower() != "m":
        notes.append(f"converted {units} to m")
    try:
        rate, n_frames, n_markers = (
            float(header["DataRate"]),
            int(header["NumFrames"]),
            int(header["NumMarkers"]),
        )
    except ValueError:
        raise ValueError(f"{path}: line 3 DataRate/NumFrames/NumMarkers not numbers: {lines[2]!r}") from None

    names, stripped = strip_prefixes([s for s in lines[3].split("\t")[2:] if s.strip()])
    names = list(names)
    notes += stripped
    if len(names) != n_markers:
        raise ValueError(f"{path}: line 4 names {len(names)} markers, expected NumMarkers = {n_markers}")
    width = 2 + 3 * n_markers
    rows, where = [], []
    for i, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = line.split("\t")
        if len(cells) > width and not any(c.strip() for c in cells[width:]):
            cells = cells[:width]  # trailing tabs
        if len(cells) != width:
            raise ValueError(
                f"{path}: line {i} has {len(cells)} values, expected {width} (Frame#, Time, x y z for "
                f"{n_markers} markers); ragged row or truncated file"
            )
        rows.append([_number(c) for c in cells[1:]])
        where.append(i)
    if len(rows) != n_frames:
        raise ValueError(
            f"{path}: {len(rows)} data rows (last at line {where[-1] if where else 5}), expected "
            f"NumFrames = {n_frames}; truncated file?"
        )
    return _trial(path, names, rows, where, units.strip(), scale, rate, notes)


def read_csv_markers(path: str | os.PathLike, rate: float | None = None, units: str = "m") -> Trial:
    """Read a CSV of marker trajectories into a :class:`Trial` (columns in the module docstring).

    ``rate`` (Hz) defaults to ``1 / median time step``; ``units`` (m, cm, mm) is that of the
    coordinates. ``ValueError`` naming the file (and the line, frame or column) for: a missing file,
    no ``time`` column, a column that is not ``<marker>_x/_y/_z``, a marker without all three axes,
    unknown units, a ragged row, and time that is missing or does not increase evenly.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    scale = _unit(path, units, "units")
    with open(path, newline="") as f:
        table = list(csv.reader(f))
    if not table:
        raise ValueError(f"{path}: empty file, expected a header row")
    head = [s.strip() for s in table[0]]
    lower = [s.lower() for s in head]
    if "time" not in lower:
        raise ValueError(f"{path}: no 'time' column in the header (line 1), expected time, <marker>_x, ...")
    cols: dict[str, dict[str, int]] = {}
    for j, s in enumerate(head):
        if lower[j] in ("time", "frame"):
            continue
        m = _AXIS.match(s)
        if not m:
            raise ValueError(f"{path}: column {j + 1} {s!r} (line 1), expected <marker>_x, _y or _z")
        cols.setdefault(m.group(1), {})[m.group(2).lower()] = j
    for name, axes in cols.items():
        if sorted(axes) != ["x", "y", "z"]:
            raise ValueError(f"{path}: marker {name!r} has columns for {sorted(axes)}, expected x, y and z")
    order = [lower.index("time")] + [cols[n][a] for n in cols for a in "xyz"]
    rows, where = [], []
    for i, cells in enumerate(table[1:], start=2):
        if not any(c.strip() for c in cells):
            continue
        if len(cells) != len(head):
            raise ValueError(
                f"{path}: line {i} has {len(cells)} values, expected {len(head)} (one per header column); "
                "ragged row or truncated file"
            )
        rows.append([_number(cells[j]) for j in order])
        where.append(i)
    labels, notes = strip_prefixes(list(cols))
    if len(set(labels)) == len(labels):  # else the names stay as they are, prefixes and all
        cols = dict(zip(labels, cols.values()))
    else:
        notes = []
    notes += [] if units == "m" else [f"converted {units} to m"]
    return _trial(path, list(cols), rows, where, units, scale, rate, notes)
