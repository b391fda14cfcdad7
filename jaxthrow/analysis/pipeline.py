"""The analysis pipeline: markers of a trial -> joint kinematics -> dynamics -> labelled results.

Stages (the paper's Section 2; every choice in a :class:`jaxthrow.config.Config`):

1. **Markers** (NumPy, at the boundary): the lab's markers mapped to the model's virtual markers, and the
   mapping's lab markers taken as they are (:func:`jaxthrow.mapping.map_markers`; left-handers mirrored).
2. **Filter**: each virtual marker low-passed by the zero-lag Butterworth filter at its own cutoff from
   Winter's residual analysis (pooled over its 3 coordinates), or at a fixed cutoff. With
   ``filter.domain = "angles"`` the IK fits the unfiltered markers instead and the joint coordinates are
   low-passed after it (stage 6); the filtered markers then serve only the release and the subject model.
3. **Release**: the peak speed of the release marker (MP) on the filtered markers' spline, plus an offset,
   or the trial's own release time; time is re-zeroed there.
4. **Resample**: not-a-knot cubic splines of the filtered markers evaluated on a fixed grid around release,
   ``start_s .. end_s`` at ``rate_hz`` (the paper: 2000 Hz). Every trial gets the same grid length, so one
   compiled analysis serves every trial (no padding needed; a trial that does not cover the window is refused).
5. **Subject model** from the resampled virtual markers (:func:`jaxthrow.models.hirashima2008_from_markers`;
   segment lengths are medians over the window) and start poses (:func:`jaxthrow.ik.initial_poses`). With lab
   markers (``ik.markers``), the **subject calibration** (:func:`calibrate_subject`): the lab markers' offsets
   guessed in their segments, then the shoulder centre, arm lengths, elbow anatomy, offsets and the poses of
   ``calibration.frames`` frames fitted together (:func:`jaxthrow.calibration.calibrate`), and the model rebuilt
   with them (its segment parameters scaled to the calibrated lengths).
6. **IK** at every grid frame (:func:`jaxthrow.inverse_kinematics`: with lab markers, the lab markers
   weighted as the mapping says, every frame at once from the calibration's poses interpolated; with virtual
   markers frame after frame); with ``ik.method = "trajectory"``, those fits of the unfiltered markers are the
   start of one fit of all frames with a smoothness prior (:func:`_trajectory_ik`, over the window and
   ``TRAJECTORY_MARGIN_S`` either side). Then ``qd``, ``qdd`` from a not-a-knot spline through ``q``.
7. **Dynamics** per frame, the ball in the hand before release and gone from 0 ms on: generalized forces
   (RNEA), joint loads and the clinical moments, induced accelerations (15 sources), the 15 velocity
   components and the accelerations they induce, the hand's speed.
8. **Integrals** of each induced acceleration from ``integral_start_s`` to release (trunk DOFs: to the time
   of their peak speed), and the **forward re-simulation** check from ``resimulation_start_s`` to release.

Stages 2-8 are pure JAX; :func:`analyze_many` vmaps 4-8 over trials (the subject models stacked).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..rbd import _cache, _guards
from ..rbd.dynamics import assume_structure, common_structure, joint_loads, rnea
from ..rbd.kinematics import BaseMotion, forward_kinematics, marker_positions
from ..rbd.model import Model, Point
from ..throwing import metadata
from ..throwing.mapping import MarkerMapping, lab_name, load_mapping, map_markers, throwing_side
from ..throwing.models import (
    ELBOW_VARUS,
    HIRASHIMA_MARKERS,
    hirashima2008,
    hirashima2008_from_markers,
    release_ball,
)
from ..throwing.trial import Trial
from . import _trajectory, calibration, checks, gaps, isb
from .config import Config
from .iaa import induced_and_component_accelerations, prescribed_accelerations, velocity_components
from .ik import initial_poses, input_checks, inverse_kinematics
from .results import Results, trial_dataset, trial_name
from .signal import filtfilt, residual_cutoff, spline_eval, spline_fit
from .simulate import marker_errors_mm, resimulate

JOINTS = ("shoulder", "elbow", "wrist")
_JOINT_DOF = {"shoulder": "shoulder_FE", "elbow": "elbow_EF", "wrist": "wrist_FE"}  # first DOF of each joint
# (first shoulder DOF, first elbow DOF, elbow flexion DOF, forearm body) of the 13-DOF model and the 7-DOF arm
CLINICAL_DOFS = {
    13: ("shoulder_FE", "elbow_EF", "elbow_EF", "elbow_PS"),
    7: ("shoulder_AA", "elbow_PS", "elbow_FE", "elbow_FE"),
}
RESIM_DT = 0.25e-3  # the paper's RK4 step (s)
# DOFs the IAA moves as measured rather than by their generalized forces (iaa.prescribed_accelerations): a varus
# held by ligaments and bone is a constraint, as the paper's 13-DOF hinge makes it (docs/architecture.md)
PRESCRIBED_DOFS = (ELBOW_VARUS,)
GIVEN_OFFSET_SD = 1e-3  # m: how closely the calibration holds an offset coordinate that a mapping gives
# s: with ik.method = "trajectory", the fit spans this much more on either side of the window, then is cut to
# it. A smoothness prior's fit is poorly held at its ends (on a real pitch, the last 10 ms of a 20 Hz fit swung
# the varus moment to 3x its peak); 40 ms is twice the reach of a 10 Hz prior and fits the synthetic trials.
TRAJECTORY_MARGIN_S = 0.04


class Prepared(NamedTuple):
    """One trial after stages 1-5 (NumPy): the measured markers on the analysis grid ``markers (T, nm, 3)`` (m,
    order of ``model.marker_names``: the seven virtual markers, then the lab markers), the subject ``model``,
    per-marker ``cutoff_hz (nm,)``, ``release_time_s`` (from the trial's first frame), ``handedness``,
    ``body_mass_kg``, the IK's start ``q0`` (``(T, nq)`` every frame's, or ``(nq,)`` the first frame's), the
    markers' IK ``weights (nm,)``, the subject ``calibration`` (``None`` without lab markers) and ``driveline``,
    Driveline's three arm metrics from the lab markers (:func:`jaxthrow.isb.driveline_metrics`; ``None`` where
    the mapping lacks their markers), and the ``filled_gaps`` of the markers the mapping reads
    (:class:`jaxthrow.io.Gap`, frames of the file; :mod:`jaxthrow.gaps`); ``static_file``: the static trial whose
    frames calibrated the subject (:func:`calibrate_static`; ``""``: the trial's own frames, or no calibration)."""

    trial: Trial
    markers: np.ndarray
    model: Model
    cutoff_hz: np.ndarray
    release_time_s: float
    handedness: str
    body_mass_kg: float
    q0: np.ndarray
    weights: np.ndarray
    calibration: calibration.Calibration | None = None
    driveline: isb.DrivelineMetrics | None = None
    filled_gaps: tuple = ()
    margin: int = 0  # grid frames of markers before and after the window (ik.method = "trajectory")
    static_file: str = ""  # the static trial the subject was calibrated from ("": the trial's own frames)


def margin_frames(config: Config) -> int:
    """Grid frames fitted on either side of the window (``ik.method = "trajectory"``: ``TRAJECTORY_MARGIN_S``)."""
    return round(TRAJECTORY_MARGIN_S * config.rate_hz) if config.ik_method == "trajectory" else 0


@eqx.filter_jit
def _filtered(X, cutoff: float | None, fs: float, fc_grid: tuple, order: int):
    """``X (N, 7, 3)`` low-passed per marker at ``cutoff`` Hz, or (``None``) at each marker's residual-analysis
    cutoff; returns the markers, the cutoffs ``(7,)`` and the run-time checks (:class:`jaxthrow._guards.Flags`:
    collected, not raised in the program, so that JAX's persistent cache stores it)."""
    with _guards.collect() as flags:
        if cutoff is None:
            fc = jax.vmap(lambda x: residual_cutoff(x, fs, np.asarray(fc_grid), order).cutoff, in_axes=1)(X)
        else:
            fc = jnp.full(X.shape[1], cutoff)
        Xf = jax.vmap(lambda x, f: filtfilt(x, f, fs, order), in_axes=(1, 0), out_axes=1)(X, fc)
        return (Xf, fc), flags()


def _filter(X, cutoff: float | None, fs: float, fc_grid: tuple, order: int, where: str | None = None):
    """:func:`_filtered`'s markers and cutoffs (its program kept, :func:`_kept`), its checks raised
    (``ValueError`` naming ``where``)."""
    key = (cutoff, fs, fc_grid, order)
    (Xf, fc), flags = _kept("filter", lambda X: _filtered(X, cutoff, fs, fc_grid, order), (X,), key)
    flags.raise_any(where)
    return Xf, fc


@jax.jit
def _resampled(t, X, t_new):
    """Spline of ``X (N, ...)`` at times ``t (N,)``, evaluated at ``t_new``, with its first derivative, and the
    run-time checks (:class:`jaxthrow._guards.Flags`)."""
    with _guards.collect() as flags:
        s = spline_fit(t, X)
        return (spline_eval(s, t_new), spline_eval(s, t_new, 1)), flags()


def _resample(t, X, t_new, where: str | None = None):
    """:func:`_resampled`'s value and derivative (its program kept, :func:`_kept`), its checks raised
    (``ValueError`` naming ``where``)."""
    (y, yd), flags = _kept("resample", _resampled, (t, X, t_new))
    flags.raise_any(where)
    return y, yd


def _kept(name: str, fn, args: tuple, key=()) -> tuple[tuple, _guards.Flags]:
    """``fn(*args)``, a function of arrays (pytrees) that returns ``(outs, flags)`` (``outs`` a tuple of arrays,
    ``flags`` its :class:`jaxthrow._guards.Flags`), with its program traced once and kept, serialized, in the
    compilation cache's folder (:func:`jaxthrow._cache.exported`; ``key``: what else changes the program, e.g.
    static arguments), so that a later process neither traces nor compiles it."""
    leaves, tree = jax.tree.flatten(args)
    leaves = [x if isinstance(x, jax.Array) else np.asarray(x) for x in leaves]

    def flat(*leaves):
        outs, flags = fn(*jax.tree.unflatten(tree, leaves))
        return tuple(outs) + flags.bad + flags.index, (len(outs), flags.messages)

    out, (n, messages) = _cache.exported(name, flat, leaves, (key, str(tree)))(*leaves)
    k = len(messages)
    return tuple(out[:n]), _guards.Flags(
        tuple(out[n : n + k]), tuple(out[n + k :]), tuple(map(tuple, messages))
    )


@functools.partial(jax.jit, static_argnames="fs")
def _driveline(markers: dict, fs: float, release):
    """Driveline's three arm metrics (:func:`jaxthrow.isb.driveline_metrics`) of the lab markers ``markers`` (name
    -> ``(T, 3)``), compiled in one program rather than run op by op, and its run-time checks (``Flags``)."""
    with _guards.collect() as flags:
        return tuple(isb.driveline_metrics(isb.driveline_angles(markers, fs), fs, release)), flags()


_estimate_offsets = eqx.filter_jit(calibration.estimate_offsets)  # one program, not op by op


def _lab_markers(config: Config, mp: MarkerMapping, where: str) -> bool:
    """Whether the IK fits the mapping's lab markers (``ik.markers``)."""
    if config.ik_markers == "lab" and not mp.lab_markers:
        raise ValueError(f"{where}: ik.markers = 'lab', but the mapping {mp.path} has no [lab] section")
    return config.ik_markers == "lab" or (config.ik_markers == "auto" and bool(mp.lab_markers))


def _filter_frames(config: Config) -> int:
    """The fewest frames the zero-lag filter takes (its padding)."""
    return max(3 * (config.order + 1) + 1, 4)


def _filter_settings(where: str, n_frames: int, fs: float, config: Config) -> tuple[tuple, float | None]:
    """The filter's residual-analysis grid and fixed cutoff (``None``: residual analysis) for a trial of
    ``n_frames`` at ``fs`` Hz; ``ValueError`` naming ``where`` for a trial too short to filter or a cutoff at or
    above Nyquist."""
    if n_frames < _filter_frames(config):
        raise ValueError(f"{where}: {n_frames} frames; filtering needs at least {_filter_frames(config)}")
    grid = config.fc_grid(fs)
    if config.cutoff_hz == "residual" and grid[-1] >= fs / 2:
        raise ValueError(
            f"{where}: filter.residual_grid_hz reaches {grid[-1]:g} Hz, not below the Nyquist "
            f"frequency {fs / 2:g} Hz of this {fs:g} Hz trial"
        )
    if config.cutoff_hz != "residual" and not config.cutoff_hz < fs / 2:
        raise ValueError(
            f"{where}: filter.cutoff_hz = {config.cutoff_hz} Hz, not below Nyquist {fs / 2:g} Hz"
        )
    return grid, None if config.cutoff_hz == "residual" else float(config.cutoff_hz)


def _marker_array(vm, names) -> np.ndarray:
    """The mapped markers ``vm`` (:func:`jaxthrow.mapping.map_markers`) named ``names`` (the seven virtual ones,
    then lab markers) as one array ``(T, len(names), 3)``."""
    return np.stack([vm.markers[n] for n in HIRASHIMA_MARKERS] + [vm.lab[n] for n in names[7:]], axis=1)


def _first_model(X, mass: float, config: Config, lab: bool):
    """``(virtual, model)``: the seven virtual markers of ``X (T, 7 + nl, 3)`` by name, and the subject's model
    from them (:func:`jaxthrow.models.hirashima2008_from_markers`), with ``elbow_VV`` where ``lab`` markers are
    fitted and ``ik.elbow_varus_sd_deg`` > 0: the start of the subject calibration."""
    virtual = dict(zip(HIRASHIMA_MARKERS, np.moveaxis(X[:, :7], 1, 0)))
    model = hirashima2008_from_markers(
        virtual,
        mass,
        bsip=config.bsip,
        sex=config.sex,
        ball_mass=config.ball_mass_kg,
        elbow_varus=lab and config.elbow_varus_sd_deg > 0,
    )
    return virtual, model


def prepare(trial: Trial, config: Config = Config(), *, static: Trial | None = None) -> Prepared:
    """Stages 1-5 of one trial. Raises ``ValueError`` naming the file for every user-facing problem.

    ``static``: a static trial of the same subject (same mapping, same throwing hand). The subject's lengths,
    shoulder centre, elbow axes and lab-marker offsets are then calibrated from its frames
    (:func:`calibrate_static`) and held fixed for this trial, whose start poses come from a pose-only fit
    (:func:`fit_poses`); without it (``None``) they are calibrated from this trial's own frames
    (:func:`calibrate_subject`). Needs lab markers (``ik.markers``); ``ValueError`` naming the static file for
    a static trial that cannot serve (:func:`calibrate_static`)."""
    where = str(trial.path)
    trial = metadata.for_trial(trial, config)
    mass = config.body_mass_kg if config.body_mass_kg is not None else trial.body_mass
    if mass is None:
        raise ValueError(
            f"{where}: body mass unknown (no metadata); give a metadata table (subject.metadata or --metadata), "
            "or set subject.body_mass_kg or --body-mass"
        )
    hand = None if config.handedness == "auto" else config.handedness
    hand = hand or trial.metadata.get("handedness")
    mp = load_mapping(config.mapping)
    lab = _lab_markers(config, mp, where)
    if static is not None and not lab:
        raise ValueError(
            f"{static.path}: a static trial has no use with ik.markers = '{config.ik_markers}' and the mapping "
            f"{mp.path} (the IK fits the seven virtual markers, and the subject's model comes from {where}'s own); "
            "use a mapping with a [lab] section and ik.markers = 'lab' or 'auto', or leave out the static trial"
        )
    trial, hand, filled, first = fill_and_place_gaps(trial, mp, hand, config)
    vm = map_markers(trial, hand, mapping=mp)
    names = HIRASHIMA_MARKERS + (tuple(vm.lab) if lab else ())
    X = _marker_array(vm, names)
    fs = float(trial.rate)
    grid, cutoff = _filter_settings(where, trial.n_frames, fs, config)
    Xf, fc = _filter(X, cutoff, fs, grid, config.order, where)
    Xf, fc = np.asarray(Xf), np.asarray(fc)

    t = trial.time
    if config.method == "metadata":
        if "release_time_s" not in trial.metadata:
            raise ValueError(f"{where}: release.method = 'metadata' but the trial has no release_time_s")
        release = float(trial.metadata["release_time_s"])
    else:
        if config.marker not in HIRASHIMA_MARKERS:
            raise ValueError(
                f"release.marker = {config.marker!r}, expected one of {', '.join(HIRASHIMA_MARKERS)}"
            )
        fine = np.arange(0.0, t[-1], 1.0 / config.rate_hz)
        _, v = _resample(t, Xf[:, names.index(config.marker)], fine, where)
        k = int(np.argmax(np.linalg.norm(np.asarray(v), axis=1)))
        release = float(fine[k] + config.offset_s)
    grid = release + grid_times(config)
    pad = margin_frames(config)
    padded = release + grid_times(config, pad)
    if padded[0] < t[0] or padded[-1] > t[-1]:
        extra = (
            f" and {1e3 * TRAJECTORY_MARGIN_S:.0f} ms either side for ik.method = 'trajectory'" if pad else ""
        )
        raise ValueError(
            f"{where}: the analysis window {1e3 * config.start_s:+.0f} .. {1e3 * config.end_s:+.0f} ms around "
            f"release at {release:.3f} s{extra} needs {padded[0]:.3f} .. {padded[-1]:.3f} s; the trial spans "
            f"{t[0]:.3f} .. {t[-1]:.3f} s"
        )
    Xw = np.asarray(_resample(t, Xf, grid, where)[0])
    virtual, model = _first_model(Xw, mass, config, lab)
    q0 = initial_poses(model, virtual)
    cal = None
    if lab:
        spec = {lab_name(m.name): m for m in mp.lab_markers}
        markers = [spec[n] for n in names[7:]]
        if static is None:
            model, q0, cal = calibrate_subject(
                model, Xw, q0, markers, grid - release, config, float(mass), where
            )
        else:
            model, cal = calibrate_static(static, markers, vm.handedness, config, float(mass))
            q0 = fit_poses(model, Xw, initial_poses(model, virtual), markers, grid - release, config, where)
        weights = np.array([0.0] * 7 + [spec[n].weight for n in names[7:]])
    else:
        q0, weights = q0[0], np.ones(7)
    if config.domain == "angles":  # the IK fits the unfiltered markers; _core filters q
        Xw, fc = np.asarray(_resample(t, X, grid, where)[0]), np.full(len(names), np.nan)
    elif pad:
        # the IK fits the unfiltered markers, smoothed at the cutoffs fc, and the margins beyond the window
        Xw = np.asarray(_resample(t, X, padded, where)[0])
        q0 = np.pad(q0, ((pad, pad), (0, 0)) if q0.ndim == 2 else ((0, 0),), mode="edge")
    driveline = None
    if set(isb.MARKERS) <= set(vm.lab):
        markers = {n: vm.lab[n] for n in isb.MARKERS}
        metrics, flags = _kept("driveline", lambda m, r: _driveline(m, fs, r), (markers, release), fs)
        flags.raise_any(where)
        driveline = isb.DrivelineMetrics(*(float(x) for x in metrics))
    return Prepared(
        trial,
        Xw,
        model,
        fc,
        release + first / fs,
        vm.handedness,
        float(mass),
        q0,
        weights,
        cal,
        driveline,
        filled,
        pad,
        "" if static is None else str(static.path),
    )


def fill_and_place_gaps(trial: Trial, mp: MarkerMapping, hand: str | None, config: Config):
    """Stage 1's gaps (:mod:`jaxthrow.gaps`): ``(trial, hand, filled, first)``, the trial with the gaps of the
    markers ``mp`` reads filled up to ``gaps.max_fill_s`` and cut around the longer ones, the throwing hand
    (``hand``, or detected), the filled gaps and the first frame kept. The window of a trial with long gaps
    comes from its metadata's release time, or from the raw peak speed of ``release.marker`` with the long
    gaps bridged linearly (to place them; the release itself is found later). ``ValueError`` naming the
    marker and frames of a long gap inside the window."""
    max_frames = int(np.floor(config.max_fill_s * trial.rate + 1e-6))
    trial, filled, left = gaps.fill_gaps(trial, gaps.source_markers(mp, hand), max_frames)
    bridged = trial
    if left:
        X = np.array(trial.markers)
        k = np.arange(trial.n_frames)
        for m in {trial.labels.index(g.marker) for g in left}:
            ok = ~np.isnan(X[:, m]).any(axis=1)
            if ok.sum() >= 2:
                X[:, m] = np.stack([np.interp(k, k[ok], X[ok, m, i]) for i in range(3)], axis=1)
        bridged = dataclasses.replace(trial, markers=X)
    if hand is None:
        hand = throwing_side(bridged, mp)
    used = set(gaps.source_markers(mp, hand))
    filled = tuple(g for g in filled if g.marker in used)
    left = tuple(g for g in left if g.marker in used)
    if filled:
        note = f"gaps filled by a cubic spline (gaps.max_fill_s = {config.max_fill_s:g} s, {max_frames} frames): "
        trial = dataclasses.replace(trial, notes=trial.notes + (note + gaps.describe(filled, trial.rate),))
    if not left:
        return trial, hand, filled, 0
    if config.method == "metadata" and "release_time_s" in trial.metadata:
        release = float(trial.metadata["release_time_s"])
    else:
        x = map_markers(bridged, hand, mapping=mp).markers.get(config.marker, bridged.markers[:, 0])
        release = (
            float(np.argmax(np.linalg.norm(np.gradient(x, axis=0), axis=1))) / trial.rate + config.offset_s
        )
    m = margin_frames(config) / config.rate_hz
    trial, first = gaps.place_gaps(
        trial, left, (release + config.start_s - m, release + config.end_s + m), max_frames
    )
    return trial, hand, filled, first


def calibrate_subject(
    model: Model, X, q_init, lab, t, config: Config, body_mass: float, where: str = "calibration"
):
    """Stage 5's subject calibration: ``(model, q0 (T, nq), calibration)``.

    ``model``: the subject's model from its virtual markers (13 DOFs, or 14 with ``elbow_VV``); ``X (T, 7 + nl,
    3)`` the virtual, then the lab markers on the grid ``t (T,)``; ``q_init (T, nq)`` start poses
    (:func:`jaxthrow.ik.initial_poses`); ``lab``: the ``nl`` lab markers' :class:`jaxthrow.mapping.LabMarker` s;
    ``body_mass`` (kg). Each coordinate of a lab marker's offset is its mapping's (held to ``GIVEN_OFFSET_SD``),
    or the mean of its place in its body over the frames (weighted by ``sin^2`` of the elbow's flexion, where
    the start poses' humeral twist, taken from the forearm's plane, is well defined). ``elbow_VV``, where the
    model has it, is held to ``ik.elbow_varus_sd_deg`` in every frame. Then
    :func:`jaxthrow.calibration.calibrate` on ``calibration.frames`` frames evenly spaced over the grid, and the
    model rebuilt at the calibrated lengths (its segment parameters scaled to them), with the calibrated elbow
    axes and offsets. ``q0``: the calibration's poses, splined onto the grid. ``ValueError`` naming ``where``
    if the calibration does not converge.
    """
    guess, sd, weights, names = _calibration_guess(model, X, q_init, lab, config)
    idx = _calibration_frames(len(t), config)
    prior = _prior(model, config, sd)
    cal = _calibrated(guess, X[idx], weights, q_init[idx], prior, config, names, where)
    fitted = _rebuilt(model, cal, lab, names, config, body_mass)
    q0 = np.asarray(_resample(t[idx], cal.q, t, where)[0])
    return fitted, q0, cal


def _calibration_frames(n: int, config: Config) -> np.ndarray:
    """The ``calibration.frames`` frames of ``n``, evenly spaced (fewer where ``n`` is smaller)."""
    return np.unique(np.linspace(0, n - 1, config.calibration_frames).round().astype(int))


def _calibration_guess(model: Model, X, q_init, lab, config: Config):
    """The calibration's start (:func:`calibrate_subject`): ``(guess, sd, weights, names)``, ``model`` with the
    lab markers at their guessed offsets, each offset coordinate's prior ``sd (nm, 3)`` (m), the markers'
    weights and names."""
    names = tuple(model.marker_names) + tuple(lab_name(m.name) for m in lab)
    guess = model.with_markers([Point(n, m.body) for n, m in zip(names[7:], lab)])
    ef = np.sin(q_init[:, model.dof_index("elbow_EF")]) ** 2
    offset = np.array(_estimate_offsets(guess, X, q_init, ef + 1e-6))
    sd = np.full(offset.shape, 1e-3 * config.offset_sd_mm)
    for k, m in enumerate(lab):
        given = np.array([v is not None for v in m.offset])
        offset[7 + k, given] = [v for v in m.offset if v is not None]
        sd[7 + k, given] = GIVEN_OFFSET_SD
    offset[:7] = np.asarray(model.marker_offset)
    guess = eqx.tree_at(lambda m: m.marker_offset, guess, jnp.asarray(offset))
    weights = np.array([0.0] * 7 + [m.weight for m in lab])
    return guess, sd, weights, names


def _prior(model: Model, config: Config, sd, length=None, angle=None, pronation=None) -> calibration.Prior:
    """The calibration's :class:`jaxthrow.calibration.Prior` from ``config``, the offsets' ``sd (nm, 3)`` (m);
    ``length`` (m), ``angle`` (rad, the carrying angle and the flexion axis's tilt), ``pronation`` (rad, the
    pronation axis's tilts): those priors instead of the configuration's (:func:`calibrate_static`,
    :func:`fit_poses`)."""
    return calibration.Prior(
        1e-3 * config.marker_sd_mm,
        1e-3 * config.length_sd_mm if length is None else length,
        np.deg2rad(config.angle_sd_deg) if angle is None else angle,
        sd,
        np.deg2rad(config.pronation_sd_deg) if pronation is None else pronation,
        held_dofs(model, np.deg2rad(config.elbow_varus_sd_deg)),
    )


def _calibrated(guess: Model, X, weights, q_init, prior, config: Config, names, where: str, what: str = ""):
    """:func:`jaxthrow.calibration.calibrate` of the frames ``X (K, nm, 3)`` from ``q_init (K, nq)``, its program
    kept (:func:`_kept`: one per shape, shared by every caller); ``ValueError`` naming ``where`` (and ``what``
    was fitted) if it does not converge."""
    n = config.calibration_iterations

    def fit(*args):  # the calibration's leaves, its program kept (_kept); no run-time checks
        return tuple(jax.tree.leaves(calibration.calibrate(*args, n))), _guards.Flags((), (), ())

    leaves, _ = _kept("calibrate", fit, (guess, X, weights, q_init, prior), n)
    template = calibration.Calibration(guess, *[0.0] * (len(calibration.Calibration._fields) - 1))
    cal = jax.tree.unflatten(jax.tree.structure(template), [np.asarray(x) for x in leaves])
    if not cal.converged:
        worst = int(np.argmax(cal.rms_mm * (weights > 0)))
        raise ValueError(
            f"{where}: the {what or 'subject calibration'} did not converge in {int(cal.iterations)} steps (worst "
            f"marker {names[worst]}: {cal.rms_mm[worst]:.1f} mm RMS); check the mapping's [lab] segments, or raise "
            "calibration.iterations"
        )
    return cal


def _rebuilt(model: Model, cal, lab, names, config: Config, body_mass: float) -> Model:
    """The subject's model at the calibrated lengths (its segment parameters scaled to them), with the calibrated
    elbow axes and offsets of ``cal``; ``model``: the one the calibration started from (its hand)."""
    # The segment parameters scale with the calibrated lengths; with_parameters then sets exactly the
    # calibration's kinematics (the same lengths, and the elbow's axes, which hirashima2008 does not take).
    i = model.marker_index
    lab_points = [Point(n, m.body, cal.marker_offset[7 + k]) for k, (n, m) in enumerate(zip(names[7:], lab))]
    fresh = hirashima2008(
        body_mass,
        trunk_length=float(np.linalg.norm(cal.shoulder_position)),
        shoulder_offset=0.0,
        shoulder_position=cal.shoulder_position,
        upper_arm_length=float(cal.upper_arm_length),
        forearm_length=float(cal.forearm_length),
        hand_length=-float(model.marker_offset[i("MP"), 1]),
        wrist_width=2.0 * float(model.marker_offset[i("WR-R"), 2]),
        carrying_angle=float(cal.carrying_angle),
        ball_mass=config.ball_mass_kg,
        bsip=config.bsip,
        sex=config.sex,
        elbow_varus=ELBOW_VARUS in model.dof_names,
    ).with_markers(lab_points)
    theta = np.array(calibration.parameters(fresh))
    theta[: calibration.N_SUBJECT] = np.asarray(calibration.parameters(cal.model))[: calibration.N_SUBJECT]
    return calibration.with_parameters(fresh, jnp.asarray(theta))


# How closely a fit holds what it must not move (m or rad): in a static trial's calibration the shoulder centre
# and the lengths (one pose does not identify them), in the pose-only fit of a dynamic trial the whole subject.
HELD_SD = 1e-6
# The largest range (mm) of a virtual marker over a static trial's frames: quiet standing sways the trunk by
# 10-20 mm and an arm held abducted drifts by about as much again; a throw, a wind-up or a step moves the markers by
# hundreds of mm (docs/architecture.md, *A static trial*).
STATIC_RANGE_MM = 50.0


def calibrate_static(static: Trial, lab, handedness: str, config: Config, body_mass: float):
    """The subject calibrated from a static trial: ``(model, calibration)``, as :func:`calibrate_subject` but for
    the frames of ``static`` (a :class:`jaxthrow.io.Trial` of the same subject, the same mapping
    ``config.mapping``; ``lab``: the lab markers' :class:`jaxthrow.mapping.LabMarker` s, in the dynamic trial's
    order; ``handedness``: its throwing hand).

    The trial's markers are mapped, their short gaps filled (``gaps.max_fill_s``) and filtered as a dynamic
    trial's; the frames where every marker the mapping reads is present are kept (its marker-complete part), and
    ``calibration.frames`` of them, evenly spaced, are calibrated, so the calibration's program is the dynamic
    path's. What one pose identifies: each lab marker's place in its segment (its offset, under the
    configuration's prior) given the segments' frames, and the poses. What it does not: where a joint turns. The
    shoulder centre as the humerus's centre of rotation and the arm's lengths between such centres need motion;
    at one pose each is matched by a turn of the next joint and the markers' offsets. They are held (to
    ``HELD_SD``) at the virtual markers' medians over the frames (the mapping's rules, measured directly). The
    elbow's carrying angle, flexion axis and pronation axis are fitted under the configuration's priors, as in
    the dynamic calibration, but one pose does not identify them either: the carrying angle is the same rotation
    at the elbow as ``elbow_VV``, so it settles where ``elbow_VV``'s prior in every frame and its own balance
    (between 0 and the forearm's actual tilt); no flexion or pronation is seen to find their functional axes,
    which stay near their priors' centres (a hinge normal to the humerus, the pronation axis along the forearm).
    Held tightly instead, the pronation axis would come out exactly along the forearm, a model whose exact
    entries differ from a dynamic calibration's, and the compiled stages 6-8 would be compiled again for it.
    Cached per (trial, lab markers, configuration, hand, mass): a batch calibrates its one static trial once.

    ``ValueError`` naming the static file (and the marker, frames) for: a marker the mapping needs missing; gaps
    longer than ``gaps.max_fill_s`` inside the trial; fewer marker-complete frames than ``calibration.frames``
    (or than the filter needs); a virtual marker whose range over the frames exceeds ``STATIC_RANGE_MM``; a
    calibration that does not converge."""
    return _calibrate_static(static, tuple(lab), handedness, config, body_mass)


@functools.lru_cache(maxsize=4)
def _calibrate_static(static: Trial, lab: tuple, handedness: str, config: Config, body_mass: float):
    where = str(static.path)
    mp = load_mapping(config.mapping)
    trial = _static_frames(static, mp, handedness, config)
    vm = map_markers(trial, handedness, mapping=mp, toward_target=False)
    names = HIRASHIMA_MARKERS + tuple(lab_name(m.name) for m in lab)
    X = _marker_array(vm, names)
    fs = float(trial.rate)
    grid, cutoff = _filter_settings(where, trial.n_frames, fs, config)
    Xf = np.asarray(_filter(X, cutoff, fs, grid, config.order, where)[0])
    reach = 1e3 * np.linalg.norm(np.ptp(Xf[:, :7], axis=0), axis=-1)
    if reach.max() > STATIC_RANGE_MM:
        k = int(np.argmax(reach))
        raise ValueError(
            f"{where}: not a static trial: the virtual marker {HIRASHIMA_MARKERS[k]} moves over {reach[k]:.0f} mm "
            f"(its range over the {trial.n_frames} frames used), more than {STATIC_RANGE_MM:.0f} mm; give a trial "
            "of the subject standing still in one pose"
        )
    virtual, model = _first_model(Xf, body_mass, config, True)
    idx = _calibration_frames(len(Xf), config)
    q_init = initial_poses(model, {n: x[idx] for n, x in virtual.items()})
    guess, sd, weights, names = _calibration_guess(model, Xf[idx], q_init, lab, config)
    prior = _prior(model, config, sd, length=HELD_SD)
    cal = _calibrated(guess, Xf[idx], weights, q_init, prior, config, names, where, "static calibration")
    return _rebuilt(model, cal, lab, names, config, body_mass), cal


def _static_frames(static: Trial, mp: MarkerMapping, handedness: str, config: Config) -> Trial:
    """The marker-complete part of a static trial: its short gaps filled, cut to the frames where every marker
    the mapping reads is present; ``ValueError`` naming the file for a missing marker, a longer gap inside, or
    too few frames."""
    where = str(static.path)
    need = gaps.source_markers(mp, handedness)
    missing = [n for n in need if n not in static.labels]
    if missing:
        raise ValueError(
            f"{where}: the static trial has no marker {missing[0]!r}, which the mapping {mp.path} needs"
            + (f" (nor {', '.join(map(repr, missing[1:]))})" if missing[1:] else "")
        )
    max_frames = int(np.floor(config.max_fill_s * static.rate + 1e-6))
    trial, _, left = gaps.fill_gaps(static, need, max_frames)
    inside = [g for g in left if g.first > 0 and g.last < trial.n_frames - 1]
    if inside:
        raise ValueError(
            f"{where}: static trial gap{'s' if len(inside) > 1 else ''} longer than gaps.max_fill_s "
            f"({max_frames} frames): {gaps.describe(inside[:5], trial.rate)}{' ...' if len(inside) > 5 else ''}; "
            "fill them, or raise gaps.max_fill_s"
        )
    first = max([g.last + 1 for g in left if g.first == 0], default=0)
    end = min([g.first for g in left if g.last == trial.n_frames - 1], default=trial.n_frames)
    n = max(0, end - first)
    least = max(config.calibration_frames, _filter_frames(config))
    if n < least:
        raise ValueError(
            f"{where}: the static trial has {n} frames with every marker the mapping needs ({n / trial.rate:.3f} s "
            f"at {trial.rate:g} Hz); it needs at least {least} (calibration.frames = {config.calibration_frames})"
        )
    return dataclasses.replace(trial, markers=trial.markers[first:end])


def fit_poses(model: Model, X, q_init, lab, t, config: Config, where: str = "calibration") -> np.ndarray:
    """The IK's start poses ``q0 (T, nq)`` of a trial on the grid ``t (T,)`` for a subject calibrated before
    (:func:`calibrate_static`): the poses of ``calibration.frames`` frames of ``X (T, 7 + nl, 3)`` fitted from
    ``q_init (T, nq)`` with every subject parameter of ``model`` held (to ``HELD_SD``), by the calibration's own
    program (:func:`_calibrated`: the same shapes as :func:`calibrate_subject`'s, so nothing is compiled anew),
    then splined onto the grid. ``ValueError`` naming ``where`` if the fit does not converge."""
    names = tuple(model.marker_names)
    weights = np.array([0.0] * 7 + [m.weight for m in lab])
    idx = _calibration_frames(len(t), config)
    prior = _prior(model, config, np.full((len(names), 3), HELD_SD), HELD_SD, HELD_SD, HELD_SD)
    cal = _calibrated(model, X[idx], weights, q_init[idx], prior, config, names, where, "pose fit")
    return np.asarray(_resample(t[idx], cal.q, t, where)[0])


class Analysis(NamedTuple):
    """Stages 6-8 of one trial (arrays on the grid of ``t (T,)``, s from release; see :func:`analyze`)."""

    t: jnp.ndarray
    q: jnp.ndarray
    qd: jnp.ndarray
    qdd: jnp.ndarray
    marker_residual_mm: jnp.ndarray
    converged: jnp.ndarray
    iterations: jnp.ndarray
    tau: jnp.ndarray
    induced_acceleration: jnp.ndarray  # (T, nq, nq + 2)
    velocity_component: jnp.ndarray  # (T, nq, 15)
    component_acceleration: jnp.ndarray  # (T, nq, 15)
    joint_moment: jnp.ndarray  # (T, 3 joints, 3) proximal frame
    joint_force: jnp.ndarray  # (T, 3 joints, 3) proximal frame
    elbow_varus_moment: jnp.ndarray
    shoulder_ir_moment: jnp.ndarray
    hand_speed: jnp.ndarray
    contribution: jnp.ndarray  # (nq, nq + 2)
    window_end_s: jnp.ndarray  # (nq,) end of each DOF's integral
    component_contribution: jnp.ndarray  # (nq, 15)
    resimulation_error_mm: jnp.ndarray  # (n_markers,) at release


def clinical_moments(model: Model, q, qd, qdd, base: BaseMotion | None = None, dofs=CLINICAL_DOFS[13]):
    """Elbow varus and shoulder internal-rotation moments (N m) from :func:`joint_loads` (proximal frames).

    ``dofs``: the first shoulder DOF, the first elbow DOF, the elbow flexion DOF and the forearm's body.
    Varus: the moment of the upper arm on the forearm about ``unit(flexion axis x forearm long axis)`` (the
    floating axis of the joint coordinate system; positive resists valgus). Internal rotation: the moment of
    the trunk on the arm about the upper arm's long axis ``+Y`` (positive internal). Both are scalars, the same in
    any frame: the axes are taken in world axes at the pose ``q`` (the flexion axis as the model's, the forearm's
    long axis its ``-Y``), so varus is about the humerus's long axis at 90 deg of flexion and its anterior axis in
    extension; no single component of ``joint_loads(...).moment`` is. Public as ``jaxthrow.clinical_moments``.
    """
    m = joint_loads(model, q, qd, qdd, base=base, frame="proximal").moment
    return _clinical(model, q, m, base, dofs)


def _clinical(model: Model, q, m, base: BaseMotion | None, dofs):
    """:func:`clinical_moments` from the proximal-frame joint moments ``m (nq, 3)``."""
    sh, el, flex, fore = (model.dof_index(n) for n in dofs)
    R = forward_kinematics(model, q, base=base).R
    Ru = R[model.parents[el]]
    Rt = (jnp.eye(3) if base is None else base.rotation) if model.parents[sh] < 0 else R[model.parents[sh]]
    e = jnp.cross(R[flex] @ model.joint_axis[flex], R[fore] @ jnp.array([0.0, -1.0, 0.0]))
    varus = m[el] @ (Ru.T @ e) / jnp.linalg.norm(e)
    internal = m[sh] @ (Rt.T @ Ru[:, 1])
    return jnp.stack([varus, internal])


class FrameDynamics(NamedTuple):
    """Stage 7 at one frame (:func:`_frame`): the generalized forces, the induced accelerations ``(nq, nq + 2)``,
    the 15 velocity components and their accelerations ``(nq, 15)``, the shoulder's, elbow's and wrist's moments
    and forces ``(3, 3)`` (proximal frame), the clinical moments and the hand's (MP) speed."""

    tau: jnp.ndarray
    induced_acceleration: jnp.ndarray
    velocity_component: jnp.ndarray
    component_acceleration: jnp.ndarray
    joint_moment: jnp.ndarray
    joint_force: jnp.ndarray
    elbow_varus_moment: jnp.ndarray
    shoulder_ir_moment: jnp.ndarray
    hand_speed: jnp.ndarray


def _frame(model: Model, t, q, qd, qdd) -> FrameDynamics:
    """The dynamics of one frame (stage 7)."""
    m = release_ball(model, t >= 0.0)
    tau = rnea(m, q, qd, qdd)
    loads = joint_loads(m, q, qd, qdd, frame="proximal")
    j = jnp.array([model.dof_index(_JOINT_DOF[n]) for n in JOINTS])
    varus, internal = _clinical(m, q, loads.moment, None, CLINICAL_DOFS[13])
    mp = model.marker_index("MP")
    v = jax.jvp(lambda q: marker_positions(model, q)[mp], (q,), (qd,))[1]
    prescribed = tuple(model.dof_index(d) for d in PRESCRIBED_DOFS if d in model.dof_names)
    if prescribed:  # their measured motion is a source, not their torque
        vc = velocity_components(m, q, qd)
        ia, ca = prescribed_accelerations(m, q, qd, qdd, tau, vc, prescribed)
    else:
        ia, vc, ca = induced_and_component_accelerations(m, q, qd, tau)
    return FrameDynamics(
        tau, ia, vc.T, ca.T, loads.moment[j], loads.force[j], varus, internal, jnp.linalg.norm(v)
    )


def _integral(t, y, stop):
    """Trapezoidal integral of ``y (T, ...)`` over ``t (T,)`` from ``t[0]`` to ``stop`` (on the grid)."""
    inside = t <= stop + 1e-9
    both = (inside[1:] & inside[:-1]).astype(y.dtype)
    dt = jnp.diff(t).reshape((-1,) + (1,) * (y.ndim - 1))
    return jnp.sum(both.reshape(dt.shape) * 0.5 * dt * (y[1:] + y[:-1]), axis=0)


def grid_times(config: Config, margin: int = 0) -> np.ndarray:
    """The analysis grid ``(T,)``, s from release: ``start_s .. end_s`` at ``rate_hz``, through 0, and ``margin``
    more frames either side."""
    r = config.rate_hz
    return np.arange(round(config.start_s * r) - margin, round(config.end_s * r) + 1 + margin) / r


def _index(t0: float, rate: float, x: float) -> int:
    return int(round((x - t0) * rate))


def _trajectory_ik(model: Model, X, W, q, fc, rate: float, order: int, c=None):
    """``ik.method = "trajectory"``: one fit of all frames of the unfiltered markers ``X`` from the per-frame
    fits ``q``, the prior's weight from the markers' noise (:func:`jaxthrow._trajectory.marker_noise` of ``q``)
    and the median cutoff of the fitted markers ``fc (nm,)``, the coordinate weights ``c (nq,)`` of the per-frame
    fit (or ``None``). Returns the fit and each frame's residual (mm)."""
    fitted = W > 0
    fc = jnp.nanmedian(jnp.where(fitted, fc, jnp.nan))
    sigma = _trajectory.marker_noise(model, X, q, W)
    lam = _trajectory.smoothness_weight(model, q, sigma, fc, rate, order, W)
    cw = None if c is None else c / sigma**2
    fit = _trajectory.fit_trajectory(model, X, W / sigma**2, q, 1.0 / rate, lam, order, coordinate_weights=cw)
    residual = 1e3 * jnp.linalg.norm(jax.vmap(lambda q: marker_positions(model, q))(fit.q) - X, axis=-1)
    return fit, residual


class Statics(NamedTuple):
    """What of a configuration changes the compiled stages 6-8 (:func:`_statics`): the grid ``t0 + k / rate``
    (s from release), the integrals' and the re-simulation's starts (s), IK's ``iterations``, ``q_cutoff`` (Hz:
    the low-pass of the joint coordinates after IK; 0: none, the markers were filtered) and the filter's
    ``order``, ``ik.method`` and, for ``"trajectory"``, the ``smoothing`` difference its prior penalises and the
    ``margin`` frames its markers span either side of the window; ``marker_sd`` (m) and ``varus_sd`` (rad), the
    calibration's weight-1 marker misfit and the prior of ``elbow_VV`` where the model has it (:func:`held_dofs`),
    which set the IK's coordinate weights."""

    t0: float
    rate: float
    integral_start: float
    resim_start: float
    iterations: int
    q_cutoff: float
    order: int
    method: str
    smoothing: int
    margin: int
    marker_sd: float
    varus_sd: float


def _core(model: Model, X, q0, W, fc, st: Statics) -> Analysis:
    """Stages 6-8 (``st``: :class:`Statics`) of the markers ``X (T + 2 margin, nm, 3)`` weighted ``W (nm,)`` from
    ``q0`` (:class:`Prepared`); with ``ik.method = "trajectory"`` the markers are unfiltered and their cutoffs
    ``fc (nm,)`` set the prior."""
    t0, rate, integral_start, resim_start, iterations, q_cutoff, order, method, smoothing, margin = st[:10]
    held = held_dofs(model, st.varus_sd)
    # a DOF held to sd costs as much as a weight-1 marker marker_sd off (the calibration's prior, in the IK's units)
    c = None if held is None else (st.marker_sd / held) ** 2
    ik = inverse_kinematics(model, X, weights=W, q0=q0, iterations=iterations, coordinate_weights=c)
    q, residual, converged, iters = ik.q, ik.residual_mm, ik.converged, ik.iterations
    if method == "trajectory":
        fit, residual = _trajectory_ik(model, X, W, q, fc, rate, smoothing, c)
        q, converged = fit.q, converged & fit.converged
    if margin:
        X, q, residual, converged, iters = (a[margin:-margin] for a in (X, q, residual, converged, iters))
    t = (round(t0 * rate) + np.arange(X.shape[0])) / rate
    if q_cutoff > 0:
        q = filtfilt(q, q_cutoff, rate, order)
        residual = 1e3 * jnp.linalg.norm(jax.vmap(lambda q: marker_positions(model, q))(q) - X, axis=-1)
    s = spline_fit(t, q)
    qd, qdd = spline_eval(s, t, 1), spline_eval(s, t, 2)
    out = jax.vmap(_frame, in_axes=(None, 0, 0, 0, 0))(model, t, q, qd, qdd)
    ia, ca = out.induced_acceleration, out.component_acceleration

    start, zero = (_index(t0, rate, x) for x in (integral_start, 0.0))
    trunk = np.array([n.startswith("trunk_") for n in model.dof_names])
    peak = start + jnp.argmax(jnp.abs(qd[start : zero + 1]), axis=0)  # (nq,) each DOF's peak speed
    stop = jnp.where(trunk, jnp.asarray(t)[peak], 0.0)

    def integrate(y):
        return jax.vmap(lambda yd, s: _integral(t[start:], yd, s), in_axes=(1, 0))(y[start:], stop)

    contribution, component_contribution = integrate(ia), integrate(ca)
    # Re-simulation: the generalized forces by inverse dynamics of the same spline motion at every RK4 stage
    # time (dt / 2 apart), with the ball in the hand up to and including release; resimulate's spline through
    # them then returns them exactly where RK4 asks.
    ts = resim_start + np.arange(round(-resim_start / RESIM_DT) * 2 + 1) * (RESIM_DT / 2)
    qs, qds, qdds = (spline_eval(s, ts, d) for d in (0, 1, 2))
    tau_s = jax.vmap(lambda *a: rnea(model, *a))(qs, qds, qdds)
    sim = resimulate(model, ts, tau_s, qs[0], qds[0], t_start=resim_start, t_end=0.0, dt=RESIM_DT)
    error = marker_errors_mm(model, sim.q[-1], q[zero])
    return Analysis(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        marker_residual_mm=residual,
        converged=converged,
        iterations=iters,
        **out._asdict(),
        contribution=contribution,
        window_end_s=stop,
        component_contribution=component_contribution,
        resimulation_error_mm=error,
    )


def _assuming(model: Model, X, q0, W, fc, st: Statics, known):
    """:func:`_core`, its dynamics folded by the subjects' common structure ``known``
    (:func:`jaxthrow.dynamics.common_structure`): the models are traced (vmapped), their numbers not known.
    Returns the analysis and its run-time checks (:class:`jaxthrow._guards.Flags`), collected rather than raised
    in the program, so that JAX's persistent cache stores it; among them the model's agreement with the
    structure, checked once, with the ball and without (``assume_structure``'s ``models``)."""
    with _guards.collect() as flags, assume_structure(known, models=(model, release_ball(model))):
        analysis = _core(model, X, q0, W, fc, st)
        return analysis, flags()


_A = eqx.if_array(0)
_batch = eqx.filter_jit(eqx.filter_vmap(_assuming, in_axes=(_A,) * 5 + (None, None)))


def _stack(items):
    return jax.tree.map(lambda *x: np.stack([np.asarray(a) for a in x]), *items)  # NumPy: no program per leaf


def _run_batch(args: tuple, static: Statics, known) -> tuple[Analysis, _guards.Flags]:
    """``_batch(*args, static, known)``: its program traced once and kept, serialized, in the compilation cache's
    folder (:func:`jaxthrow._cache.exported`, keyed by the package's source, the versions, ``static``, ``known``,
    the models' pytree structure and the shapes), so that a later process neither traces nor compiles it."""

    def stages(*args):
        analysis, flags = _batch(*args, static, known)
        return tuple(analysis), flags

    outs, flags = _kept("stages_6_8", stages, args, (static, known))
    return Analysis(*outs), flags


def held_dofs(model: Model, varus_sd: float) -> np.ndarray | None:
    """The prior's standard deviation ``(nq,)`` that holds each DOF of each frame near 0 in the calibration and
    the IK (``inf``: free): ``varus_sd`` (rad, ``ik.elbow_varus_sd_deg``) for ``elbow_VV`` where the model has
    it; ``None`` where no DOF is held."""
    if ELBOW_VARUS not in model.dof_names or not varus_sd > 0:
        return None
    held = np.full(model.nq, np.inf)
    held[model.dof_index(ELBOW_VARUS)] = varus_sd
    return held


def _statics(config: Config) -> Statics:
    """:class:`Statics` of ``config`` (they change the compiled program)."""
    q_cutoff = float(config.cutoff_hz) if config.domain == "angles" else 0.0
    return Statics(
        float(grid_times(config)[0]),
        config.rate_hz,
        config.integral_start_s,
        config.resimulation_start_s,
        config.iterations,
        q_cutoff,
        config.order,
        config.ik_method,
        config.ik_smoothing,
        margin_frames(config),
        1e-3 * config.marker_sd_mm,
        float(np.deg2rad(config.elbow_varus_sd_deg)),
    )


def run_prepared(
    prepared: Sequence[Prepared],
    config: Config = Config(),
    chunk: int = 8,
    progress: Callable[[int], None] | None = None,
    *,
    pad: bool = False,
) -> list[Analysis]:
    """Stages 6-8 of prepared trials, ``chunk`` at a time (vmapped; the last chunk is padded by repeating
    its first trial, so every call has the same shape and compiles once). ``progress(n)`` after each chunk.

    One chunk's compiled call at a time, on the caller's thread: two executions at once in one process can
    deadlock jax 0.10.2's CPU runtime (docs/architecture.md, *One execution per process*); more cores are used by
    more processes (:mod:`jaxthrow.cluster`). ``pad``: keep ``chunk`` even for fewer trials (a caller that comes
    back with more, :mod:`jaxthrow.batch`, then compiles once).
    """
    static = _statics(config)
    # One structure for all chunks (one compilation): each model's, with the ball in the hand and released.
    known = common_structure([m for p in prepared for m in (p.model, release_ball(p.model))])
    chunk = max(1, chunk if pad else min(chunk, len(prepared)))
    out: list[Analysis] = []
    for i in range(0, len(prepared), chunk):
        part = list(prepared[i : i + chunk])
        n = len(part)
        # the inputs' checks at the boundary, trial by trial (the program's flags name the chunk)
        for p in part:
            _guards.raise_checks(input_checks(p.markers, p.weights), str(p.trial.path))
        part = part + [part[0]] * (chunk - n)
        args = (
            _stack([p.model for p in part]),
            np.stack([p.markers for p in part]),
            np.stack([p.q0 for p in part]),
            np.stack([p.weights for p in part]),
            np.stack([p.cutoff_hz for p in part]),
        )
        a, flags = _run_batch(jax.tree.map(jnp.asarray, args), static, known)
        flags.raise_any(", ".join(dict.fromkeys(str(p.trial.path) for p in part)))
        a = jax.tree.map(np.asarray, a)
        out += [Analysis(*(x[k] for x in a)) for k in range(n)]
        if progress is not None:
            progress(n)
    return out


def prepare_many(
    trials: Sequence[Trial],
    config: Config = Config(),
    progress: Callable[[str, int, int], None] | None = None,
    *,
    static: Trial | Sequence[Trial | None] | None = None,
) -> tuple[list[Prepared], dict[str, str]]:
    """Stages 1-5 and the plausibility checks of each trial: ``(prepared, failures)``, the trials that passed and
    ``{file: why}`` of those that did not (a ``ValueError``: a missing marker, a trial too short, ...).
    ``static``: one static trial of the subject of every trial (:func:`prepare`), calibrated once, or one per
    trial (``None``: from its own frames)."""
    statics = list(static) if isinstance(static, (list, tuple)) else [static] * len(trials)
    if len(statics) != len(trials):
        raise ValueError(
            f"prepare_many: {len(statics)} static trials for {len(trials)} trials, expected one each"
        )
    prepared, failures = [], {}
    for i, (trial, s) in enumerate(zip(trials, statics)):
        try:
            prepared.append(checks.check_prepared(prepare(trial, config, static=s), config))
        except ValueError as e:
            failures[str(trial.path)] = " ".join(str(e).split())
        if progress is not None:
            progress("prepare", i + 1, len(trials))
    return prepared, failures


def trial_datasets(
    prepared: Sequence[Prepared], analyses: Sequence[Analysis], config: Config = Config()
) -> list:
    """The trials' :class:`xarray.Dataset` s (:func:`jaxthrow.results.trial_dataset`), named by
    :func:`jaxthrow.results.trial_name`, a repeated name numbered (``name_2``, ...) in this order."""
    seen: dict[str, int] = {}
    out = []
    for p, a in zip(prepared, analyses):
        n = trial_name(p.trial)
        seen[n] = seen.get(n, 0) + 1
        out.append(trial_dataset(p, a, config, n if seen[n] == 1 else f"{n}_{seen[n]}"))
    return out


def analyze_many(
    trials: Sequence[Trial],
    config: Config = Config(),
    chunk: int = 8,
    progress: Callable[[str, int, int], None] | None = None,
    *,
    client=None,
    static: Trial | Sequence[Trial | None] | None = None,
    **run,
) -> Results:
    """Analyse many trials (see :func:`analyze`): stages 1-5 per trial, 6-8 vmapped ``chunk`` trials at a time.

    A trial that fails stages 1-5 (``ValueError``: a missing marker, a trial too short, ...) goes into
    ``Results.failures`` and the others go on. ``progress(stage, done, total)`` is called as work completes.
    ``run``: :func:`run_prepared`'s keywords (``pad``). ``client``: a ``dask.distributed.Client``; each chunk is
    then a task on its workers (:func:`jaxthrow.cluster.analyze_many`; the same results). ``static``: a static
    trial of the subject of every trial, which calibrates it (:func:`prepare`), or one per trial (or ``None``).
    """
    if client is not None:
        from .. import cluster

        return cluster.analyze_many(trials, config, client, chunk, progress, static=static)
    prepared, failures = prepare_many(trials, config, progress, static=static)
    done = [0]

    def step(n):
        done[0] += n
        if progress is not None:
            progress("analyze", done[0], len(prepared))

    analyses = run_prepared(prepared, config, chunk, step, **run) if prepared else []
    return Results(trial_datasets(prepared, analyses, config), config, failures)


def analyze(trial: Trial, config: Config = Config(), *, static: Trial | None = None) -> Results:
    """The whole pipeline on one trial (module docstring): :class:`jaxthrow.results.Results` with one dataset.

    ``static``: a static trial of the same subject, from which the subject is calibrated (:func:`prepare`).
    ``ValueError`` naming the file for a user-facing problem (missing marker, gaps, unknown body mass, a trial
    that does not cover the analysis window around release, a static trial that cannot serve, ...)."""
    r = analyze_many([trial], config, chunk=1, static=static)
    if r.failures:
        raise ValueError(next(iter(r.failures.values())))
    return r
