"""Results of :func:`jaxthrow.analyze`: labelled arrays (xarray, saved as NetCDF) and a per-trial summary.

A results folder holds ``results.nc`` (every array of every trial), ``summary.csv`` (one row per trial, units
in the column names), ``config.toml`` (the configuration that made it) and, from :mod:`jaxthrow.report`,
figures and a report. :func:`load` reads a folder back.

Dimensions and coordinates: ``trial`` (names), ``time`` (s, 0 at ball release), ``dof`` (the 13 DOF names),
``source`` (the 13 DOF names: each generalized force; ``V``: velocity-dependent; ``g``: gravity), ``component``
(:data:`jaxthrow.VELOCITY_COMPONENT_NAMES`), ``marker``, ``joint`` (shoulder, elbow, wrist), ``axis``
(x, y, z of the joint's proximal segment). Every variable has ``units`` and ``long_name`` attributes.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from .calibration import parameters
from .config import Config, load_config
from .iaa import VELOCITY_COMPONENT_NAMES
from .models import HIRASHIMA_DOFS

SUMMARY_COLUMNS = (
    "trial", "source_file", "handedness", "body_mass_kg", "release_time_s", "release_hand_speed_m_s",
    "hand_speed_peak_m_s", "shoulder_ir_velocity_peak_deg_s", "shoulder_ir_velocity_peak_time_ms",
    "elbow_extension_velocity_peak_deg_s", "elbow_extension_velocity_peak_time_ms", "shoulder_er_max_deg",
    "shoulder_er_max_time_ms", "elbow_varus_moment_peak_Nm", "elbow_varus_moment_peak_time_ms",
    "shoulder_ir_moment_peak_Nm", "shoulder_ir_moment_peak_time_ms", "marker_residual_mean_mm",
    "marker_residual_max_mm", "ik_converged_fraction", "resimulation_error_max_mm",
    "driveline_shoulder_ir_velocity_peak_deg_s", "driveline_elbow_extension_velocity_peak_deg_s",
    "driveline_shoulder_er_max_deg", "upper_arm_length_m", "forearm_length_m", "carrying_angle_deg",
)  # fmt: skip
_PRISMATIC = 3  # the first three DOFs are translations


def _dof_units(kind: str) -> str:
    lin = {"q": "m", "qd": "m/s", "qdd": "m/s^2", "tau": "N"}[kind]
    rot = {"q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N m"}[kind]
    return f"{lin} (trunk_FB, trunk_UD, trunk_RL); {rot} (the others)"


_VARS = {  # name: (dims, units, long name)
    "q": (("time", "dof"), _dof_units("q"), "joint coordinates (inverse kinematics)"),
    "qd": (("time", "dof"), _dof_units("qd"), "joint velocities (spline derivative)"),
    "qdd": (("time", "dof"), _dof_units("qdd"), "joint accelerations (spline derivative)"),
    "tau": (("time", "dof"), _dof_units("tau"), "generalized forces, M qdd - V - g (inverse dynamics)"),
    "induced_acceleration": (("time", "dof", "source"), _dof_units("qdd"),
                             "acceleration of each DOF induced by each source, M^-1 (column)"),
    "velocity_component": (("time", "dof", "component"), _dof_units("tau"),
                           "the 15 kinematic components of V (Eqs. 6-7), as generalized forces"),
    "component_acceleration": (("time", "dof", "component"), _dof_units("qdd"),
                               "acceleration induced by each component of V"),
    "joint_moment": (("time", "joint", "axis"), "N m", "moment at the joint centre on the distal side, "
                     "proximal segment's axes"),
    "joint_force": (("time", "joint", "axis"), "N", "force at the joint centre on the distal side, "
                    "proximal segment's axes"),
    "elbow_varus_moment": (("time",), "N m", "elbow varus moment (positive resists valgus)"),
    "shoulder_ir_moment": (("time",), "N m", "shoulder internal-rotation moment"),
    "hand_speed": (("time",), "m/s", "speed of MP (3rd metacarpophalangeal joint)"),
    "marker_residual_mm": (("time", "marker"), "mm", "distance of each model marker from its measurement"),
    "ik_converged": (("time",), "1", "inverse kinematics converged at this frame"),
    "contribution": (("dof", "source"), _dof_units("qd"),
                     "induced acceleration integrated from integral_start_s to release (trunk: to peak speed)"),
    "window_end_s": (("dof",), "s", "end of each DOF's integrated contribution (release; trunk: peak speed)"),
    "component_contribution": (("dof", "component"), _dof_units("qd"),
                               "component acceleration integrated as contribution"),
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
    "driveline_metrics": (("driveline_metric",), "deg/s or deg",
                          "Driveline's (Visual3D) arm metrics from the lab markers (jaxthrow.isb; NaN: no markers)"),
}  # fmt: skip
DRIVELINE_METRICS = ("max_shoulder_internal_rotational_velo", "max_elbow_extension_velo",
                     "max_shoulder_external_rotation")  # fmt: skip


def trial_dataset(prepared, analysis, config: Config, name: str) -> xr.Dataset:
    """One trial's :class:`xarray.Dataset` from :func:`jaxthrow.pipeline.prepare` and its analysis."""
    a = analysis._asdict()
    a["ik_converged"] = a.pop("converged")
    a["measured_markers"] = prepared.markers
    a["cutoff_hz"] = prepared.cutoff_hz
    m = prepared.model
    a["marker_weight"] = prepared.weights
    a["marker_offset"] = np.asarray(m.marker_offset)
    theta = np.asarray(parameters(m))
    a["shoulder_position"], a["upper_arm_length"], a["forearm_length"], a["carrying_angle"] = (
        theta[:3], theta[3], theta[4], theta[5]
    )
    a["flexion_axis"] = np.asarray(m.joint_axis[m.dof_index("elbow_EF")])
    a["pronation_axis"] = np.asarray(m.joint_axis[m.dof_index("elbow_PS")])
    cal = prepared.calibration
    a["calibration_rms_mm"] = np.full(len(m.marker_names), np.nan) if cal is None else np.asarray(cal.rms_mm)
    dl = prepared.driveline
    a["driveline_metrics"] = np.full(3, np.nan) if dl is None else np.asarray(dl, dtype=float)
    data = {k: (dims, np.asarray(a[k]), {"units": u, "long_name": ln}) for k, (dims, u, ln) in _VARS.items()}
    coords = {
        "time": ("time", np.asarray(a["t"]), {"units": "s", "long_name": "time from ball release"}),
        "dof": list(HIRASHIMA_DOFS),
        "source": list(HIRASHIMA_DOFS) + ["V", "g"],
        "component": list(VELOCITY_COMPONENT_NAMES),
        "marker": list(prepared.model.marker_names),
        "driveline_metric": list(DRIVELINE_METRICS),
        "joint": ["shoulder", "elbow", "wrist"],
        "axis": ["x", "y", "z"],
    }
    attrs = {
        "trial": name,
        "source_file": str(prepared.trial.path),
        "handedness": prepared.handedness,
        "body_mass_kg": prepared.body_mass_kg,
        "release_time_s": prepared.release_time_s,
        "filter": (f"joint angles low-passed at {config.cutoff_hz:g} Hz after IK of the unfiltered markers"
                   if config.domain == "angles" else "markers low-passed before IK (cutoff_hz per marker)"),
        "window_start_s": config.integral_start_s,
        "integral_start_s": config.integral_start_s,
        "resimulation_start_s": config.resimulation_start_s,
        "segment_mass_kg": np.asarray(prepared.model.segment_mass),
        "segment_names": " ".join(prepared.model.segment_names),
        "ik_markers": "lab" if cal is not None else "virtual",
        "calibration_iterations": -1 if cal is None else int(cal.iterations),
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
        "shoulder_ir_velocity_peak_deg_s": ir, "shoulder_ir_velocity_peak_time_ms": ir_t,
        "elbow_extension_velocity_peak_deg_s": ext, "elbow_extension_velocity_peak_time_ms": ext_t,
        "shoulder_er_max_deg": er, "shoulder_er_max_time_ms": er_t,
        "elbow_varus_moment_peak_Nm": varus, "elbow_varus_moment_peak_time_ms": varus_t,
        "shoulder_ir_moment_peak_Nm": irm, "shoulder_ir_moment_peak_time_ms": irm_t,
        "marker_residual_mean_mm": float(fitted.mean()),
        "marker_residual_max_mm": float(fitted.max()),
        "ik_converged_fraction": float(ds.ik_converged.mean()),
        "resimulation_error_max_mm": float(ds.resimulation_error_mm.max()),
        "driveline_shoulder_ir_velocity_peak_deg_s": float(dl[0]),
        "driveline_elbow_extension_velocity_peak_deg_s": float(dl[1]),
        "driveline_shoulder_er_max_deg": float(dl[2]),
        "upper_arm_length_m": float(ds.upper_arm_length), "forearm_length_m": float(ds.forearm_length),
        "carrying_angle_deg": float(np.degrees(ds.carrying_angle)),
    }  # fmt: skip
    return row


@dataclass
class Results:
    """Labelled results of one or more trials: ``datasets`` (one :class:`xarray.Dataset` per trial, in
    order; schema in the module docstring), their ``summary`` rows, the ``config`` and the ``failures``
    (``{file: reason}`` of trials that could not be analysed)."""

    datasets: list[xr.Dataset]
    config: Config
    failures: dict[str, str] = field(default_factory=dict)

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
            [_attrs_as_vars(ds) for ds in self.datasets], dim="trial", data_vars="all", coords="minimal",
            combine_attrs="drop",
        )
        stacked = stacked.assign_coords(trial=self.names)
        stacked.attrs = {"jaxthrow": "results of jaxthrow.analyze", "failures": json.dumps(self.failures)}
        stacked.to_netcdf(paths[0], engine="scipy")
        with open(paths[1], "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS)
            w.writeheader()
            for row in self.summary:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        paths[2].write_text(self.config.to_toml())
        return paths


_TRIAL_ATTRS = ("source_file", "handedness", "body_mass_kg", "release_time_s", "filter", "ik_markers",
                "calibration_iterations")


def _attrs_as_vars(ds: xr.Dataset) -> xr.Dataset:
    ds = ds.copy()
    for k in _TRIAL_ATTRS:
        ds[k] = ((), ds.attrs[k])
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
            "trial": str(name), **attrs, "window_start_s": config.integral_start_s,
            "integral_start_s": config.integral_start_s, "resimulation_start_s": config.resimulation_start_s,
        }  # fmt: skip
        datasets.append(ds)
    return Results(datasets, config, json.loads(stacked.attrs.get("failures", "{}")))
