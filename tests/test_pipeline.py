"""The analysis pipeline end to end: identities on its results, the synthetic pitch's ground truth, the
bundled real pitches against Driveline's own metrics, the configuration file, and saved results."""

import csv
import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import synthetic
from jaxthrow.analysis import pipeline
from jaxthrow.analysis.config import Config, load_config
from jaxthrow.io import bundled_trials, driveline_dir

SYNTH = Config(mapping="virtual", handedness="right", body_mass_kg=88.0, method="metadata")
ARM = ("shoulder_FE", "shoulder_ED", "shoulder_IE", "elbow_EF", "elbow_PS", "wrist_FE", "wrist_UR")


@pytest.fixture(scope="module")
def pitch():
    return synthetic.synthetic_pitch()


def _truth(pitch, ds, name):
    i = np.rint((ds.time.values - float(pitch.t[0])) * pitch.rate).astype(int)
    return np.asarray(getattr(pitch, name))[i]


def _torque_errors(pitch, ds, window=(-0.2, 0.0)):
    """Relative RMS error of each arm DOF's generalized force over ``window``."""
    t = ds.time.values
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    true, tau = _truth(pitch, ds, "tau")[sel], ds.tau.values[sel]
    j = [list(ds.dof.values).index(d) for d in ARM]
    return np.sqrt(np.mean((tau - true)[:, j] ** 2, 0) / np.mean(true[:, j] ** 2, 0))


@pytest.fixture(scope="module")
def exact(pitch):
    """Noise-free markers at 200 Hz, filter cutoff near Nyquist (90 Hz): the pipeline's own error floor."""
    return jt.analyze(synthetic.sample_markers(pitch, rate=200.0), SYNTH.replace(cutoff_hz=90.0))[0]


def test_results_identities(exact):
    """IAA columns sum to qdd, the 15 components to the V column, and the integrated contributions of all
    sources to the change of velocity over each DOF's window (the integral of qdd)."""
    ds = exact
    ia, qdd = ds.induced_acceleration.values, ds.qdd.values
    scale = np.abs(qdd).max(axis=0)
    assert np.max(np.abs(ia.sum(-1) - qdd) / scale) < 1e-9
    v = ia[..., list(ds.source.values).index("V")]
    assert np.max(np.abs(ds.component_acceleration.values.sum(-1) - v) / np.abs(v).max(0)) < 1e-9
    t = ds.time.values
    for j, dof in enumerate(ds.dof.values):
        stop = float(ds.window_end_s[j])
        k = (t >= -0.2 - 1e-9) & (t <= stop + 1e-9)
        direct = np.trapezoid(ia[k, j], t[k], axis=0)
        np.testing.assert_allclose(
            ds.contribution.values[j], direct, rtol=1e-9, atol=1e-9 * np.abs(direct).max()
        )
        dqd = ds.qd.values[k, j][-1] - ds.qd.values[k, j][0]
        assert abs(direct.sum() - dqd) < 1e-3 * max(1.0, np.abs(ds.qd.values[:, j]).max()), dof
        if dof.startswith("trunk_"):  # to its peak speed, else to release
            assert np.argmax(np.abs(ds.qd.values[k, j])) == k.sum() - 1
        else:
            assert stop == 0.0


def test_noise_free_synthetic_pitch(pitch, exact):
    """Noise-free 200 Hz markers: IK residual ~0, joint torques within 10 % RMS but wrist_UR's, the smallest, 13 %
    (measured 2.0-6.2 %, wrist_UR 12.7 %: the spline's interpolation of 200 Hz samples is the only error left),
    re-simulation from -150 ms < 0.5 mm at release."""
    ds = exact
    # mm: the 200 Hz spline bends the rigid segments near release
    assert ds.marker_residual_mm.values.max() < 0.5
    err = _torque_errors(pitch, ds)
    assert err[:-1].max() < 0.10 and err[-1] < 0.13, dict(zip(ARM, err.round(3)))
    assert ds.resimulation_error_mm.values.max() < 0.5
    qd_err = np.abs(ds.qd.values - _truth(pitch, ds, "qd"))[np.abs(ds.time.values) <= 0.2]
    assert np.degrees(qd_err[:, 3:]).max() < 100.0  # deg/s, against peaks of ~5400 (measured 88)


@pytest.fixture(scope="module")
def noisy(pitch):
    """1 mm noise at 200 Hz; IK of the unfiltered markers, joint angles low-passed at 40 Hz."""
    trial = synthetic.sample_markers(pitch, rate=200.0, noise_mm=1.0)
    return jt.analyze(trial, SYNTH.replace(domain="angles", cutoff_hz=40.0))[0]


@pytest.mark.slow  # ~20 s: the angles-domain configuration (not the default) compiled on the synthetic pitch
def test_noisy_synthetic_pitch(pitch, noisy):
    """Measured: torque RMS errors 6.7-15.6 % over -200..0 ms, wrist_UR's (the smallest torque) 41 %; markers
    1.1-1.5 mm from the fit (noise 1 mm)."""
    err = _torque_errors(pitch, noisy)
    assert err[:-1].max() < 0.2 and err[-1] < 0.5, dict(zip(ARM, err.round(3)))
    assert np.all(noisy.marker_residual_mm.values.mean(0) < 2.0)
    assert noisy.resimulation_error_mm.values.max() < 0.5


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="the issue's 10 % for every arm DOF with 1 mm noise at 200 Hz is not "
    "reached: 6.7-15.6 %, wrist_UR 41 %",
)
def test_noisy_synthetic_pitch_issue_bar(pitch, noisy):
    assert _torque_errors(pitch, noisy).max() < 0.10


def test_release_detection(pitch):
    """The peak-speed rule: release = the filtered hand's peak speed + offset, on the resampling grid."""
    trial = synthetic.sample_markers(pitch, rate=200.0)
    cfg = SYNTH.replace(method="peak_speed", offset_s=0.0, cutoff_hz=90.0)
    got = pipeline.prepare(trial, cfg).release_time_s
    t = np.asarray(pitch.t)
    speed = np.linalg.norm(
        np.gradient(np.asarray(synthetic._markers(pitch.model, pitch.q))[:, -1], t, axis=0), axis=1
    )
    true_peak = t[np.argmax(speed)] - t[0]
    assert abs(got - true_peak) < 1.5e-3  # s
    later = pipeline.prepare(trial, cfg.replace(offset_s=0.007)).release_time_s
    assert later - got == pytest.approx(0.007, abs=1e-12)


@pytest.fixture(scope="module")
def real():
    """The three real pitches, default configuration and Driveline's (``--config driveline``). One trial a
    chunk: the programs ``jaxthrow analyze`` of one file compiles, which the other modules' runs on these pitches
    (test_cli, test_cluster) then read from the suite's compilation cache."""
    trials = [jt.read_c3d(p) for p in bundled_trials()]
    configs = (("default", Config()), ("driveline", load_config("driveline")))
    return {name: jt.analyze_many(trials, cfg, chunk=1) for name, cfg in configs}


def _reference():
    with open(driveline_dir() / "poi_metrics.csv", newline="") as f:
        return {r["session_pitch"]: r for r in csv.DictReader(f)}


_METRICS = {  # summary column: Driveline's poi_metrics column
    "shoulder_ir_velocity_peak_deg_s": "max_shoulder_internal_rotational_velo",
    "elbow_extension_velocity_peak_deg_s": "max_elbow_extension_velo",
    "elbow_varus_moment_peak_Nm": "elbow_varus_moment",
    "shoulder_ir_moment_peak_Nm": "shoulder_internal_rotation_moment",
    "driveline_shoulder_ir_velocity_peak_deg_s": "max_shoulder_internal_rotational_velo",
    "driveline_elbow_extension_velocity_peak_deg_s": "max_elbow_extension_velo",
}


def _errors(results):
    """Relative errors (%) against Driveline's Visual3D values, per summary column, per trial."""
    ref = _reference()
    return {
        k: np.array([100 * (row[k] / float(ref[row["trial"]][v]) - 1) for row in results.summary])
        for k, v in _METRICS.items()
    }


def test_real_pitches_default_configuration(real):
    """Issue 14's bars for the default configuration (lab markers, calibration, residual cutoffs): median error
    against Driveline <= 20 % for IR velocity, <= 10 % for elbow extension, <= 20 % for both moments, the moments
    ranked alike; every frame converged; the re-simulation closes."""
    r = real["default"]
    e = _errors(r)
    assert abs(np.median(e["shoulder_ir_velocity_peak_deg_s"])) <= 20.0, e
    assert abs(np.median(e["elbow_extension_velocity_peak_deg_s"])) <= 10.0, e
    assert abs(np.median(e["elbow_varus_moment_peak_Nm"])) <= 20.0, e
    assert abs(np.median(e["shoulder_ir_moment_peak_Nm"])) <= 20.0, e
    # the virtual markers gave +40..55 %
    assert np.all(np.abs(e["shoulder_ir_velocity_peak_deg_s"]) < 25.0), e
    ref = _reference()
    for ds, row in zip(r.datasets, r.summary):
        assert ds.attrs["ik_markers"] == "lab" and ds.ik_converged.values.all()
        assert ds.resimulation_error_mm.values.max() < 0.5
        # The elbow's angle (a 2-DOF elbow with its pronation axis free read it 35-46 deg low, and went past
        # straight before release: docs/architecture.md, The elbow's third freedom). Measured: 110 / 119 / 120
        # against Driveline's 116 / 109 / 121 deg; 25-30 deg at the least in the last 20 ms.
        t, ef = ds.time.values, np.degrees(ds.q.sel(dof="elbow_EF").values)
        assert "elbow_VV" in ds.dof.values
        flexion = ef[(t >= -0.25) & (t <= 0.0)].max()
        assert abs(flexion - float(ref[row["trial"]]["max_elbow_flexion"])) <= 15.0, (row["trial"], flexion)
        assert ef[(t >= -0.02) & (t <= 0.0)].min() > 15.0, row["trial"]
        pa = ds.pronation_axis.values
        assert np.degrees(np.arccos(abs(pa[1]) / np.linalg.norm(pa))) < 6.0, pa
        assert 22.0 < row["release_hand_speed_m_s"] < 35.0
        assert 0.30 < row["upper_arm_length_m"] < 0.38 and 0.24 < row["forearm_length_m"] < 0.31


def _rms(ds):
    r = ds.marker_residual_mm.values
    return {
        str(m): float(np.sqrt(np.mean(r[:, k] ** 2)))
        for k, m in enumerate(ds.marker.values)
        if ds.marker_weight.values[k] > 0
    }


def test_real_pitches_marker_fit(real):
    """What holds of the marker-fit bars: the styloids and the hand within 8 mm RMS, the sternal and C7
    markers within 15 mm (the rest: below)."""
    for ds in real["default"].datasets:
        rms = _rms(ds)
        assert max(rms[m] for m in ("RWRA", "RWRB", "RFIN")) <= 8.0, rms
        assert max(rms[m] for m in ("C7", "CLAV", "STRN")) <= 15.0, rms


@pytest.mark.xfail(
    strict=True,
    reason="not reached: the epicondyles 7-13 mm, the forearm marker 9-11 mm, the "
    "upper-arm marker 26-35 mm, T10 15-17 mm and the acromions 29-48 mm RMS: the model's shoulder "
    "centre is fixed in a rigid trunk, while the scapula carries the real one several cm",
)
def test_real_pitches_marker_fit_issue_bars(real):
    for ds in real["default"].datasets:
        rms = _rms(ds)
        assert max(rms[m] for m in ("RUPA", "RELB", "RMELB", "RFRM", "RWRA", "RWRB", "RFIN")) <= 8.0, rms
        assert max(rms[m] for m in ("C7", "CLAV", "STRN", "T10")) <= 15.0, rms


def test_real_pitches_driveline_configuration(real):
    """``--config driveline`` (20 Hz): the model's velocities within 10 % of Driveline's (median) and the moments
    within 15 %; Driveline's own conventions from the lab markers (jaxthrow.isb) within 10.5 % (IR velocity),
    5 deg (max ER) and 12 % (elbow extension: 10-11 % high, see jaxthrow.isb)."""
    r = real["driveline"]
    e = _errors(r)
    for k in ("shoulder_ir_velocity_peak_deg_s", "elbow_extension_velocity_peak_deg_s"):
        assert abs(np.median(e[k])) <= 10.0, (k, e[k])
    for k in ("elbow_varus_moment_peak_Nm", "shoulder_ir_moment_peak_Nm"):
        assert abs(np.median(e[k])) <= 15.0, (k, e[k])
    assert np.all(np.abs(e["driveline_shoulder_ir_velocity_peak_deg_s"]) <= 10.5), e
    assert np.all(np.abs(e["driveline_elbow_extension_velocity_peak_deg_s"]) <= 12.0), e
    ref = _reference()
    for row in r.summary:
        er = float(ref[row["trial"]]["max_shoulder_external_rotation"])
        assert abs(row["driveline_shoulder_er_max_deg"] - er) <= 5.0, row
    assert r.config == load_config("driveline") and r.config.cutoff_hz == 20.0


def test_config_file_round_trip_and_errors(tmp_path):
    cfg = Config(
        cutoff_hz=12.5,
        bsip="ae1992",
        residual_grid_hz=(1.0, 40.0, 1.0),
        body_mass_kg=80.0,
        pronation_sd_deg=0.5,
    )
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert load_config(path) == cfg
    assert load_config(None) == Config()
    cases = {
        "[filter]\ncutoff = 3\n": "unknown key filter.cutoff",
        "[filters]\n": "unknown section [filters]",
        "[filter]\ncutoff_hz = -1\n": "filter.cutoff_hz = -1, expected > 0 Hz",
        "[filter]\ncutoff_hz = 'auto'\n": "expected a number (Hz) or 'residual'",
        "[release]\nmethod = 'ball'\n": "release.method = 'ball'",
        "[window]\nstart_s = -0.1\n": "start_s <= integral_start_s",
        "[subject]\nbody_mass_kg = true\n": "subject.body_mass_kg = True",
        "[window\n": "not valid TOML",
        "[ik]\nmethod = 'trajectory'\n[filter]\ndomain = 'angles'\ncutoff_hz = 20\n": (
            "ik.method = 'trajectory' smooths the joint angles in the fit: filter.domain must be 'markers'"
        ),
        "[ik]\nsmoothing = 4\n": "ik.smoothing = 4, expected 2 (acceleration) or 3 (jerk)",
        "[calibration]\npronation_sd_deg = 0\n": "calibration.pronation_sd_deg = 0, expected > 0",
        "[ik]\nelbow_varus_sd_deg = -1\n": "ik.elbow_varus_sd_deg = -1, expected >= 0 (0: no varus DOF)",
    }
    for text, message in cases.items():
        path.write_text(text)
        with pytest.raises(ValueError, match=None) as e:
            load_config(path)
        assert str(path) in str(e.value) and message in str(e.value), (text, str(e.value))
    with pytest.raises(ValueError, match="no such configuration file"):
        load_config(tmp_path / "missing.toml")


def test_bad_trials_are_refused(pitch):
    trial = synthetic.sample_markers(pitch, rate=200.0)
    short = dataclasses.replace(trial, markers=trial.markers[:30])
    with pytest.raises(ValueError, match=r"analysis window -250 .. \+50 ms around release"):
        pipeline.prepare(short, SYNTH)
    with pytest.raises(ValueError, match="body mass unknown"):
        pipeline.prepare(trial, SYNTH.replace(body_mass_kg=None))
    with pytest.raises(ValueError, match="not below the Nyquist"):
        pipeline.prepare(trial, SYNTH.replace(residual_grid_hz=(1.0, 120.0, 1.0)))
    # gaps (gaps.max_fill_s = 0.03 s: 6 frames at 200 Hz): a short one filled and listed, a long one inside the
    # analysis window refused naming the marker and frames, one outside it cut off
    release = float(trial.metadata["release_time_s"])
    r = round(release * 200)
    filled = pipeline.prepare(
        synthetic.sample_markers(pitch, rate=200.0, gaps=[("ELB", r - 20, r - 16)]), SYNTH
    )
    assert filled.filled_gaps == (jt.io.Gap("ELB", r - 20, r - 16),)
    assert filled.release_time_s == pytest.approx(release)
    assert any("ELB frames" in n and "cubic spline" in n for n in filled.trial.notes)
    long = synthetic.sample_markers(pitch, rate=200.0, gaps=[("ELB", r - 20, r - 10)])
    a, b = int(np.floor((release - 0.25 - 0.02) * 200)), int(np.ceil((release + 0.05 + 0.02) * 200))
    with pytest.raises(ValueError) as e:
        pipeline.prepare(long, SYNTH)
    assert str(e.value) == (
        f"{long.path}: gap inside the analysis window (frames {a}-{b}) longer than gaps.max_fill_s (6 frames) or at "
        f"an end of the file: ELB frames {r - 20}-{r - 10} (11, 55.0 ms); fill them, or raise gaps.max_fill_s"
    )
    outside = pipeline.prepare(synthetic.sample_markers(pitch, rate=200.0, gaps=[("ELB", 0, a - 3)]), SYNTH)
    assert outside.release_time_s == pytest.approx(release) and "cut to frames" in outside.trial.notes[-1]
    # ik.method = "trajectory" fits 40 ms more on either side of the window: a trial that ends 20 ms after the
    # window (70 ms after release) is refused, naming the margin
    end = round((release + 0.07) * 200)
    with pytest.raises(
        ValueError, match=r"ms around release at .* and 40 ms either side for ik.method = 'traj"
    ):
        pipeline.prepare(
            dataclasses.replace(trial, markers=trial.markers[:end]), SYNTH.replace(ik_method="trajectory")
        )
    r = jt.analyze_many([trial, short], SYNTH.replace(cutoff_hz=90.0))
    assert len(r.datasets) == 1 and list(r.failures) == [str(short.path)]


def test_results_save_and_load(exact, tmp_path):
    r = jt.Results([exact], SYNTH)
    r.save(tmp_path)
    back = jt.load_results(tmp_path)
    assert back.config == SYNTH and back.names == r.names
    for k in exact.data_vars:
        np.testing.assert_array_equal(back[0][k].values, exact[k].values)
    for k in exact.variables:  # units and long names through save and load (issue 19)
        assert exact[k].attrs["units"] and exact[k].attrs["long_name"], k
        assert back[0][k].attrs == exact[k].attrs, k
    assert back[0].attrs["release_time_s"] == exact.attrs["release_time_s"]
    with open(tmp_path / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and set(jt.results.SUMMARY_COLUMNS) <= set(rows[0])
    assert float(rows[0]["shoulder_ir_velocity_peak_deg_s"]) == pytest.approx(
        r.summary[0]["shoulder_ir_velocity_peak_deg_s"], rel=1e-5
    )
    assert Path(tmp_path / "config.toml").read_text() == SYNTH.to_toml()


def test_clinical_moments_static_signs_and_the_ir_moment_is_tau_ie():
    """Both models (the 13-DOF and the 7-DOF arm on its trunk, ``CLINICAL_DOFS[7]``) with the arm abducted 90 deg,
    at rest in gravity ``-g Z``, elbow straight or flexed 90 deg (forearm forward). The elbow's moment on the
    forearm, hand and ball is ``M = g sum m (r_y, -r_x, 0)`` (``r`` from the elbow): straight, the varus axis is +X
    and ``varus = g sum m r_y``; flexed, the varus and internal-rotation axes are both +Y and ``r_x`` is the
    straight arm's ``-r_y``. So all three are ``g sum m r_y`` of the straight arm (< 0: valgus, external
    rotation). In motion, the 13-DOF internal-rotation moment is the generalized force of ``shoulder_IE`` (the
    shoulder's axes meet at its centre; IE's is the upper arm's long axis)."""
    m13 = jt.models.hirashima2008()
    L = m13.joint_position[m13.dof_index("wrist_FE")]
    r_y = {
        "forearm": m13.segment_com[m13.segment_index("forearm")][1],
        "hand": (L + m13.segment_com[m13.segment_index("hand")])[1],
        "ball": (L + m13.segment_com[m13.segment_index("ball")])[1],
    }
    expected = 9.80665 * sum(m13.segment_mass[m13.segment_index(s)] * r for s, r in r_y.items())

    @jax.jit
    def moments(q13, q7):
        z13, z7 = np.zeros(13), np.zeros(7)
        arm, base = jt.models.liu_gao_from_hirashima(m13, q13, z13, z13)
        return jnp.stack(
            [
                jt.clinical_moments(m13, q13, z13, z13),
                jt.clinical_moments(arm, q7, z7, z7, base, pipeline.CLINICAL_DOFS[7]),
            ]
        )

    flexed13, flexed7 = np.zeros(13), np.zeros(7)
    flexed13[m13.dof_index("elbow_EF")] = flexed7[4] = np.pi / 2
    straight, flexed = moments(np.zeros(13), np.zeros(7)), moments(flexed13, flexed7)
    assert float(expected) < -1.0
    np.testing.assert_allclose(straight[:, 0], expected, rtol=1e-9)  # varus, both models
    np.testing.assert_allclose(flexed, expected, rtol=1e-9)  # varus and internal rotation, both models
    q, qd, qdd = jt.models.sample_state(m13)
    ir = jt.clinical_moments(m13, q, qd, qdd)[1]
    assert float(ir) == pytest.approx(
        float(jt.rnea(m13, q, qd, qdd)[m13.dof_index("shoulder_IE")]), rel=1e-10
    )
