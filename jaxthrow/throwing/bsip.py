"""Body-segment inertial parameters: tables (CSV data) and their scaling to a subject.

A table row gives, for one segment, sex and endpoint definition (proximal -> distal landmark), the mass (a
fraction ``mass_fraction`` of body mass and/or a regression ``m = a0 + a1 L + a2 W``), the centre of mass (a
fraction ``com_fraction`` of the length from the proximal endpoint) and the principal moments of inertia about
the CoM (radii of gyration ``r`` as fractions of the length, and/or regressions
``I [kg cm^2] = b0 + b1 L + b2 W``) about the sagittal, transverse and longitudinal axes. ``L`` is the
segment length in m, ``W`` the body mass in kg. The shipped tables and the CSV format:
``jaxthrow/data/bsip/README.md``.

Loading and look-up are NumPy/``csv`` at the edge (never traced); :func:`scale_segment` is ``jax.numpy`` in
the body mass and length, so ``jax.grad`` reaches them (the table values are constants).
"""

from __future__ import annotations

import csv
import math
import os
from importlib import resources
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..rbd.model import Segment

SEXES = ("male", "female")
AXES = ("sagittal", "transverse", "longitudinal")
BUILTIN_TABLES = {"de_leva": "de_leva_1996.csv", "ae1992": "ae_1992.csv"}

_KEYS = ("segment", "sex", "proximal", "distal")
_RADII = tuple(f"r_{a}" for a in AXES)
_MASS_REG = ("mass_a0", "mass_a1", "mass_a2")
_INERTIA_REG = tuple(f"inertia_{a}_b{k}" for a in AXES for k in range(3))
COLUMNS = _KEYS + ("mass_fraction", "com_fraction") + _RADII + _MASS_REG + _INERTIA_REG
REQUIRED_COLUMNS = _KEYS + ("com_fraction",)


class Row(NamedTuple):
    """One table row; ``nan`` where the source gives no value.

    ``radii (3,)``: sagittal, transverse, longitudinal radius of gyration / length. ``mass_regression (3,)``:
    ``a0, a1, a2``. ``inertia_regression (3, 3)``: row = axis (same order), columns ``b0, b1, b2``.
    """

    segment: str
    sex: str
    proximal: str
    distal: str
    mass_fraction: float
    com_fraction: float
    radii: tuple[float, float, float]
    mass_regression: tuple[float, float, float]
    inertia_regression: tuple[tuple[float, float, float], ...]

    @property
    def endpoints(self) -> tuple[str, str]:
        return (self.proximal, self.distal)


class Table(NamedTuple):
    """A body-segment parameter table: ``name`` (for messages) and its rows."""

    name: str
    rows: tuple[Row, ...]

    @property
    def segments(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(r.segment for r in self.rows))


class SegmentParameters(NamedTuple):
    """A scaled segment: ``mass`` () kg; ``com`` () m, CoM distance from the proximal endpoint along the
    segment; ``inertia (3,)`` kg m^2, principal moments about the CoM (sagittal, transverse, longitudinal)."""

    mass: jnp.ndarray
    com: jnp.ndarray
    inertia: jnp.ndarray


def load_table(source: str | os.PathLike) -> Table:
    """A table by built-in name (``"de_leva"``, ``"ae1992"``) or from the path of a CSV file in that format.

    Raises ``ValueError`` for an unknown name or missing file, unknown or missing columns, an empty required
    cell, a non-number, a sex other than ``male``/``female``, a fraction outside (0, 1], radii or regressions
    given only in part, a row with no mass at all, and a duplicate (segment, sex, endpoints) row.
    """
    key = os.fspath(source)
    if key in BUILTIN_TABLES:
        text = resources.files("jaxthrow").joinpath("data", "bsip", BUILTIN_TABLES[key]).read_text("utf-8")
        return parse_table(text, key)
    if not os.path.isfile(key):
        raise ValueError(
            f"bsip table {key!r}: not a built-in table ({', '.join(BUILTIN_TABLES)}) and no such file"
        )
    with open(key, encoding="utf-8") as fh:
        return parse_table(fh.read(), key)


def parse_table(text: str, name: str = "<text>") -> Table:
    """Parse the CSV text of a table (see :func:`load_table`); ``#`` lines are comments."""
    lines = [
        (n, ln) for n, ln in enumerate(text.splitlines(), 1) if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines:
        raise ValueError(f"bsip table {name!r}: no header line")
    reader = csv.reader(ln for _, ln in lines)
    header = [h.strip() for h in next(reader)]
    unknown = [h for h in header if h not in COLUMNS]
    if unknown:
        raise ValueError(f"bsip table {name!r}: unknown column(s) {unknown}; allowed: {', '.join(COLUMNS)}")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ValueError(f"bsip table {name!r}: missing required column(s) {missing}")
    if len(set(header)) != len(header):
        raise ValueError(f"bsip table {name!r}: duplicate column names in {header}")
    rows, seen = [], set()
    for (lineno, _), cells in zip(lines[1:], reader):
        where = f"bsip table {name!r} line {lineno}"
        if len(cells) != len(header):
            raise ValueError(f"{where}: {len(cells)} cells, expected {len(header)} (one per column)")
        row = _parse_row(dict(zip(header, (c.strip() for c in cells))), where)
        key = (row.segment, row.sex, row.endpoints)
        if key in seen:
            raise ValueError(
                f"{where}: duplicate row for {row.segment} ({row.sex}) {row.proximal}->{row.distal}"
            )
        seen.add(key)
        rows.append(row)
    return Table(name, tuple(rows))


def save_table(table: Table, path: str | os.PathLike) -> None:
    """Write ``table`` as CSV (all columns, empty where a value is missing); :func:`load_table` reads it."""
    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in table.rows:
            nums = (
                r.mass_fraction,
                r.com_fraction,
                *r.radii,
                *r.mass_regression,
                *sum(r.inertia_regression, ()),
            )
            w.writerow([*r[:4], *("" if math.isnan(x) else repr(x) for x in nums)])


def find_row(table: Table, segment: str, sex: str, endpoints: tuple[str, str]) -> Row:
    """The row of ``segment`` for ``sex`` measured between ``endpoints = (proximal, distal)``.

    Raises ``ValueError`` naming the table for an unknown segment or sex, and for an endpoint definition the
    table does not have (listing those it has): a CoM or radius fraction only holds for its own landmarks.
    """
    if segment not in table.segments:
        raise ValueError(
            f"bsip table {table.name!r}: unknown segment {segment!r}; known: {', '.join(table.segments)}"
        )
    if sex not in SEXES:
        raise ValueError(f"bsip: sex {sex!r}, expected one of {SEXES}")
    rows = [r for r in table.rows if r.segment == segment and r.sex == sex]
    if not rows:
        raise ValueError(f"bsip table {table.name!r}: no {sex} values for segment {segment!r}")
    endpoints = tuple(endpoints)
    for r in rows:
        if r.endpoints == endpoints:
            return r
    have = ", ".join(f"{r.proximal}->{r.distal}" for r in rows)
    raise ValueError(
        f"bsip table {table.name!r}: {segment} ({sex}) has no endpoint definition "
        f"{endpoints[0]}->{endpoints[1]}; it has {have}. The CoM and radius fractions hold only for the "
        f"landmarks they were measured between: measure the segment between those, or use another table."
    )


def scale_segment(
    table: Table,
    segment: str,
    sex: str,
    body_mass,
    length,
    endpoints: tuple[str, str],
    mass_from: str = "auto",
) -> SegmentParameters:
    """Mass, CoM distance and principal moments of inertia of a subject's segment.

    ``body_mass`` W (kg) and ``length`` L (m, measured between ``endpoints``) are scalars (traceable).
    Mass: ``mass_from="fraction"``: ``m = mass_fraction W``; ``"regression"``: ``m = a0 + a1 L + a2 W``;
    ``"auto"`` (default): the regression where the row has one (Ae 1992, whose inertia regressions are fitted
    on the same subjects), otherwise the fraction (de Leva 1996). CoM: ``com_fraction L`` from the proximal
    endpoint. Inertia: ``m (r L)^2`` per axis with the row's radii of gyration where it has them, otherwise
    the row's regressions ``(b0 + b1 L + b2 W) 1e-4`` (kg cm^2 -> kg m^2). Raises ``ValueError`` (see
    :func:`find_row`) and when the row lacks the mass or inertia data asked for.
    """
    row = find_row(table, segment, sex, endpoints)
    what = f"bsip table {table.name!r}: {segment} ({sex}) {row.proximal}->{row.distal}"
    W, L = _scalar(body_mass, "body_mass"), _scalar(length, "length")
    has_fraction = not math.isnan(row.mass_fraction)
    has_regression = not any(math.isnan(a) for a in row.mass_regression)
    if mass_from not in ("auto", "fraction", "regression"):
        raise ValueError(f"bsip: mass_from {mass_from!r}, expected 'auto', 'fraction' or 'regression'")
    if mass_from == "regression" or (mass_from == "auto" and has_regression):
        if not has_regression:
            raise ValueError(f"{what}: no mass regression in the table (use mass_from='fraction')")
        a0, a1, a2 = row.mass_regression
        m = a0 + a1 * L + a2 * W
    else:
        if not has_fraction:
            raise ValueError(f"{what}: no mass fraction in the table (use mass_from='regression')")
        m = row.mass_fraction * W
    com = row.com_fraction * L
    if not any(math.isnan(r) for r in row.radii):
        inertia = m * (jnp.asarray(row.radii) * L) ** 2
    elif not any(math.isnan(b) for b in sum(row.inertia_regression, ())):
        b = jnp.asarray(row.inertia_regression)
        inertia = (b[:, 0] + b[:, 1] * L + b[:, 2] * W) * 1e-4
    else:
        raise ValueError(
            f"{what}: the table gives neither radii of gyration nor inertia regressions, so its moments of "
            f"inertia are unknown (see jaxthrow/data/bsip/README.md); use another table or sex"
        )
    return SegmentParameters(m, com, inertia)


def _scalar(x, arg):
    x = jnp.asarray(x, dtype=jnp.float64)
    if x.shape != ():
        raise ValueError(f"bsip.scale_segment: argument {arg!r} has shape {x.shape}, expected a scalar")
    return x


def _parse_row(cells: dict[str, str], where: str) -> Row:
    for c in REQUIRED_COLUMNS:
        if not cells[c]:
            raise ValueError(f"{where}: empty {c!r}")
    if cells["sex"] not in SEXES:
        raise ValueError(f"{where}: sex {cells['sex']!r}, expected one of {SEXES}")

    def num(col):
        s = cells.get(col, "")
        if not s:
            return math.nan
        try:
            v = float(s)
        except ValueError:
            raise ValueError(f"{where}: column {col!r} is {s!r}, expected a number") from None
        if not math.isfinite(v):
            raise ValueError(f"{where}: column {col!r} is {s!r}, expected a finite number")
        return v

    def group(cols, label):
        vals = tuple(num(c) for c in cols)
        n = sum(math.isnan(v) for v in vals)
        if 0 < n < len(vals):
            raise ValueError(f"{where}: {label} given in part; fill all of {list(cols)} or none")
        return vals

    mass_fraction, com_fraction = num("mass_fraction"), num("com_fraction")
    radii = group(_RADII, "radii of gyration")
    mass_reg = group(_MASS_REG, "mass regression")
    inertia = group(_INERTIA_REG, "inertia regressions")
    for col, v in (("mass_fraction", mass_fraction), ("com_fraction", com_fraction)):
        if not math.isnan(v) and not 0.0 < v <= 1.0:
            raise ValueError(f"{where}: {col} {v}, expected a fraction in (0, 1] (not percent)")
    if any(not math.isnan(r) and r <= 0.0 for r in radii):
        raise ValueError(f"{where}: radii of gyration {radii}, expected positive fractions of the length")
    if math.isnan(mass_fraction) and math.isnan(mass_reg[0]):
        raise ValueError(f"{where}: no mass: give mass_fraction or the mass regression mass_a0..a2")
    return Row(
        cells["segment"],
        cells["sex"],
        cells["proximal"],
        cells["distal"],
        mass_fraction,
        com_fraction,
        radii,
        mass_reg,
        (inertia[0:3], inertia[3:6], inertia[6:9]),
    )


# Endpoint definitions that the model's markers measure, per segment, in order of preference: the first one
# a table has is used, and a table with none of them is refused. T-UP (on the trunk's midline at the height of
# the shoulder joint centres) is taken as the suprasternale and T-LOW as the mid-point of the hip joint
# centres: de Leva's trunk SUPR -> MIDH; Ae 1992's whole trunk runs to the mid-point of the greater
# trochanters, its nearest equivalent. The arm is measured between joint centres: SHO -> ELB (de Leva
# SJC -> EJC; Ae 1992 measures the upper arm from the acromion, the approximation Hirashima et al. made),
# ELB -> wrist centre (EJC -> WJC), and wrist centre -> MP, the 3rd metacarpal head (WJC -> MET3, never
# WJC -> DAC3: 79 % vs 36 % CoM in de Leva).
SEGMENT_ENDPOINTS = {
    "trunk": (("SUPR", "MIDH"), ("SUPR", "MIDT")),
    "upper_arm": (("SJC", "EJC"), ("ACRO", "EJC")),
    "forearm": (("EJC", "WJC"),),
    "hand": (("WJC", "MET3"),),
}


def limb_segment(table: Table, name, body, sex, body_mass, length, proximal, direction) -> Segment:
    """The model segment ``name`` on ``body`` scaled from ``table``, its proximal endpoint at ``proximal`` (body frame)
    and its long axis along the unit ``direction`` (proximal -> distal): CoM at ``proximal + com direction``.

    Both transverse body axes get the mean of the table's sagittal and transverse moments: which is which is
    ambiguous for the abducted arm (and unnamed in Ae 1992); the long axis gets the longitudinal one.
    """
    have = {r.endpoints for r in table.rows if r.segment == name and r.sex == sex}
    ends = next((e for e in SEGMENT_ENDPOINTS[name] if e in have), SEGMENT_ENDPOINTS[name][0])
    with jax.ensure_compile_time_eval():  # numbers at build time, also when built inside a jit
        p = scale_segment(table, name, sex, body_mass, length, ends)
    d = np.asarray(direction, float)
    Is, It, Il = np.asarray(p.inertia)
    inertia = np.full(3, 0.5 * (Is + It))
    inertia[np.argmax(np.abs(d))] = Il
    com = np.asarray(proximal, float) + float(p.com) * d
    return Segment(name, body, float(p.mass), com, np.diag(inertia))
