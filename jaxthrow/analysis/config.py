"""The analysis configuration: every choice of the pipeline, read from and written to TOML.

A results folder holds the ``config.toml`` it was made with, so any result can be reproduced from its folder.
Sections and keys (defaults in brackets):

``[markers]``
    ``mapping`` [``"driveline"``]: a bundled marker mapping or the path of a mapping TOML
    (:mod:`jaxthrow.mapping`; a relative path in a configuration file is relative to that file's folder);
    ``handedness`` [``"auto"``]: ``"right"``, ``"left"`` or ``"auto"`` (the faster wrist); ``units`` [absent:
    the mapping's ``meta.units``]: ``"m"``, ``"cm"`` or ``"mm"``, the unit of CSV files and of TRC files whose
    header gives none (a TRC's ``Units`` and a C3D's ``POINT:UNITS`` win; the command line's ``--units``).
``[gaps]``
    ``max_fill_s`` [0.03]: a gap of a marker the mapping uses, up to this long (s; 10 frames at 360 Hz) and
    with valid samples on both sides, is filled by a not-a-knot cubic spline through the valid samples around it
    (:mod:`jaxthrow.gaps`); every filled gap is listed in the results and the report. A longer gap (or one at
    the start or end of the file) inside the analysis window refuses the trial, naming the marker and frames;
    outside it, the trial is cut to the gap-free span around the window. 0: fill nothing.
``[subject]``
    ``body_mass_kg`` [the trial's metadata]; ``bsip`` [``"de_leva"``]: ``"de_leva"``, ``"ae1992"`` or a
    table's CSV path (:mod:`jaxthrow.bsip`); ``sex`` [``"male"``]; ``ball_mass_kg`` [0.145]; ``metadata``
    [none]: a CSV table with one row per trial (:mod:`jaxthrow.metadata`; a relative path in a configuration
    file is relative to that file's folder): each trial's body mass, height, hand, release time and name from
    its row (``body_mass_kg`` and ``markers.handedness``, where set, win); a trial without a row fails.
``[metadata]``
    The table's column names, by role (defaults: the OpenBiomechanics ``metadata.csv``): ``file``
    [``"filename_new"``]: the trial's file name or stem; ``trial`` [``"session_pitch"``]: its name in the
    results; ``body_mass_kg`` [``"session_mass_kg"``]; ``height_m`` [``"session_height_m"``]; ``handedness``
    [``"handedness"``]: right/left; ``release_time_s`` [``"release_time_s"``]: s from the file's first frame
    (with ``release.method = "metadata"``); ``static_file`` [``"static_file"``, not in OBP's table]: the
    subject's static trial, a file name relative to the table's folder, which calibrates the subject
    (``jaxthrow.pipeline.prepare``; ``--static`` wins). Other columns are ignored.
``[filter]``
    ``cutoff_hz`` [``"residual"``]: a fixed cutoff in Hz for every marker, or ``"residual"``: one cutoff per
    marker by Winter's residual analysis (:func:`jaxthrow.signal.residual_cutoff`, the paper's rule) on
    ``residual_grid_hz`` [``"auto"``: 1 Hz to a quarter of the sampling rate in 0.5 Hz steps, the noise line
    fitted over its upper half; or ``[first, last, step]``]; ``order`` [2]: Butterworth order of each pass
    (2: fourth-order zero-lag); ``domain`` [``"markers"``]: filter the markers before IK (the paper), or
    ``"angles"``: fit the unfiltered (resampled) markers, then low-pass each joint coordinate at ``cutoff_hz``
    (the markers' low-pass bends their paths through fast turns, so that no rigid pose fits them: on the
    synthetic pitch at 200 Hz with 1 mm noise this falsely raises shoulder_ED's peak speed from 98 to
    ~760 deg/s; filtering the angles instead keeps it at 89-106 deg/s). The grid must reach well above the
    signal: with the 30 Hz grid common at lower rates, the noise line of a fast hand marker at 200 Hz still
    holds signal and the cutoff falls to ~11 Hz (measured on the synthetic pitch; "auto" gives 14-22 Hz, the
    paper reports 14.1 and 20.1 Hz).
``[resample]``
    ``rate_hz`` [2000.0]: the not-a-knot spline's output rate (the paper: 200 -> 2000 Hz).
``[release]``
    ``method`` [``"peak_speed"``]: ball release at the peak speed of ``marker`` [``"MP"``] (filtered) plus
    ``offset_s`` [0.007, Driveline's release falls 2-3 frames at 360 Hz after the hand's peak speed], or
    ``"metadata"``: the trial's ``release_time_s`` (synthetic trials carry it).
``[window]``
    ``start_s``, ``end_s`` [-0.25, 0.05]: the analysed span around release (0); ``integral_start_s`` [-0.2]:
    the start of the integrated contributions (the paper's Section 2.6); ``resimulation_start_s`` [-0.15]:
    the start of the forward re-simulation (Table 2).
``[ik]``
    ``markers`` [``"auto"``]: the markers the IK fits: ``"lab"``, the mapping's lab markers on their segments
    (its ``[lab]`` section), after a subject calibration; ``"virtual"``, the seven virtual markers (the paper's
    method); ``"auto"``, lab markers where the mapping has them. ``method`` [``"frames"``]: fit each frame
    apart (Levenberg-Marquardt) on the filtered markers; ``"trajectory"``: the unfiltered markers, all frames
    in one least-squares fit (:mod:`jaxthrow._trajectory`) from the per-frame fits, with a prior on the
    ``smoothing``-th difference of ``q`` [3: jerk; 2: acceleration] weighted from the markers' noise (estimated
    from the per-frame residual) so that each DOF is smoothed as a low-pass at the fitted markers' median
    ``filter.cutoff_hz`` would be; ``iterations`` [50]: Levenberg-Marquardt steps per frame at most;
    ``elbow_varus_sd_deg`` [5]: with lab markers, the elbow gets a third DOF, ``elbow_VV`` (a 14-DOF model),
    held near the carrying angle by a prior of this standard deviation against a weight-1 marker's
    ``calibration.marker_sd_mm``, in the calibration and the IK; 0: the 13-DOF model's two-DOF elbow, whose
    forearm a real forearm's markers cannot follow without twisting the humerus (docs/architecture.md, *The
    elbow's third freedom*).
``[calibration]`` (with lab markers; :mod:`jaxthrow.calibration`)
    ``frames`` [60]: grid frames, evenly spaced over the window, fitted with the subject's lengths, shoulder
    centre, elbow anatomy and marker offsets; ``iterations`` [100]; the prior's standard deviations:
    ``marker_sd_mm`` [10] (a weight-1 marker's misfit: noise and skin motion), ``length_sd_mm`` [10] (shoulder
    centre and arm lengths about the virtual markers' values), ``angle_sd_deg`` [10] (the elbow's carrying
    angle and flexion axis about a hinge normal to the humerus), ``offset_sd_mm`` [10] (each offset about its guess),
    ``pronation_sd_deg`` [2] (the pronation axis's tilt from the forearm's long axis; with a two-DOF elbow,
    10 let the tilt stand in for the missing third DOF and carry the elbow's flexion; docs/architecture.md).
``[checks]`` (plausibility of each trial, :mod:`jaxthrow.checks`; a trial outside them fails, naming the key)
    ``[low, high]`` ranges: ``body_mass_kg`` [30, 200], ``height_m`` [1.2, 2.3] (where the trial's metadata has
    it), the median segment lengths over the window from the virtual markers (m): ``trunk_length_m`` (T-LOW ->
    T-UP) [0.1, 0.9], ``upper_arm_length_m`` (SHO -> ELB) [0.15, 0.5], ``forearm_length_m`` (ELB -> wrist
    centre) [0.15, 0.45], ``hand_length_m`` (wrist centre -> MP) [0.02, 0.3]; ``hand_speed_max_m_s`` [60]: the
    peak speed of MP (the fastest pitches reach ~40 m/s); ``trunk_tilt_max_deg`` [60]: the median angle of T-LOW
    -> T-UP from the model's vertical (~20 deg on the bundled pitches; a wrong ``meta.up`` in the mapping puts
    it at 70-110 deg).
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path


def _f(section: str, doc: str, default=None, key: str | None = None, **kw):
    """A field of section ``[section]``, written ``key`` in TOML (default: the field's name)."""
    return field(default=default, metadata={"section": section, "doc": doc, "key": key}, **kw)


def _key(f) -> str:
    return f.metadata["key"] or f.name


IK_MARKERS = ("auto", "lab", "virtual")
IK_METHODS = ("frames", "trajectory")


@dataclass(frozen=True)
class Config:
    """Every choice of :func:`jaxthrow.analyze` (see the module docstring for the TOML keys)."""

    mapping: str = _f("markers", "bundled mapping name or path of a mapping TOML", "driveline")
    handedness: str = _f("markers", '"right", "left" or "auto" (the faster wrist)', "auto")
    units: str | None = _f(
        "markers",
        'unit of CSV (and header-less TRC) files: "m", "cm" or "mm"; absent: the mapping\'s meta.units',
    )
    max_fill_s: float = _f("gaps", "longest gap filled by a cubic spline (s; 0: none)", 0.03)
    body_mass_kg: float | None = _f("subject", "body mass; absent: the trial's metadata")
    bsip: str = _f("subject", '"de_leva", "ae1992" or a CSV path', "de_leva")
    sex: str = _f("subject", '"male" or "female"', "male")
    ball_mass_kg: float = _f("subject", "ball mass, in the hand until release", 0.145)
    metadata: str | None = _f("subject", "CSV table, one row per trial (jaxthrow.metadata); absent: none")
    cutoff_hz: float | str = _f("filter", 'fixed cutoff (Hz) or "residual" (per marker)', "residual")
    residual_grid_hz: tuple[float, float, float] | str = _f(
        "filter",
        'first, last, step (Hz), or "auto": 1 Hz to a quarter of the sampling rate by 0.5 Hz',
        "auto",
    )
    order: int = _f("filter", "Butterworth order of each pass (2: 4th-order zero-lag)", 2)
    domain: str = _f(
        "filter", '"markers" (filter markers, then IK: the paper) or "angles" (IK, then filter q)', "markers"
    )
    rate_hz: float = _f("resample", "spline resampling rate (Hz)", 2000.0)
    method: str = _f("release", '"peak_speed" (of marker, plus offset_s) or "metadata"', "peak_speed")
    marker: str = _f("release", "the marker whose peak speed marks release", "MP")
    offset_s: float = _f("release", "release after the peak speed (s)", 0.007)
    start_s: float = _f("window", "analysed span from release (s)", -0.25)
    end_s: float = _f("window", "analysed span to (s)", 0.05)
    integral_start_s: float = _f("window", "integrated contributions from (s)", -0.2)
    resimulation_start_s: float = _f("window", "forward re-simulation from (s)", -0.15)
    ik_markers: str = _f(
        "ik", '"lab" (the mapping\'s lab markers), "virtual" (the seven) or "auto"', "auto", key="markers"
    )
    ik_method: str = _f(
        "ik",
        '"frames" (each frame apart) or "trajectory" (all frames, a smoothness prior)',
        "frames",
        key="method",
    )
    ik_smoothing: int = _f(
        "ik",
        "with method = 'trajectory': the difference penalised (2: acceleration, 3: jerk)",
        3,
        key="smoothing",
    )
    iterations: int = _f("ik", "Levenberg-Marquardt steps per frame at most", 50)
    elbow_varus_sd_deg: float = _f(
        "ik", "with lab markers: the elbow's varus DOF about the carrying angle (deg; 0: no such DOF)", 5.0
    )
    calibration_frames: int = _f(
        "calibration", "frames fitted with the subject's parameters", 60, key="frames"
    )
    calibration_iterations: int = _f(
        "calibration", "Levenberg-Marquardt steps at most", 100, key="iterations"
    )
    marker_sd_mm: float = _f("calibration", "a weight-1 marker's expected misfit (mm)", 10.0)
    length_sd_mm: float = _f("calibration", "shoulder centre and arm lengths about the measured (mm)", 10.0)
    angle_sd_deg: float = _f("calibration", "carrying angle and flexion axis about a plain hinge (deg)", 10.0)
    offset_sd_mm: float = _f("calibration", "marker offsets about their guesses (mm)", 10.0)
    pronation_sd_deg: float = _f("calibration", "pronation axis about the forearm's long axis (deg)", 2.0)
    metadata_file: str = _f("metadata", "column: the trial's file name or stem", "filename_new", key="file")
    metadata_trial: str = _f("metadata", "column: the trial's name", "session_pitch", key="trial")
    metadata_body_mass_kg: str = _f(
        "metadata", "column: body mass (kg)", "session_mass_kg", key="body_mass_kg"
    )
    metadata_height_m: str = _f("metadata", "column: height (m)", "session_height_m", key="height_m")
    metadata_handedness: str = _f(
        "metadata", "column: throwing hand (right/left)", "handedness", key="handedness"
    )
    metadata_release_time_s: str = _f(
        "metadata", "column: release (s from the first frame)", "release_time_s", key="release_time_s"
    )
    metadata_static_file: str = _f(
        "metadata",
        "column: the subject's static trial, a file relative to the table's folder",
        "static_file",
        key="static_file",
    )
    check_body_mass_kg: tuple[float, float] = _f(
        "checks", "plausible body mass [low, high] (kg)", (30.0, 200.0), key="body_mass_kg"
    )
    check_height_m: tuple[float, float] = _f(
        "checks", "plausible height [low, high] (m)", (1.2, 2.3), key="height_m"
    )
    trunk_length_m: tuple[float, float] = _f("checks", "median T-LOW -> T-UP [low, high] (m)", (0.1, 0.9))
    upper_arm_length_m: tuple[float, float] = _f("checks", "median SHO -> ELB [low, high] (m)", (0.15, 0.5))
    forearm_length_m: tuple[float, float] = _f(
        "checks", "median ELB -> wrist centre [low, high] (m)", (0.15, 0.45)
    )
    hand_length_m: tuple[float, float] = _f(
        "checks", "median wrist centre -> MP [low, high] (m)", (0.02, 0.3)
    )
    hand_speed_max_m_s: float = _f("checks", "peak speed of MP at most (m/s)", 60.0)
    trunk_tilt_max_deg: float = _f(
        "checks", "median tilt of T-LOW -> T-UP from the vertical at most (deg)", 60.0
    )

    def __post_init__(self):
        e = lambda msg: ValueError(f"config: {msg}")
        if self.handedness not in ("right", "left", "auto"):
            raise e(f"markers.handedness = {self.handedness!r}, expected 'right', 'left' or 'auto'")
        if self.units is not None and self.units not in ("m", "cm", "mm"):
            raise e(f"markers.units = {self.units!r}, expected 'm', 'cm' or 'mm'")
        if isinstance(self.max_fill_s, bool) or not self.max_fill_s >= 0:
            raise e(f"gaps.max_fill_s = {self.max_fill_s}, expected >= 0 s")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.metadata["section"] == "metadata" and not (isinstance(v, str) and v.strip()):
                raise e(f"metadata.{_key(f)} = {v!r}, expected a column name")
        if self.body_mass_kg is not None and not self.body_mass_kg > 0:
            raise e(f"subject.body_mass_kg = {self.body_mass_kg}, expected a positive mass")
        if self.sex not in ("male", "female"):
            raise e(f"subject.sex = {self.sex!r}, expected 'male' or 'female'")
        if not self.ball_mass_kg >= 0:
            raise e(f"subject.ball_mass_kg = {self.ball_mass_kg}, expected >= 0")
        if isinstance(self.cutoff_hz, str) and self.cutoff_hz != "residual":
            raise e(f"filter.cutoff_hz = {self.cutoff_hz!r}, expected a number (Hz) or 'residual'")
        if not isinstance(self.cutoff_hz, str) and not self.cutoff_hz > 0:
            raise e(f"filter.cutoff_hz = {self.cutoff_hz}, expected > 0 Hz")
        g = self.residual_grid_hz
        if isinstance(g, str):
            if g != "auto":
                raise e(f"filter.residual_grid_hz = {g!r}, expected [first, last, step] (Hz) or 'auto'")
        elif len(g) != 3 or not 0 < g[0] < g[1] or not g[2] > 0:
            raise e(
                f"filter.residual_grid_hz = {list(g)}, expected [first, last, step] with 0 < first < last"
            )
        else:
            object.__setattr__(self, "residual_grid_hz", tuple(float(x) for x in g))
        if self.domain not in ("markers", "angles"):
            raise e(f"filter.domain = {self.domain!r}, expected 'markers' or 'angles'")
        if self.domain == "angles" and isinstance(self.cutoff_hz, str):
            raise e(
                "filter.cutoff_hz = 'residual' with filter.domain = 'angles': give the joint angles' cutoff in Hz"
            )
        if not isinstance(self.order, int) or self.order < 1:
            raise e(f"filter.order = {self.order!r}, expected a positive integer")
        if not self.rate_hz > 0:
            raise e(f"resample.rate_hz = {self.rate_hz}, expected > 0")
        if self.method not in ("peak_speed", "metadata"):
            raise e(f"release.method = {self.method!r}, expected 'peak_speed' or 'metadata'")
        if not self.start_s <= self.integral_start_s < 0 or not self.start_s <= self.resimulation_start_s < 0:
            raise e(
                f"window: expected start_s <= integral_start_s < 0 and start_s <= resimulation_start_s < 0, got "
                f"start_s = {self.start_s}, integral_start_s = {self.integral_start_s}, "
                f"resimulation_start_s = {self.resimulation_start_s}"
            )
        if not self.end_s >= 0:
            raise e(f"window.end_s = {self.end_s}, expected >= 0 (release is 0)")
        for k in ("start_s", "integral_start_s", "resimulation_start_s", "end_s"):
            n = getattr(self, k) * self.rate_hz
            if abs(n - round(n)) > 1e-6:
                raise e(f"window.{k} = {getattr(self, k)} s is not on the {self.rate_hz:g} Hz grid through 0")
        if not isinstance(self.iterations, int) or self.iterations < 1:
            raise e(f"ik.iterations = {self.iterations!r}, expected a positive integer")
        if self.ik_markers not in IK_MARKERS:
            raise e(f"ik.markers = {self.ik_markers!r}, expected one of {', '.join(map(repr, IK_MARKERS))}")
        if self.ik_method not in IK_METHODS:
            raise e(f"ik.method = {self.ik_method!r}, expected one of {', '.join(map(repr, IK_METHODS))}")
        if self.ik_method == "trajectory" and self.domain == "angles":
            raise e(
                "ik.method = 'trajectory' smooths the joint angles in the fit: filter.domain must be 'markers'"
            )
        if self.ik_smoothing not in (2, 3):
            raise e(f"ik.smoothing = {self.ik_smoothing!r}, expected 2 (acceleration) or 3 (jerk)")
        for k in ("calibration_frames", "calibration_iterations"):
            v = getattr(self, k)
            if not isinstance(v, int) or isinstance(v, bool) or v < (4 if k == "calibration_frames" else 1):
                key = "calibration." + k.removeprefix("calibration_")
                raise e(f"{key} = {v!r}, expected an integer >= {4 if k == 'calibration_frames' else 1}")
        for k in ("marker_sd_mm", "length_sd_mm", "angle_sd_deg", "offset_sd_mm", "pronation_sd_deg"):
            if not getattr(self, k) > 0:
                raise e(f"calibration.{k} = {getattr(self, k)!r}, expected > 0")
        if not self.elbow_varus_sd_deg >= 0:
            raise e(f"ik.elbow_varus_sd_deg = {self.elbow_varus_sd_deg!r}, expected >= 0 (0: no varus DOF)")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.metadata["section"] == "checks" and isinstance(v, (tuple, list)):
                if (
                    len(v) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                    or not 0 <= v[0] < v[1]
                ):
                    raise e(f"checks.{_key(f)} = {list(v)!r}, expected [low, high] with 0 <= low < high")
                object.__setattr__(self, f.name, (float(v[0]), float(v[1])))
        for k in ("hand_speed_max_m_s", "trunk_tilt_max_deg"):
            if not getattr(self, k) > 0:
                raise e(f"checks.{k} = {getattr(self, k)!r}, expected > 0")

    def fc_grid(self, fs: float) -> tuple[float, ...]:
        """The residual analysis's cutoffs (Hz) for a trial sampled at ``fs`` Hz."""
        g = self.residual_grid_hz
        first, last, step = (1.0, fs / 4.0, 0.5) if g == "auto" else g
        return tuple(first + step * k for k in range(int((last - first) / step + 1e-9) + 1))

    def replace(self, **changes) -> Config:
        return dataclasses.replace(self, **changes)

    def to_toml(self) -> str:
        """The configuration as TOML text (every key, with what it means)."""
        lines, section = ["# jaxthrow analysis configuration (jaxthrow.config)"], None
        for f in dataclasses.fields(self):
            if f.metadata["section"] != section:
                section = f.metadata["section"]
                lines += ["", f"[{section}]"]
            v = getattr(self, f.name)
            if v is None:
                lines.append(f"# {_key(f)} = ...  # {f.metadata['doc']}")
                continue
            text = (
                f'"{v}"'
                if isinstance(v, str)
                else f"[{', '.join(repr(x) for x in v)}]"
                if isinstance(v, tuple)
                else repr(v)
            )
            lines.append(f"{_key(f)} = {text}  # {f.metadata['doc']}")
        return "\n".join(lines) + "\n"


def _types(f) -> tuple[type, ...]:
    return {
        "str": (str,),
        "float | None": (float, int),
        "float": (float, int),
        "int": (int,),
        "float | str": (float, int, str),
        "tuple[float, float, float] | str": (list, str),
        "str | None": (str,),
        "tuple[float, float]": (list,),
    }[f.type]


# What a wrong type in a configuration file is told (by field name, else by type).
_EXPECTED = {
    "order": "a positive integer",
    "iterations": "a positive integer",
    "calibration_iterations": "a positive integer",
    "calibration_frames": "an integer >= 4",
}
_EXPECTED_TYPE = {
    "str": "a string",
    "str | None": "a string",
    "float": "a number",
    "float | None": "a number",
    "int": "an integer",
    "float | str": "a number or a string",
    "tuple[float, float, float] | str": 'a list [first, last, step] or "auto"',
    "tuple[float, float]": "a list [low, high]",
}


def _expected(f) -> str:
    """The type a configuration key expects, in words (``"a positive integer"``)."""
    return _EXPECTED.get(f.name) or _EXPECTED_TYPE[f.type]


# Keys that may name a file: a relative path in a configuration file is relative to that file's folder.
PATH_KEYS = ("mapping", "bsip", "metadata")


def is_path(value: str) -> bool:
    """Whether a ``mapping`` or ``bsip`` value names a file (a bundled name has no suffix and no separator)."""
    return value.endswith((".toml", ".csv")) or os.sep in value or "/" in value


def configs_dir() -> Path:
    """The folder of the bundled configurations (``driveline``: Driveline's processing)."""
    return Path(str(resources.files("jaxthrow") / "data" / "configs"))


def load_config(path: str | os.PathLike | None = None, **overrides) -> Config:
    """The :class:`Config` of a TOML file or of a bundled configuration's name (``"driveline"``; ``None``: the
    defaults), then ``overrides`` (field names).

    An unknown section or key, a wrong type or a bad value raises ``ValueError`` naming the file and key.
    """
    values = {}
    if isinstance(path, str) and not path.endswith(".toml") and os.sep not in path:
        bundled = configs_dir() / f"{path}.toml"
        if not bundled.is_file():
            known = ", ".join(sorted(p.stem for p in configs_dir().glob("*.toml")))
            raise ValueError(f"no bundled configuration {path!r} (bundled: {known}); or give a .toml path")
        path = bundled
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"{path}: no such configuration file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"{path}: not valid TOML ({e})") from None
        fields = {(f.metadata["section"], _key(f)): f for f in dataclasses.fields(Config)}
        sections = {s for s, _ in fields}
        for section, table in data.items():
            if section not in sections or not isinstance(table, dict):
                raise ValueError(
                    f"{path}: unknown section [{section}]; sections: {', '.join(sorted(sections))}"
                )
            for key, v in table.items():
                f = fields.get((section, key))
                if f is None:
                    keys = [k for s, k in fields if s == section]
                    raise ValueError(
                        f"{path}: unknown key {section}.{key}; [{section}] has {', '.join(keys)}"
                    )
                if isinstance(v, bool) or not isinstance(v, _types(f)):
                    raise ValueError(f"{path}: {section}.{key} = {v!r}: expected {_expected(f)}")
                if f.name in PATH_KEYS and is_path(v) and not Path(v).is_absolute():
                    v = str((path.parent / v).resolve())
                values[f.name] = tuple(v) if isinstance(v, list) else v
    values.update(overrides)
    try:
        return Config(**values)
    except ValueError as e:
        raise ValueError(f"{path or 'config'}: {str(e).removeprefix('config: ')}") from None
