"""A trial's marker trajectories (:class:`Trial`) and its gaps (:class:`Gap`): NumPy arrays in SI units, read once
at the edge (:mod:`jaxthrow.io`) and never traced. This module imports no file reader (ezc3d), so the pure
modules that make or take trials (:mod:`jaxthrow.synthetic`, :mod:`jaxthrow.gaps`) load without one."""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

# The length units a marker file may be written in, as metres per unit.
UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}


class Gap(NamedTuple):
    """A run of missing samples of one marker: frames ``first`` to ``last`` inclusive (0-based)."""

    marker: str
    first: int
    last: int


@dataclass(frozen=True, eq=False)
class Trial:
    """Marker trajectories of one trial.

    ``markers (T, M, 3)`` in metres, lab frame, NaN in gaps; ``labels`` (M names, prefixes
    stripped); ``rate`` (Hz); ``path`` the source file; ``body_mass`` (kg) and ``height`` (m) where
    known; ``metadata`` the file's row of a metadata table (:mod:`jaxthrow.metadata`; empty if not listed);
    ``units`` the file's ``POINT:UNITS``; ``notes`` what was assumed or changed on reading.
    """

    path: Path
    labels: tuple[str, ...]
    markers: np.ndarray
    rate: float
    body_mass: float | None = None
    height: float | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    units: str = "m"
    notes: tuple[str, ...] = ()

    @property
    def n_frames(self) -> int:
        return self.markers.shape[0]

    @property
    def time(self) -> np.ndarray:
        """Time of each frame (s) from the first, ``(T,)``."""
        return np.arange(self.n_frames) / self.rate

    def marker(self, name: str) -> np.ndarray:
        """The trajectory ``(T, 3)`` of marker ``name``; ``ValueError`` listing close matches if absent."""
        if name not in self.labels:
            close = difflib.get_close_matches(name, self.labels, n=5, cutoff=0.5)
            hint = f"close matches: {', '.join(close)}" if close else f"markers: {', '.join(self.labels)}"
            raise ValueError(f"{self.path}: no marker {name!r} ({hint})")
        return self.markers[:, self.labels.index(name)]

    def gaps(self) -> tuple[Gap, ...]:
        """Every run of frames where a marker is missing, in label order."""
        out = []
        missing = np.isnan(self.markers).any(axis=2)
        for m, name in enumerate(self.labels):
            edges = np.diff(np.concatenate([[0], missing[:, m].astype(np.int8), [0]]))
            out += [
                Gap(name, int(a), int(b) - 1)
                for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))
            ]
        return tuple(out)
