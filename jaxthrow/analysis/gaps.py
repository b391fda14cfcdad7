"""Gaps in the markers of a trial (NumPy, at the edge; never traced): short ones filled, long ones placed.

Only the markers that a mapping reads count (:func:`source_markers`). A gap of at most ``max_frames`` frames with
valid samples on both sides is filled by a not-a-knot cubic spline through the valid samples within
``n // 2 + 5`` frames either side of it (``n``: the gap's length; Vicon Nexus's Woltring fill seeds its spline
the same way). What remains (longer gaps, and gaps at the start or end of the file) matters only inside the
analysis window: :func:`place_gaps` refuses the trial naming the marker and frames if one falls inside it,
else cuts the trial to the gap-free span around it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline

from ..throwing.mapping import MarkerMapping
from ..throwing.trial import Gap, Trial

MARGIN_S = 0.02  # s: room kept around the window for the release estimate and the splines' support


def source_markers(mapping: MarkerMapping, handedness: str | None) -> tuple[str, ...]:
    """The lab markers that ``mapping`` reads for a ``"right"``/``"left"`` thrower (``None``: both sides),
    in order, without repeats."""
    sides = ("right", "left") if handedness is None else (handedness,)
    out: list[str] = []
    for h in sides:
        side = {"S": h[0].upper(), "O": "RL"[h == "right"]}
        names = [m for r in mapping.rules.values() for m in r.markers] + list(mapping.wrist)
        names += [m.name for m in mapping.lab_markers]
        out += [n.format(**side) for n in names]
    return tuple(dict.fromkeys(out))


def fill_gaps(trial: Trial, markers, max_frames: int) -> tuple[Trial, tuple[Gap, ...], tuple[Gap, ...]]:
    """``(trial, filled, left)``: ``trial`` with every gap of ``markers`` (names; those absent are skipped) of
    at most ``max_frames`` frames filled (module docstring), the gaps ``filled`` and those ``left`` (longer, or
    at an end of the file), each as :class:`jaxthrow.io.Gap` (frames of the file, 0-based, inclusive)."""
    gaps = [g for g in trial.gaps() if g.marker in set(markers)]
    if not gaps:
        return trial, (), ()
    X = np.array(trial.markers)
    valid = ~np.isnan(X).any(axis=2)
    filled, left = [], []
    T = trial.n_frames
    for g in gaps:
        n = g.last - g.first + 1
        m = trial.labels.index(g.marker)
        w = n // 2 + 5
        lo, hi = max(0, g.first - w), min(T, g.last + 1 + w)
        k = np.arange(lo, hi)
        k = k[valid[lo:hi, m]]
        before, after = (k < g.first).sum(), (k > g.last).sum()
        if n > max_frames or g.first == 0 or g.last == T - 1 or before < 2 or after < 2:
            left.append(g)
            continue
        X[g.first : g.last + 1, m] = CubicSpline(k, X[k, m])(np.arange(g.first, g.last + 1))
        filled.append(g)
    if not filled:
        return trial, (), tuple(left)
    X.flags.writeable = False
    return dataclasses.replace(trial, markers=X), tuple(filled), tuple(left)


def describe(gaps, rate: float) -> str:
    """``"RELB frames 120-123 (4, 11.1 ms); ..."``, or ``""`` for none."""
    return "; ".join(
        f"{g.marker} frames {g.first}-{g.last} ({g.last - g.first + 1}, {1e3 * (g.last - g.first + 1) / rate:.1f} ms)"
        for g in gaps
    )


def place_gaps(trial: Trial, left, window: tuple[float, float], max_frames: int) -> tuple[Trial, int]:
    """``(trial, first)``: ``trial`` cut to the frames between the gaps ``left`` that hold the analysis
    ``window`` (s from the first frame, :data:`MARGIN_S` added either side), and the first kept frame.
    ``ValueError`` naming the marker and frames of every gap inside the window."""
    if not left:
        return trial, 0
    rate = trial.rate
    a = max(0, int(np.floor((window[0] - MARGIN_S) * rate)))
    b = min(trial.n_frames - 1, int(np.ceil((window[1] + MARGIN_S) * rate)))
    inside = [g for g in left if g.first <= b and g.last >= a]
    if inside:
        raise ValueError(
            f"{trial.path}: gap{'s' if len(inside) > 1 else ''} inside the analysis window (frames {a}-{b}) "
            f"longer than gaps.max_fill_s ({max_frames} frames) or at an end of the file: "
            f"{describe(inside[:5], rate)}{' ...' if len(inside) > 5 else ''}; fill them, or raise gaps.max_fill_s"
        )
    first = max([g.last + 1 for g in left if g.last < a], default=0)
    end = min([g.first for g in left if g.first > b], default=trial.n_frames)
    meta = dict(trial.metadata)
    if "release_time_s" in meta:
        meta["release_time_s"] = repr(float(meta["release_time_s"]) - first / rate)
    note = f"cut to frames {first}-{end - 1} of the file (gaps outside the analysis window)"
    X = trial.markers[first:end]
    return dataclasses.replace(trial, markers=X, metadata=meta, notes=trial.notes + (note,)), first
