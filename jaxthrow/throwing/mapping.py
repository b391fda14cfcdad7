"""From a lab's marker set to the model's virtual markers, driven by a declarative mapping file (TOML).

A mapping file (the bundled ones are in ``jaxthrow/data/mappings/``; ``driveline.toml`` documents
the format in its comments) gives, for each virtual marker, a rule: a single lab marker
(``"marker"``), the mean of several (``"mid"``), or a joint centre (``"joint_centre"``: a marker
moved along the axis between two virtual markers by a fraction of the distance between two lab
markers). Names carry ``{S}`` (the throwing side, ``R`` or ``L``) and ``{O}`` (the other side), so
one file serves both hands. The file also names the wrist markers used to detect the throwing arm,
and the lab axes that point to the target and up.

Frames. The markers are rotated so that the mapping's ``target`` axis becomes the model's X and
``up`` its Z (Y = Z x X, the thrower's left). For Driveline (+x from second base toward home, +y
toward first base, +z up) this is the identity: the lab frame is the model's frame, and the trunk's
translation DOFs absorb where the mound is. :func:`map_markers` refuses a trial whose hand moves
away from the target at its peak speed.

Driveline rules (after Driveline's Visual3D model): ``T-LOW`` = mid(STRN, T10); ``T-UP`` =
mid(CLAV, C7); ``SHO`` = ``S``SHO - 0.17 |RSHO - LSHO| unit(T-UP - T-LOW) per frame; ``ELB`` =
mid(``S``ELB, ``S``MELB); ``WR-R`` = ``S``WRA; ``WR-U`` = ``S``WRB; ``MP`` = ``S``FIN (near the 2nd
metacarpal head: a stand-in for the 3rd).

Left-handers. The rules are applied to the L markers, then every virtual marker is mirrored in the
model's x-z plane, ``y -> -y``. Mirroring turns the left arm into a right arm while the thrower
still faces +X, so every analysis sees a right-hander; all rules commute with the reflection, so
mirroring the raw markers first (and swapping L/R labels) gives the same result.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .models import HIRASHIMA_DOFS, HIRASHIMA_MARKERS, SEGMENT_BODIES
from .trial import UNITS, Trial

HANDEDNESS = ("right", "left")
RULE_KEYS = {
    "marker": ("marker",),
    "mid": ("markers",),
    "joint_centre": ("marker", "width", "axis", "fraction"),
}
_AXES = {f"{s}{a}": (1.0 if s == "+" else -1.0) * np.eye(3)[i] for s in "+-" for i, a in enumerate("xyz")}


class LabMarker(NamedTuple):
    """A lab marker fitted directly (``[lab]``): ``name`` (with ``{S}``/``{O}``), the ``body`` (joint name) of
    the segment that carries it, its ``offset`` in that body's frame (m), per coordinate the value given (held
    by the calibration: a landmark that defines the segment's frame, such as the epicondyles in the humerus's
    frontal plane) or ``None`` (estimated from the data, then calibrated), and its IK ``weight``."""

    name: str
    body: str
    offset: tuple[float | None, float | None, float | None]
    weight: float


class Rule(NamedTuple):
    """One virtual marker's rule: ``kind`` (a key of ``RULE_KEYS``), the lab ``markers`` it reads
    (``joint_centre``: the marker, then the two width markers), and for ``joint_centre`` the
    virtual-marker ``axis`` (from, to) and the ``fraction``."""

    kind: str
    markers: tuple[str, ...]
    axis: tuple[str, str] | None = None
    fraction: float | None = None


@dataclass(frozen=True)
class MarkerMapping:
    """A validated mapping file (see the module docstring): ``rules`` by virtual marker, model order."""

    path: Path
    name: str
    lab: str
    units: str
    target: str
    up: str
    frame: str
    wrist: tuple[str, ...]
    ratio: float
    rules: dict[str, Rule]
    lab_markers: tuple[LabMarker, ...] = ()

    @property
    def rotation(self) -> np.ndarray:
        """Lab -> model rotation ``(3, 3)``: rows are the model's X, Y, Z in lab axes."""
        x, z = _AXES[self.target], _AXES[self.up]
        return np.stack([x, np.cross(z, x), z])


class VirtualMarkers(NamedTuple):
    """The model's virtual markers ``markers[name] (T, 3)`` (m, model frame, right-handed thrower), the
    thrower's ``handedness`` (``"right"``/``"left"``; a left-hander's markers are mirrored), and the mapping's
    lab markers ``lab[name] (T, 3)`` in the same frame, named as a right-hander's (``{S}`` -> R, ``{O}`` -> L:
    a mirrored left-hander's LELB is ``RELB``)."""

    markers: dict[str, np.ndarray]
    handedness: str
    lab: dict[str, np.ndarray] = {}


def lab_name(template: str) -> str:
    """A ``[lab]`` marker's name in the model: the right-hander's (``{S}`` -> R, ``{O}`` -> L)."""
    return template.format(S="R", O="L")


def mappings_dir() -> Path:
    """The folder of the bundled mapping files."""
    return Path(str(resources.files("jaxthrow") / "data" / "mappings"))


def _names(path: Path, key: str, value, n_min: int, n_max: int | None = None) -> tuple[str, ...]:
    """A list of ``n_min``..``n_max`` marker names, each with only the ``{S}``/``{O}`` placeholders."""
    if not (isinstance(value, list) and all(isinstance(s, str) and s for s in value)):
        raise ValueError(f"{path}: {key} is {value!r}, expected a list of marker names")
    if not n_min <= len(value) <= (n_max or len(value)):
        want = f"{n_min}" if n_max == n_min else f"at least {n_min}"
        raise ValueError(f"{path}: {key} has {len(value)} names, expected {want}")
    for s in value:
        try:
            s.format(S="R", O="L")
        except (KeyError, IndexError, ValueError):
            raise ValueError(
                f"{path}: {key} name {s!r} has a bad placeholder, expected only {{S}} and {{O}}"
            ) from None
    return tuple(value)


def _get(path: Path, table: dict, section: str, key: str, kind: type):
    """``table[key]``, refused if missing or not of type ``kind`` (an int is taken as a float)."""
    if key not in table:
        raise ValueError(f"{path}: missing key {section}.{key}")
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ValueError(f"{path}: {section}.{key} is {value!r}, expected a {kind.__name__}")
    return value


def load_mapping(path_or_name: str | os.PathLike = "driveline") -> MarkerMapping:
    """Read and validate a mapping file: a path, or the name of a bundled one (``"driveline"``).

    ``ValueError`` naming the file and the key for: no such file or bundled name, invalid TOML, a
    missing section or key, an unknown rule type or extra key, an unknown or missing virtual marker,
    a bad fraction (not in [0, 1]), an axis that is not two ``marker``/``mid`` virtual markers, a bad
    ``{}`` placeholder, unknown units, and target/up axes that are not two different lab axes.
    """
    if isinstance(path_or_name, str) and not path_or_name.endswith(".toml") and os.sep not in path_or_name:
        path = mappings_dir() / f"{path_or_name}.toml"
        if not path.is_file():
            known = ", ".join(sorted(p.stem for p in mappings_dir().glob("*.toml")))
            raise ValueError(f"no bundled mapping {path_or_name!r} (bundled: {known}); or give a .toml path")
    else:
        path = Path(path_or_name)
        if not path.is_file():
            raise ValueError(f"{path}: no such file")
    try:
        doc = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None
    extra = sorted(set(doc) - {"meta", "handedness", "markers", "lab"})
    if extra:
        raise ValueError(f"{path}: unknown section [{extra[0]}], expected meta, handedness, markers, lab")
    for section in ("meta", "handedness", "markers"):
        if not isinstance(doc.get(section), dict):
            raise ValueError(f"{path}: missing section [{section}]")
    meta, hand, markers = doc["meta"], doc["handedness"], doc["markers"]
    name, lab, units, target, up, frame = (
        _get(path, meta, "meta", k, str) for k in ("name", "lab", "units", "target", "up", "frame")
    )
    if units not in UNITS:
        raise ValueError(f"{path}: meta.units is {units!r}, expected one of {', '.join(UNITS)}")
    for key, axis in (("target", target), ("up", up)):
        if axis not in _AXES:
            raise ValueError(f"{path}: meta.{key} is {axis!r}, expected one of {', '.join(_AXES)}")
    if target[1] == up[1]:
        raise ValueError(f"{path}: meta.target {target!r} and meta.up {up!r}, expected two different axes")
    wrist = _names(path, "handedness.wrist", _get(path, hand, "handedness", "wrist", list), 1)
    ratio = _get(path, hand, "handedness", "ratio", float)
    if not (math.isfinite(ratio) and ratio > 1.0):
        raise ValueError(f"{path}: handedness.ratio is {ratio!r}, expected a number > 1")

    unknown = sorted(set(markers) - set(HIRASHIMA_MARKERS))
    if unknown:
        raise ValueError(
            f"{path}: unknown virtual marker markers.{unknown[0]}, expected {', '.join(HIRASHIMA_MARKERS)}"
        )
    missing = [v for v in HIRASHIMA_MARKERS if v not in markers]
    if missing:
        raise ValueError(f"{path}: missing key markers.{missing[0]} (every virtual marker needs a rule)")
    rules: dict[str, Rule] = {}
    for v in HIRASHIMA_MARKERS:
        sec = f"markers.{v}"
        spec = _get(path, markers, "markers", v, dict)
        kind = _get(path, spec, sec, "rule", str)
        if kind not in RULE_KEYS:
            raise ValueError(f"{path}: {sec}.rule is {kind!r}, expected one of {', '.join(RULE_KEYS)}")
        extra = sorted(set(spec) - {"rule", *RULE_KEYS[kind]})
        if extra:
            raise ValueError(f"{path}: unknown key {sec}.{extra[0]} for rule {kind!r}")
        if kind == "marker":
            rules[v] = Rule(kind, _names(path, f"{sec}.marker", [_get(path, spec, sec, "marker", str)], 1))
        elif kind == "mid":
            rules[v] = Rule(kind, _names(path, f"{sec}.markers", _get(path, spec, sec, "markers", list), 2))
        else:
            acromion = _names(path, f"{sec}.marker", [_get(path, spec, sec, "marker", str)], 1)
            width = _names(path, f"{sec}.width", _get(path, spec, sec, "width", list), 2, 2)
            axis = _names(path, f"{sec}.axis", _get(path, spec, sec, "axis", list), 2, 2)
            f = _get(path, spec, sec, "fraction", float)
            if not 0.0 <= f <= 1.0:
                raise ValueError(f"{path}: {sec}.fraction is {f!r}, expected a number in [0, 1]")
            rules[v] = Rule(kind, acromion + width, axis, f)
    for v, rule in rules.items():
        if rule.axis and not all(a in rules and rules[a].kind != "joint_centre" for a in rule.axis):
            raise ValueError(
                f"{path}: markers.{v}.axis is {list(rule.axis)}, expected [from, to], two virtual markers "
                "given by 'marker' or 'mid' rules"
            )
    lab_markers = _lab(path, doc.get("lab", {}))
    return MarkerMapping(path, name, lab, units, target, up, frame, wrist, ratio, rules, lab_markers)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _lab(path: Path, table) -> tuple[LabMarker, ...]:
    """The ``[lab]`` section: ``NAME = { segment = "upper_arm", offset = [x, "auto", z], weight = w }``."""
    if not isinstance(table, dict):
        raise ValueError(f"{path}: [lab] is {table!r}, expected a table of lab markers")
    segments = {**SEGMENT_BODIES, **{d: d for d in HIRASHIMA_DOFS}}
    out = []
    for name, spec in table.items():
        sec = f"lab.{name}"
        (name,) = _names(path, sec, [name], 1)
        spec = _get(path, table, "lab", name, dict)
        extra = sorted(set(spec) - {"segment", "offset", "weight"})
        if extra:
            raise ValueError(f"{path}: unknown key {sec}.{extra[0]}, expected segment, offset, weight")
        seg = _get(path, spec, sec, "segment", str)
        if seg not in segments:
            raise ValueError(
                f"{path}: {sec}.segment is {seg!r}, expected a segment ({', '.join(SEGMENT_BODIES)}) or a joint name"
            )
        offset = spec.get("offset", ["auto"] * 3)
        if not (
            isinstance(offset, list) and len(offset) == 3 and all(_number(v) or v == "auto" for v in offset)
        ):
            raise ValueError(
                f'{path}: {sec}.offset is {offset!r}, expected [x, y, z]: each a number (m) or "auto"'
            )
        offset = tuple(None if v == "auto" else float(v) for v in offset)
        weight = _get(path, spec, sec, "weight", float) if "weight" in spec else 1.0
        if not (math.isfinite(weight) and weight > 0):
            raise ValueError(f"{path}: {sec}.weight is {weight!r}, expected a number > 0")
        if lab_name(name) in HIRASHIMA_MARKERS or any(lab_name(m.name) == lab_name(name) for m in out):
            raise ValueError(f"{path}: {sec}: the name {lab_name(name)!r} is already taken")
        out.append(LabMarker(name, segments[seg], offset, weight))
    return tuple(out)


def _mapping(mapping: str | os.PathLike | MarkerMapping) -> MarkerMapping:
    return mapping if isinstance(mapping, MarkerMapping) else load_mapping(mapping)


def _source(trial: Trial, name: str) -> np.ndarray:
    """A marker the rules need, refused with its frame range if it has gaps."""
    x = trial.marker(name)
    gaps = [g for g in trial.gaps() if g.marker == name]
    if gaps:
        runs = ", ".join(f"{g.first}-{g.last}" for g in gaps[:5])
        raise ValueError(f"{trial.path}: marker {name!r} has gaps in frames {runs}; fill them first")
    return x


def _speed(x: np.ndarray, rate: float) -> np.ndarray:
    return np.linalg.norm(np.gradient(x, 1.0 / rate, axis=0), axis=1)


def throwing_side(trial: Trial, mapping: str | os.PathLike | MarkerMapping = "driveline") -> str:
    """``"right"`` or ``"left"``: the arm whose wrist centre (mid of the mapping's wrist markers) peaks faster.

    ``ValueError`` if the faster peak is not ``ratio`` times the slower (1.2 for Driveline).
    """
    mp = _mapping(mapping)
    peak = {
        s: _speed(
            sum(_source(trial, w.format(S=s, O="RL"[s == "R"])) for w in mp.wrist) / len(mp.wrist), trial.rate
        ).max()
        for s in "RL"
    }
    if max(peak.values()) < mp.ratio * min(peak.values()):
        raise ValueError(
            f"{trial.path}: cannot tell the throwing arm (peak wrist speeds R {peak['R']:.1f} m/s, "
            f"L {peak['L']:.1f} m/s); give the handedness"
        )
    return "right" if peak["R"] > peak["L"] else "left"


def map_markers(
    trial: Trial,
    handedness: str | None = None,
    *,
    mapping: str | os.PathLike | MarkerMapping = "driveline",
    toward_target: bool = True,
) -> VirtualMarkers:
    """The 13-DOF model's virtual markers from a trial, by the rules of ``mapping`` (a bundled name,
    a path, or a :class:`MarkerMapping`; default the Driveline set).

    ``handedness`` ``"right"``/``"left"``, or ``None`` to detect it with :func:`throwing_side`.
    Raises ``ValueError`` naming the file for a missing marker or one with gaps, an unknown
    handedness, coinciding joint-centre axis markers, and (``toward_target``: a throw, not a static trial) a
    hand that does not move toward the target.
    """
    mp = _mapping(mapping)
    if handedness is None:
        handedness = throwing_side(trial, mp)
    if handedness not in HANDEDNESS:
        raise ValueError(f"{trial.path}: handedness {handedness!r}, expected one of {HANDEDNESS} or None")
    side = {"S": handedness[0].upper(), "O": "RL"[handedness == "right"]}
    R = mp.rotation
    out: dict[str, np.ndarray] = {}
    for name in sorted(mp.rules, key=lambda v: mp.rules[v].kind == "joint_centre"):  # axes first
        rule = mp.rules[name]
        x = [_source(trial, s.format(**side)) for s in rule.markers]
        if rule.kind == "mid":
            out[name] = sum(x) / len(x)
        elif rule.kind == "marker":
            out[name] = x[0].copy()
        else:
            axis = out[rule.axis[1]] - out[rule.axis[0]]
            n = np.linalg.norm(axis, axis=1)
            if np.any(n == 0):
                raise ValueError(
                    f"{trial.path}: {rule.axis[1]} and {rule.axis[0]} coincide in frame {int(np.argmax(n == 0))}"
                )
            width = np.linalg.norm(x[1] - x[2], axis=1)
            out[name] = x[0] - (rule.fraction * width / n)[:, None] * axis
    lab = {lab_name(m.name): _source(trial, m.name.format(**side)).copy() for m in mp.lab_markers}
    out = {k: out[k] if np.array_equal(R, np.eye(3)) else out[k] @ R.T for k in mp.rules}
    lab = {k: x if np.array_equal(R, np.eye(3)) else x @ R.T for k, x in lab.items()}
    if handedness == "left":
        for x in (*out.values(), *lab.values()):
            x[:, 1] *= -1.0

    v = np.gradient(out["MP"], 1.0 / trial.rate, axis=0)
    k = int(np.argmax(np.linalg.norm(v, axis=1)))
    if toward_target and v[k, 0] <= 0:
        raise ValueError(
            f"{trial.path}: at its peak speed (frame {k}) the hand moves along {np.round(v[k], 1).tolist()} "
            f"m/s (model axes), expected {mp.target} toward the target ({mp.frame})"
        )
    return VirtualMarkers(out, handedness, lab)
