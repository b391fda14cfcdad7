"""Subject metadata: a CSV table with one row per trial (body mass, height, throwing hand, release time, name).

Read at the edge (NumPy-free text, never traced). A row belongs to a trial when its file column holds the
trial's file name (``pitch_01.c3d``; a folder in front is ignored) or, failing that, its stem (``pitch_01``).
The columns' names are the config's ``[metadata]`` section (:class:`jaxthrow.config.Config`); the defaults
are those of the OpenBiomechanics Project's ``metadata.csv``, so that table works as it comes:

========================  ==========================  ============================================
role (config key)         default column              value
========================  ==========================  ============================================
``file``                  ``filename_new``            the trial's file name or stem (required)
``trial``                 ``session_pitch``           the trial's name in the results
``body_mass_kg``          ``session_mass_kg``         kg, > 0
``height_m``              ``session_height_m``        m, > 0
``handedness``            ``handedness``              ``right``/``left`` (``R``/``L``)
``release_time_s``        ``release_time_s``          s from the file's first frame
``static_file``           ``static_file``             the subject's static trial: a file name relative
                                                      to the table's folder (not in OBP's table)
========================  ==========================  ============================================

Other columns are ignored; an empty cell is unknown. A column other than ``file`` may be absent, unless the
config names it explicitly (a column it renames must exist). The bundled Driveline pitches carry their rows
of the bundled ``metadata.csv`` (:func:`bundled`); ``subject.metadata`` (or ``--metadata``) adds a table of
one's own, whose row then goes before the bundled one.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import os
from importlib import resources
from pathlib import Path, PurePath
from typing import NamedTuple

ROLES = ("file", "trial", "body_mass_kg", "height_m", "handedness", "release_time_s", "static_file")
OBP_COLUMNS = {
    "file": "filename_new",
    "trial": "session_pitch",
    "body_mass_kg": "session_mass_kg",
    "height_m": "session_height_m",
    "handedness": "handedness",
    "release_time_s": "release_time_s",
    "static_file": "static_file",  # not in OBP's table: absent, no static trial
}
_HANDS = {"right": "right", "r": "right", "left": "left", "l": "left"}


class Subject(NamedTuple):
    """One row of a metadata table, parsed: ``None`` where the table has no value. ``row``: every cell as
    written (ignored columns included); ``line``: its line in the file; ``static_file``: the static trial's path
    (relative names resolved against the table's folder)."""

    row: dict[str, str]
    line: int
    trial: str | None
    body_mass_kg: float | None
    height_m: float | None
    handedness: str | None
    release_time_s: float | None
    static_file: str | None = None


@dataclasses.dataclass(frozen=True)
class Table:
    """A metadata table (module docstring): its ``path``, ``columns`` (role -> column name) and ``subjects``."""

    path: Path
    columns: dict[str, str]
    subjects: tuple[Subject, ...]

    def find(self, trial_path: str | os.PathLike) -> Subject | None:
        """The row of the trial file ``trial_path``: by file name, else by stem; ``None`` if there is none."""
        p = PurePath(trial_path)
        names = [PurePath(s.row[self.columns["file"]].replace("\\", "/")).name for s in self.subjects]
        for match in (lambda n: n == p.name, lambda n: n == p.stem or PurePath(n).stem == p.stem):
            hits = [s for s, n in zip(self.subjects, names) if match(n)]
            if len(hits) > 1:
                lines = ", ".join(str(s.line) for s in hits)
                raise ValueError(
                    f"{self.path}: lines {lines} all name the trial {p.name}; expected one row each"
                )
            if hits:
                return hits[0]
        return None

    def lookup(self, trial_path: str | os.PathLike) -> Subject:
        """:meth:`find`, or ``ValueError`` naming the trial and the table."""
        s = self.find(trial_path)
        if s is None:
            p = PurePath(trial_path)
            raise ValueError(
                f"{trial_path}: no row in the metadata table {self.path} (column {self.columns['file']!r} has "
                f"neither {p.name!r} nor {p.stem!r})"
            )
        return s


def _number(path, line, column, text, unit, positive=True):
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v) or (positive and v <= 0):
        what = "a positive number" if positive else "a number"
        raise ValueError(f"{path}: line {line}: {column} = {text!r}, expected {what} ({unit})")
    return v


@functools.lru_cache(maxsize=16)
def _read(path: Path, mtime_ns: int, columns: tuple[tuple[str, str], ...], explicit: frozenset) -> Table:
    cols = dict(columns)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            header = [h.strip() for h in reader.fieldnames or []]
            raw = [(reader.line_num, row) for row in reader]
    except (UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"{path}: not a readable CSV table ({e})") from None
    for role in ROLES:
        if cols[role] not in header and (role == "file" or role in explicit):
            raise ValueError(
                f"{path}: no column {cols[role]!r} (the trial's {role.replace('_', ' ')}; set metadata.{role} to "
                f"the column's name); columns: {', '.join(header) or 'none'}"
            )
    subjects = []
    for line, row in raw:
        row = {(k or "").strip(): (v or "").strip() for k, v in row.items() if k is not None}
        if not row.get(cols["file"]):
            continue  # a blank line or a row without a file names no trial
        v = {r: row.get(cols[r], "") for r in ROLES}
        hand = v["handedness"].lower()
        if hand and hand not in _HANDS:
            raise ValueError(
                f"{path}: line {line}: {cols['handedness']} = {v['handedness']!r}, expected right or left (R, L)"
            )
        subjects.append(
            Subject(
                row,
                line,
                v["trial"] or None,
                _number(path, line, cols["body_mass_kg"], v["body_mass_kg"], "kg")
                if v["body_mass_kg"]
                else None,
                _number(path, line, cols["height_m"], v["height_m"], "m") if v["height_m"] else None,
                _HANDS[hand] if hand else None,
                _number(path, line, cols["release_time_s"], v["release_time_s"], "s", False)
                if v["release_time_s"]
                else None,
                str(path.parent / v["static_file"]) if v["static_file"] else None,
            )
        )
    return Table(path, cols, tuple(subjects))


def read_table(path: str | os.PathLike, columns: dict[str, str] | None = None) -> Table:
    """The metadata :class:`Table` of the CSV file ``path``; ``columns``: role -> column name, over the OBP
    defaults (:data:`OBP_COLUMNS`). Read once per file version. ``ValueError`` naming the file (and line) for a
    missing file, a missing file column (or a renamed one), a value that is not a positive number (mass,
    height), or a hand other than right/left."""
    path = Path(path)
    columns = {**OBP_COLUMNS, **(columns or {})}
    unknown = sorted(set(columns) - set(ROLES))
    if unknown:
        raise ValueError(f"metadata columns: unknown role {unknown[0]!r}, expected {', '.join(ROLES)}")
    try:
        mtime = path.stat().st_mtime_ns
    except OSError:
        raise ValueError(f"{path}: no such metadata table") from None
    explicit = frozenset(r for r in ROLES if columns[r] != OBP_COLUMNS[r])
    return _read(path, mtime, tuple(sorted(columns.items())), explicit)


def bundled() -> Table:
    """The bundled Driveline pitches' rows (``jaxthrow/data/driveline/metadata.csv``)."""
    return read_table(Path(str(resources.files("jaxthrow") / "data" / "driveline" / "metadata.csv")))


def apply(trial, subject: Subject | None):
    """``trial`` (a :class:`jaxthrow.io.Trial`) with ``subject``'s values over its own: ``body_mass``,
    ``height``, and in ``metadata`` the row's cells plus the parsed ``trial``, ``handedness``,
    ``release_time_s`` and ``static_file`` (its path) where the row has them."""
    if subject is None:
        return trial
    meta = {**trial.metadata, **subject.row}
    for k in ("trial", "handedness", "release_time_s", "static_file"):
        v = getattr(subject, k)
        if v is not None:
            meta[k] = repr(v) if isinstance(v, float) else v
    return dataclasses.replace(
        trial,
        body_mass=trial.body_mass if subject.body_mass_kg is None else subject.body_mass_kg,
        height=trial.height if subject.height_m is None else subject.height_m,
        metadata=meta,
    )


def columns(config) -> dict[str, str]:
    """The ``[metadata]`` column map of a :class:`jaxthrow.config.Config`."""
    return {r: getattr(config, f"metadata_{r}") for r in ROLES}


def for_trial(trial, config):
    """``trial`` with its row of the config's ``subject.metadata`` table applied (:func:`apply`); unchanged
    without a table. ``ValueError`` naming the trial if the table has no row for it."""
    if config.metadata is None:
        return trial
    return apply(trial, read_table(config.metadata, columns(config)).lookup(trial.path))
