"""Results of :func:`jaxthrow.analyze`: labelled arrays (xarray, saved as NetCDF) and a per-trial summary.

A results folder holds ``results.nc`` (every array of every trial), ``summary.csv`` (one row per trial, units
in the column names), ``config.toml`` (the configuration that made it), a copy of the marker mapping (and of a
body-segment table) when the configuration names a file, ``mapping.toml`` (``bsip.csv``), to which
``config.toml`` refers relatively, and, from :mod:`jaxthrow.report`, figures and a report. :func:`load` reads a
folder back; ``jaxthrow analyze FILE --config DIR/config.toml``, from any directory, analyses a trial again
exactly as it was.

Units, the one convention: **SI in** ``results.nc`` **and in every array** (m, kg, s, N, N m; angles in rad,
angular velocities in rad/s, angular accelerations in rad/s^2; time in s from ball release); the **reports,
figures and** ``summary.csv`` **show angles in deg, angular velocities in deg/s and times in ms** (the column
names and axis labels say so). Every data variable of ``results.nc`` carries ``units`` and ``long_name``
attributes (``units = "1"``: dimensionless, a flag, a count or text), through :meth:`Results.save` and
:func:`load`.

Dimensions and coordinates: ``trial`` (names), ``time`` (s, 0 at ball release), ``dof`` (the model's DOF
names: 13, or 14 with the lab-marker fit's ``elbow_VV``), ``source`` (the DOF names: each generalized force, or
for ``elbow_VV`` its prescribed motion; ``V``: velocity-dependent; ``g``: gravity), ``component``
(:data:`jaxthrow.VELOCITY_COMPONENT_NAMES`), ``marker``, ``joint`` (shoulder, elbow, wrist), ``axis``
(x, y, z of the joint's proximal segment). Per trial, its attributes (``source_file``, ``handedness``,
``body_mass_kg``, ``release_time_s``, ``filter``, ``ik_markers``, ``calibration_iterations``, ``static_file``:
the static trial that calibrated the subject, ``read_as``: what the readers and the mapping did, :func:`read_as`)
are stored in ``results.nc`` as ``trial``-indexed variables.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from .calibration import parameters
from .config import Config, is_path, load_config
from .gaps import describe as describe_gaps
from .iaa import VELOCITY_COMPONENT_NAMES

SUMMARY_COLUMNS = (
    "trial",
    "source_file",
    "handedness",
    "body_mass_kg",
    "release_time_s",
    "release_hand_speed_m_s",
    "hand_speed_peak_m_s",
    "shoulder_ir_velocity_peak_deg_s",
    "shoulder_ir_velocity_peak_time_ms",
    "elbow_extension_velocity_peak_deg_s",
    "elbow_extension_velocity_peak_time_ms",
    "shoulder_er_max_deg",
    "shoulder_er_max_time_ms",
    "elbow_varus_moment_peak_Nm",
    "elbow_varus_moment_peak_time_ms",
    "shoulder_ir_moment_peak_Nm",
    "shoulder_ir_moment_peak_time_ms",
    "marker_residual_mean_mm",
    "marker_residual_max_mm",
    "ik_converged_fraction",
    "resimulation_error_max_mm",
    "driveline_shoulder_ir_velocity_peak_deg_s",
    "driveline_elbow_extension_velocity_peak_deg_s",
    "driveline_shoulder_er_max_deg",
    "upper_arm_length_m",
    "forearm_length_m",
    "carrying_angle_deg",
)


def _dof_units(kind: str) -> str:
    lin = {"q": "m", "qd": "m/s", "qdd": "m/s^2", "tau": "N"}[kind]
    rot = {"q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N m"}[kind]
    return f"{rot} (revolute DOFs); {lin} (prismatic DOFs; dof_type says which)"


_VARS = {  # name: (dims, units, long name)
    "q": (("time", "dof"), _dof_units("q"), "joint coordinates (inverse kinematics)"),
    "qd": (("time", "dof"), _dof_units("qd"), "joint velocities (spline derivative)"),
    "qdd": (("time", "dof"), _dof_units("qdd"), "joint accelerations (spline derivative)"),
    "tau": (("time", "dof"), _dof_units("tau"), "generalized forces, M qdd - V - g (inverse dynamics)"),
    "induced_acceleration": (
        ("time", "dof", "source"),
        _dof_units("qdd"),
        "acceleration of each DOF induced by each source, M^-1 (column)",
    ),
    "velocity_component": (
        ("time", "dof", "component"),
        _dof_units("tau"),
        "the 15 kinematic components of V (Eqs. 6-7), as generalized forces",
    ),
    "component_acceleration": (
        ("time", "dof", "component"),
        _dof_units("qdd"),
        "acceleration induced by each component of V",
    ),
    "joint_moment": (
        ("time", "joint", "axis"),
        "N m",
        "moment at the joint centre on the distal side, proximal segment's axes",
    ),
    "joint_force": (
        ("time", "joint", "axis"),
        "N",
        "force at the joint centre on the distal side, proximal segment's axes",
    ),
    "elbow_varus_moment": (
        ("time",),
        "N m",
        "elbow varus moment (positive resists valgus; jaxthrow.clinical_moments)",
    ),
    "shoulder_ir_moment": (
        ("time",),
        "N m",
        "shoulder internal-rotation moment (positive internal; jaxthrow.clinical_moments)",
    ),
    "hand_speed": (
        ("time",),
        "m/s",
        "speed of MP (the hand: the paper's 3rd metacarpophalangeal joint, or the mapping's stand-in for it)",
    ),
    "marker_residual_mm": (("time", "marker"), "mm", "distance of each model marker from its measurement"),
    "ik_converged": (("time",), "1", "inverse kinematics converged at this frame"),
    "contribution": (
        ("dof", "source"),
        _dof_units("qd"),
        "induced acceleration integrated from integral_start_s to release (trunk: to peak speed)",
    ),
    "window_end_s": (("dof",), "s", "end of each DOF's integrated contribution (release; trunk: peak speed)"),
    "component_contribution": (
        ("dof", "component"),
        _dof_units("qd"),
        "component acceleration integrated as contribution",
    ),
    "resimulation_error_mm": (("marker",), "mm", "marker distance, forward re-simulation vs IK, at release"),
    "cutoff_hz": (("marker",), "Hz", "low-pass cutoff of each marker"),
    "measured_markers": (("time", "marker", "axis"), "m", "filtered, resampled markers (model frame)"),
    "marker_weight": (("marker",), "1", "weight of each marker in the IK fit (0: not fitted)"),
    "marker_offset": (("marker", "axis"), "m", "each marker's place in its body's frame (calibrated)"),
    "shoulder_position": (("axis",), "m", "shoulder joint centre in the trunk frame (calibrated)"),
    "upper_arm_length": ((), "m", "shoulder centre to elbow centre (calibrated)"),
    "forearm_length": ((), "m", "elbow centre to wrist centre (calibrated)"),
    "carrying_angle": ((), "rad", "forearm tilt out of the plane normal to the flexion axis (calibrated)"),
    "flexion_axis": (("axis",), "1", "elbow flexion axis in the upper arm's frame (calibrated)"),
    "pronation_axis": (("axis",), "1", "pronation axis in the forearm's frame (calibrated)"),
    "calibration_rms_mm": (("marker",), "mm", "each marker's RMS residual over the calibration frames"),
    "driveline_metrics": (
        ("driveline_metric",),
        "deg/s or deg",
        "Driveline's (Visual3D) arm metrics from the lab markers (jaxthrow.isb; NaN: no markers)",
    ),
}
DRIVELINE_METRICS = (
    "max_shoulder_internal_rotational_velo",
    "max_elbow_extension_velo",
    "max_shoulder_external_rotation",
)


_COORD_ATTRS = {  # coordinate: (units, long name)
    "time": ("s", "time from ball release"),
    "dof": ("1", "degree of freedom of the model"),
    "dof_type": ("1", "the DOF's joint type: revolute (an angle) or prismatic (a translation)"),
    "source": (
        "1",
        (
            "induced-acceleration source: each DOF's generalized force (elbow_VV: its prescribed motion), V "
            "(velocity-dependent), g (gravity)"
        ),
    ),
    "component": ("1", "kinematic component of V (Hirashima et al. 2008, Eqs. 6-7)"),
    "marker": ("1", "model marker: the seven virtual markers, then the lab markers"),
    "driveline_metric": ("1", "Driveline's metric name"),
    "joint": ("1", "joint"),
    "axis": ("1", "x, y, z of the frame the variable names"),
    "segment": ("1", "segment of the model"),
}
_TRIAL_VARS = {  # per-trial attribute stored as a variable: (units, long name)
    "source_file": ("1", "the marker file the trial was read from"),
    "handedness": ("1", "throwing hand (a left-hander's markers are mirrored y -> -y)"),
    "body_mass_kg": ("kg", "body mass"),
    "release_time_s": ("s", "ball release, from the file's first frame"),
    "filter": ("1", "what was low-passed"),
    "ik_markers": ("1", "the markers the IK fitted (lab or virtual)"),
    "ik_method": ("1", "the IK: frames (each frame apart) or trajectory (all frames, a smoothness prior)"),
    "calibration_iterations": ("1", "subject calibration steps (-1: no calibration)"),
    "static_file": ("1", "the static trial the subject was calibrated from (empty: the trial's own frames)"),
    "read_as": ("1", "what the readers and the mapping did, one line each"),
    "filled_gaps": (
        "1",
        "gaps filled by a cubic spline (gaps.max_fill_s): marker frames first-last of the file",
    ),
    "segment_mass_kg": ("kg", "mass of each segment"),
}


def trial_name(trial) -> str:
    """A trial's name in the results: its metadata's (``trial``, else ``session_pitch``), else its file's stem."""
    return trial.metadata.get("trial") or trial.metadata.get("session_pitch") or trial.path.stem


def _read_as(prepared, config: Config, name: str) -> list[str]:
    """What was done to the trial on its way in (:func:`read_as`)."""
    trial = prepared.trial
    notes = list(trial.notes)
    if not any("converted" in n or "units" in n.lower() or "Units" in n for n in notes):
        notes.insert(0, f"coordinates in {trial.units}, as read (no unit conversion)")
    how = (
        "detected (the faster wrist)"
        if config.handedness == "auto"
        else "given (markers.handedness or --hand)"
    )
    notes.append(f"{prepared.handedness}-handed, {how}")
    if prepared.handedness == "left":
        notes.append(
            "left-hander mirrored y -> -y in the model frame, so that the analysis sees a right-hander"
        )
    base = trial_name(trial)
    if name != base:
        notes.append(f"trial name {base!r} already taken in this batch; named {name!r}")
    return notes


def read_as(ds: xr.Dataset) -> list[str]:
    """What the readers, the mapping and the batch did to one trial's data before the analysis, one sentence
    each: units converted, prefixes stripped, gaps, the handedness detected or given and a left-hander mirrored,
    a duplicate trial name renamed (from the trial's ``notes`` and the pipeline's choices)."""
    text = str(ds.attrs.get("read_as", ""))
    return [s for s in text.split("\n") if s]


def trial_dataset(prepared, analysis, config: Config, name: str) -> xr.Dataset:
    """One trial's :class:`xarray.Dataset` from :func:`jaxthrow.pipeline.prepare` and its analysis."""
    a = analysis._asdict()
    a["ik_converged"] = a.pop("converged")
    a["measured_markers"] = prepared.markers[prepared.margin : len(prepared.markers) - prepared.margin]
    a["cutoff_hz"] = prepared.cutoff_hz
    m = prepared.model
    a["marker_weight"] = prepared.weights
    a["marker_offset"] = np.asarray(m.marker_offset)
    theta = np.asarray(parameters(m))
    a["shoulder_position"], a["upper_arm_length"], a["forearm_length"], a["carrying_angle"] = (
        theta[:3],
        theta[3],
        theta[4],
        theta[5],
    )
    a["flexion_axis"] = np.asarray(m.joint_axis[m.dof_index("elbow_EF")])
    a["pronation_axis"] = np.asarray(m.joint_axis[m.dof_index("elbow_PS")])
    cal = prepared.calibration
    a["calibration_rms_mm"] = np.full(len(m.marker_names), np.nan) if cal is None else np.asarray(cal.rms_mm)
    dl = prepared.driveline
    a["driveline_metrics"] = np.full(3, np.nan) if dl is None else np.asarray(dl, dtype=float)
    data = {k: (dims, np.asarray(a[k]), {"units": u, "long_name": ln}) for k, (dims, u, ln) in _VARS.items()}
    coords = {
        "time": np.asarray(a["t"]),
        "dof": list(m.dof_names),
        "source": list(m.dof_names) + ["V", "g"],
        "component": list(VELOCITY_COMPONENT_NAMES),
        "marker": list(prepared.model.marker_names),
        "driveline_metric": list(DRIVELINE_METRICS),
        "joint": ["shoulder", "elbow", "wrist"],
        "axis": ["x", "y", "z"],
    }
    coords = {k: (k, v, dict(zip(("units", "long_name"), _COORD_ATTRS[k]))) for k, v in coords.items()}
    coords["dof_type"] = (
        "dof",
        list(m.joint_types),
        dict(zip(("units", "long_name"), _COORD_ATTRS["dof_type"])),
    )
    attrs = {
        "trial": name,
        "source_file": str(prepared.trial.path),
        "handedness": prepared.handedness,
        "body_mass_kg": prepared.body_mass_kg,
        "release_time_s": prepared.release_time_s,
        "filter": (
            f"joint angles low-passed at {config.cutoff_hz:g} Hz after IK of the unfiltered markers"
            if config.domain == "angles"
            else "unfiltered markers, all frames fitted at once with a prior on q's "
            f"{('acceleration', 'jerk')[config.ik_smoothing - 2]} (at the fitted markers' median cutoff_hz)"
            if config.ik_method == "trajectory"
            else "markers low-passed before IK (cutoff_hz per marker)"
        ),
        "window_start_s": config.integral_start_s,
        "integral_start_s": config.integral_start_s,
        "resimulation_start_s": config.resimulation_start_s,
        "segment_mass_kg": np.asarray(prepared.model.segment_mass),
        "segment_names": " ".join(prepared.model.segment_names),
        "ik_markers": "lab" if cal is not None else "virtual",
        "ik_method": config.ik_method,
        "calibration_iterations": -1 if cal is None else int(cal.iterations),
        "static_file": getattr(prepared, "static_file", ""),
        "read_as": "\n".join(_read_as(prepared, config, name)),
        "filled_gaps": describe_gaps(getattr(prepared, "filled_gaps", ()), prepared.trial.rate),
    }
    return xr.Dataset(data, coords, attrs)


def _peak(ds: xr.Dataset, y: np.ndarray):
    k = int(np.argmax(y))
    return float(y[k]), 1e3 * float(ds.time[k])


def summary_row(ds: xr.Dataset) -> dict:
    """The summary of one trial's dataset (see :data:`SUMMARY_COLUMNS`; angles in degrees)."""
    qd, q = ds.qd.sel, ds.q.sel
    deg = np.degrees
    ir, ir_t = _peak(ds, deg(qd(dof="shoulder_IE").values))
    ext, ext_t = _peak(ds, -deg(qd(dof="elbow_EF").values))
    er, er_t = _peak(ds, -deg(q(dof="shoulder_IE").values))
    varus, varus_t = _peak(ds, ds.elbow_varus_moment.values)
    irm, irm_t = _peak(ds, ds.shoulder_ir_moment.values)
    zero = int(np.argmin(np.abs(ds.time.values)))
    fitted = ds.marker_residual_mm.isel(marker=np.flatnonzero(ds.marker_weight.values > 0))
    dl = ds.driveline_metrics.values
    row = {
        "trial": ds.attrs["trial"],
        "source_file": ds.attrs["source_file"],
        "handedness": ds.attrs["handedness"],
        "body_mass_kg": ds.attrs["body_mass_kg"],
        "release_time_s": ds.attrs["release_time_s"],
        "release_hand_speed_m_s": float(ds.hand_speed[zero]),
        "hand_speed_peak_m_s": float(ds.hand_speed.max()),
        "shoulder_ir_velocity_peak_deg_s": ir,
        "shoulder_ir_velocity_peak_time_ms": ir_t,
        "elbow_extension_velocity_peak_deg_s": ext,
        "elbow_extension_velocity_peak_time_ms": ext_t,
        "shoulder_er_max_deg": er,
        "shoulder_er_max_time_ms": er_t,
        "elbow_varus_moment_peak_Nm": varus,
        "elbow_varus_moment_peak_time_ms": varus_t,
        "shoulder_ir_moment_peak_Nm": irm,
        "shoulder_ir_moment_peak_time_ms": irm_t,
        "marker_residual_mean_mm": float(fitted.mean()),
        "marker_residual_max_mm": float(fitted.max()),
        "ik_converged_fraction": float(ds.ik_converged.mean()),
        "resimulation_error_max_mm": float(ds.resimulation_error_mm.max()),
        "driveline_shoulder_ir_velocity_peak_deg_s": float(dl[0]),
        "driveline_elbow_extension_velocity_peak_deg_s": float(dl[1]),
        "driveline_shoulder_er_max_deg": float(dl[2]),
        "upper_arm_length_m": float(ds.upper_arm_length),
        "forearm_length_m": float(ds.forearm_length),
        "carrying_angle_deg": float(np.degrees(ds.carrying_angle)),
    }
    return row


@dataclass
class Results:
    """Labelled results of one or more trials: ``datasets`` (one :class:`xarray.Dataset` per trial, in
    order; schema in the module docstring), their ``summary`` rows, the ``config`` and the ``failures``
    (``{file: reason}`` of trials that could not be analysed)."""

    datasets: list[xr.Dataset]
    config: Config
    failures: dict[str, str] = field(default_factory=dict)
    title: str | None = None  # the report's title (jaxthrow.report.write), kept in results.nc

    @property
    def summary(self) -> list[dict]:
        return [summary_row(ds) for ds in self.datasets]

    @property
    def names(self) -> list[str]:
        return [ds.attrs["trial"] for ds in self.datasets]

    def __getitem__(self, key: int | str) -> xr.Dataset:
        return self.datasets[key if isinstance(key, int) else self.names.index(key)]

    def save(self, folder: str | os.PathLike) -> list[Path]:
        """Write ``results.nc`` (a group per trial is not NetCDF-3: the trials are concatenated along ``trial``,
        each trial's attributes as ``trial``-indexed variables), ``summary.csv`` and ``config.toml``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = [folder / "results.nc", folder / "summary.csv", folder / "config.toml"]
        stacked = xr.concat(
            [_attrs_as_vars(ds) for ds in self.datasets],
            dim="trial",
            data_vars="all",
            coords="minimal",
            combine_attrs="drop",
        )
        stacked = stacked.assign_coords(trial=self.names)
        for k, v in stacked.variables.items():  # concat keeps no attributes: every variable gets its own back
            units, long_name = (
                _VARS[k][1:] if k in _VARS else _TRIAL_VARS.get(k) or _COORD_ATTRS.get(k, (None, None))
            )
            if k == "trial":
                units, long_name = "1", "trial name"
            v.attrs.update({"units": units, "long_name": long_name})
        stacked.attrs = {"jaxthrow": "results of jaxthrow.analyze", "failures": json.dumps(self.failures)}
        if self.title:
            stacked.attrs["title"] = self.title
        _atomic(paths[0], lambda p: stacked.to_netcdf(p, engine="scipy"))

        def summary(p):
            with open(p, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS)
                w.writeheader()
                for row in self.summary:
                    w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})

        _atomic(paths[1], summary)
        config = self.config
        for key, name in (("mapping", "mapping.toml"), ("bsip", "bsip.csv")):
            value = getattr(config, key)
            # a file, not a bundled name: copied beside config.toml, which names it relatively
            if is_path(value):
                source, copy = Path(value), folder / name
                if not copy.exists() or not copy.samefile(source):
                    shutil.copyfile(source, copy)
                paths.append(copy)
                config = config.replace(**{key: name})
        _atomic(paths[2], lambda p: p.write_text(config.to_toml()))
        return paths


def _atomic(path: Path, write):
    """``write(tmp)`` to a temporary file beside ``path``, then moved onto it (``os.replace``): an interrupted
    write never leaves a truncated file."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    write(tmp)
    os.replace(tmp, path)


_TRIAL_ATTRS = tuple(k for k in _TRIAL_VARS if k != "segment_mass_kg")  # the scalar ones
# absent from older folders
_OPTIONAL_ATTRS = {"read_as": "", "filled_gaps": "", "ik_method": "frames", "static_file": ""}


def _attrs_as_vars(ds: xr.Dataset) -> xr.Dataset:
    ds = ds.copy()
    for k in _TRIAL_ATTRS:
        ds[k] = ((), ds.attrs.get(k, _OPTIONAL_ATTRS.get(k)))
    ds["segment_mass_kg"] = (("segment",), ds.attrs["segment_mass_kg"], {"units": "kg"})
    ds = ds.assign_coords(segment=ds.attrs["segment_names"].split())
    return ds


def load(folder: str | os.PathLike) -> Results:
    """Read a results folder written by :meth:`Results.save`."""
    folder = Path(folder)
    path = folder / "results.nc"
    if not path.is_file():
        raise ValueError(f"{folder}: no results.nc (not a jaxthrow results folder)")
    config = load_config(folder / "config.toml")
    with xr.open_dataset(path, engine="scipy") as f:
        stacked = f.load()
    for k, v in _OPTIONAL_ATTRS.items():
        if k not in stacked.variables:
            stacked[k] = (("trial",), np.full(stacked.sizes["trial"], v, dtype=object))
    missing = sorted((set(_VARS) | set(_TRIAL_ATTRS)) - set(stacked.variables))
    if missing:
        raise ValueError(
            f"{path}: written by another version of jaxthrow (no {', '.join(missing)}); analyse the trials again"
        )
    datasets = []
    for i, name in enumerate(stacked.trial.values):
        ds = stacked.isel(trial=i).drop_vars("trial")
        attrs = {k: ds[k].item() for k in _TRIAL_ATTRS}
        attrs["segment_mass_kg"] = ds.segment_mass_kg.values
        attrs["segment_names"] = " ".join(str(s) for s in ds.segment.values)
        ds = ds.drop_vars([*_TRIAL_ATTRS, "segment_mass_kg", "segment"])
        ds.attrs = {
            "trial": str(name),
            **attrs,
            "window_start_s": config.integral_start_s,
            "integral_start_s": config.integral_start_s,
            "resimulation_start_s": config.resimulation_start_s,
        }
        datasets.append(ds)
    return Results(
        datasets, config, json.loads(stacked.attrs.get("failures", "{}")), stacked.attrs.get("title")
    )
