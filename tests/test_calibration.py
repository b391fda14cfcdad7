"""Subject calibration and IK to lab markers on ground truth: a thrower whose elbow differs from the model's
(12 deg carrying angle, flexion and pronation axes tilted 4 and 3 deg), Driveline-named lab markers at
realistic places (:data:`jaxthrow.synthetic.LAB_MARKERS`), mapped by the bundled Driveline rules."""

import dataclasses
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import synthetic
from jaxthrow.analysis import calibration, pipeline
from jaxthrow.analysis.config import Config
from jaxthrow.throwing.mapping import load_mapping

CFG = Config(mapping="driveline", handedness="right", body_mass_kg=88.0, method="metadata")
ARM = ("RUPA", "RELB", "RMELB", "RFRM", "RWRA", "RWRB")  # on the upper arm and forearm (RFIN: below)


@pytest.fixture(scope="module")
def truth():
    model = synthetic.lab_model()
    return model, synthetic.synthetic_pitch(model=model)


def _run(truth, static=None, **kw):
    model, pitch = truth
    keys = ("cutoff_hz", "ik_method", "mapping")
    cfg = CFG.replace(**{k: v for k, v in kw.items() if k in keys})
    trial = synthetic.sample_markers(
        pitch, rate=360.0, seed=5, **{k: v for k, v in kw.items() if k not in keys}
    )
    return trial, jt.analyze(trial, cfg, static=static)


@pytest.fixture(scope="module")
def known_hand(tmp_path_factory):
    """The bundled Driveline mapping with RFIN's place on the hand given, the truth's
    (:func:`jaxthrow.synthetic.lab_mapping`)."""
    return str(synthetic.lab_mapping(tmp_path_factory.mktemp("mapping") / "driveline_known_hand.toml"))


@pytest.fixture(scope="module")
def exact(truth, known_hand):
    return _run(truth, cutoff_hz=60.0, mapping=known_hand)


@pytest.fixture(scope="module")
def noisy(truth, known_hand):
    return _run(truth, noise_mm=1.0, skin_mm=2.0, cutoff_hz=40.0, mapping=known_hand)


def _truth_metrics(truth, t):
    model, pitch = truth
    q, qd, qdd = (np.asarray(x) for x in pitch.state(jnp.asarray(t)))
    i = model.dof_index
    moments = jax.vmap(lambda s, *a: pipeline.clinical_moments(jt.models.release_ball(model, s >= 0), *a))(
        jnp.asarray(t), q, qd, qdd
    )
    m = np.asarray(moments).max(0)
    return {
        "shoulder_ir_velocity_peak_deg_s": np.degrees(qd[:, i("shoulder_IE")].max()),
        "elbow_extension_velocity_peak_deg_s": np.degrees(-qd[:, i("elbow_EF")].min()),
        "elbow_varus_moment_peak_Nm": m[0],
        "shoulder_ir_moment_peak_Nm": m[1],
        "shoulder_er_max_deg": np.degrees(-q[:, i("shoulder_IE")].min()),
    }


def _errors(truth, results):
    ds, row = results[0], results.summary[0]
    ref = _truth_metrics(truth, ds.time.values)
    return {k: (row[k] - v if k.endswith("_deg") else 100 * (row[k] / v - 1)) for k, v in ref.items()}


def _assert_issue_bars(truth, results):
    """Issue 14's ground-truth bars: peak speeds and moments within 5 %, max ER within 3 deg."""
    e = _errors(truth, results)
    for k, v in e.items():
        assert abs(v) <= (3.0 if k.endswith("_deg") else 5.0), e


def _offset_errors_mm(truth, ds):
    """Each lab marker's calibrated offset against the truth (mm), and the shoulder centre's. The trunk's
    (and the shoulder centre, in the trunk frame) are compared after the rigid motion that best aligns the
    calibrated trunk markers with the true ones (Kabsch): where the trunk frame sits is the mapping's choice
    (T-LOW = mid(STRN, T10), 19 cm above the truth's; its axis along mid(CLAV, C7)), which the offsets and the
    shoulder centre follow together."""
    model = truth[0]
    names = list(ds.marker.values)
    ours = {n: ds.marker_offset.values[names.index(n)] for n in synthetic.LAB_MARKERS}
    true = {n: np.asarray(model.marker_offset[model.marker_index(n)]) for n in synthetic.LAB_MARKERS}
    trunk = [n for n, (b, _) in synthetic.LAB_MARKERS.items() if b == "trunk_LR"]
    A, B = np.array([ours[n] for n in trunk]), np.array([true[n] for n in trunk])
    U, _, Vt = np.linalg.svd((A - A.mean(0)).T @ (B - B.mean(0)))
    R = (U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt).T

    def align(x):
        return R @ (x - A.mean(0)) + B.mean(0)

    e = {n: (align(ours[n]) if n in trunk else ours[n]) - true[n] for n in synthetic.LAB_MARKERS}
    sh = align(ds.shoulder_position.values) - np.asarray(model.joint_position[model.dof_index("shoulder_FE")])
    return {n: 1e3 * float(np.linalg.norm(v)) for n, v in e.items()}, 1e3 * float(np.linalg.norm(sh))


def test_exact_markers_recover_the_kinematics_the_loads_and_the_subject(truth, exact):
    """Noise-free lab markers, RFIN's place on the hand known (``known_hand``): issue 14's bars, peak speeds and
    moments within 5 % and max ER within 3 deg (measured: moments -1.9 and -1.3 %, max ER +2.5 deg); the
    calibrated upper arm
    and forearm within 2 mm; the trunk's offsets within 3 mm, the arm's within 5 mm and the shoulder centre
    within 8 mm (trunk and shoulder after aligning the frames: see _offset_errors_mm); the carrying angle near
    the true 12 deg. With the bundled mapping (RFIN on the hand's axis) the same markers give wrist_FE
    and wrist_UR constant errors of +7.6 and -13.7 deg, and the moments -12 %: see docs/architecture.md."""
    model, _ = truth
    _, res = exact
    ds = res[0]
    _assert_issue_bars(truth, res)
    assert abs(float(ds.upper_arm_length) - 0.30) < 2e-3 and abs(float(ds.forearm_length) - 0.27) < 2e-3
    off, sh = _offset_errors_mm(truth, ds)
    assert max(off[n] for n in ARM) < 5.0, off  # issue bar 3 mm: see test_exact_markers_offsets_issue_bar
    assert max(off[n] for n, (b, _) in synthetic.LAB_MARKERS.items() if b == "trunk_LR") < 3.0, off
    assert sh < 8.0, sh  # 6.0 mm measured: the truth's tilted elbow axes are absorbed partly here too
    assert 8.0 < np.degrees(float(ds.carrying_angle)) < 14.0
    assert ds.attrs["ik_markers"] == "lab" and ds.ik_converged.values.all()
    fitted = ds.marker_residual_mm.values[:, ds.marker_weight.values > 0]
    assert np.sqrt(np.mean(fitted**2)) < 1.5  # the model cannot tilt its axes as the truth's do: ~1 mm


def test_noisy_markers_with_skin_motion(truth, noisy):
    """1 mm noise and 2 mm of skin motion at 360 Hz (40 Hz low-pass; RFIN's place known): what holds (measured:
    IR velocity +2.3 %, elbow extension -4.0 %, max ER +2.7 deg, +2.0 to +3.2 over seeds 1-4: the elbow's varus DOF
    leaves the humerus's twist at 90 deg of flexion to the epicondyles; the moments' 5 % bar is below)."""
    _, res = noisy
    ds = res[0]
    e = _errors(truth, res)
    assert abs(e["shoulder_ir_velocity_peak_deg_s"]) <= 5.0, e
    assert abs(e["shoulder_er_max_deg"]) <= 3.0, e
    assert abs(e["elbow_extension_velocity_peak_deg_s"]) <= 5.0, e
    assert abs(float(ds.upper_arm_length) - 0.30) < 2e-3 and abs(float(ds.forearm_length) - 0.27) < 2e-3
    off, _ = _offset_errors_mm(truth, ds)
    assert max(off[n] for n in ARM) < 8.0, off


@pytest.mark.xfail(
    strict=True,
    reason="not reached: an arm marker's offset (RUPA) 4.6 mm off on exact markers "
    "(the model's plain axes absorb the truth's tilted ones partly in the offsets)",
)
def test_exact_markers_offsets_issue_bar(truth, exact):
    off, _ = _offset_errors_mm(truth, exact[1][0])
    assert max(off[n] for n in ARM) < 3.0, off


@pytest.mark.xfail(
    strict=True,
    reason="not reached with 1 mm noise and 2 mm skin motion (40 Hz low-pass, per-frame "
    "IK, RFIN's place known): varus and IR moment peaks -7.0 and -4.6 % (the speeds within 4.0 %)",
)
def test_noisy_markers_issue_bars(truth, noisy):
    _assert_issue_bars(truth, noisy[1])


@pytest.fixture(scope="module")
def noisy_trajectory(truth, known_hand):
    return _run(truth, noise_mm=1.0, skin_mm=2.0, ik_method="trajectory", mapping=known_hand)


@pytest.mark.slow  # ~60 s: the trajectory fit (not the default) compiled on the synthetic pitch
def test_trajectory_ik_on_noisy_markers(truth, noisy, noisy_trajectory):
    """``ik.method = "trajectory"`` on the unfiltered noisy markers (residual-analysis cutoffs set its prior)
    against filtering the markers at 40 Hz, then per-frame IK (``noisy``), RFIN's place known. Measured on the
    fastball with the 14-DOF fit (2026-12-18): IR velocity +0.8 %, elbow extension -4.3 %, varus +20.7 %, IR moment
    +15.7 %, max ER +3.0 deg, against +2.3, -4.0, -7.0, -4.6 % and +2.7 deg per frame (the 13-DOF fit: -5.6,
    -4.8, +15.2, +11.8 % against +3.7, -2.9, -7.1, -6.5 %). The per-frame fit is closer on every load, which is
    why it is the default (docs/architecture.md); this test fails, and the default should be revisited, when
    the trajectory fit comes closer."""
    e, frames = _errors(truth, noisy_trajectory[1]), _errors(truth, noisy[1])
    assert (
        abs(e["shoulder_ir_velocity_peak_deg_s"]) <= 7.0
        and abs(e["elbow_extension_velocity_peak_deg_s"]) <= 7.0
    ), e
    assert abs(e["elbow_varus_moment_peak_Nm"]) <= 25.0 and abs(e["shoulder_ir_moment_peak_Nm"]) <= 25.0, e
    assert abs(e["shoulder_er_max_deg"]) <= 3.5, e
    for k in ("elbow_varus_moment_peak_Nm", "shoulder_ir_moment_peak_Nm"):
        assert abs(frames[k]) < abs(e[k]), (k, e, frames)
    ds = noisy_trajectory[1][0]
    assert ds.ik_converged.values.all() and ds.attrs["ik_method"] == "trajectory"
    assert ds.sizes["time"] == noisy[1][0].sizes["time"]  # the margins are cut off


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="not reached by ik.method = 'trajectory' with 1 mm noise and 2 mm skin "
    "motion (RFIN's place known): varus and IR moments +20.7 and +15.7 %",
)
def test_trajectory_ik_issue_bars(truth, noisy_trajectory):
    _assert_issue_bars(truth, noisy_trajectory[1])


def test_calibrate_recovers_parameters_from_a_perturbed_guess(truth):
    """calibration.calibrate alone, on exact markers of the true model: from lengths 1 cm off, offsets 5 mm
    off and the pronation axis tilted 5 deg further, the lengths, offsets and axis come back (the priors pull
    toward the guess, so not to round-off); a tight ``Prior.pronation`` holds the axis at its guess instead;
    ``parameters`` / ``with_parameters`` are inverse."""
    model, pitch = truth
    theta = np.asarray(calibration.parameters(model))
    np.testing.assert_allclose(
        calibration.parameters(calibration.with_parameters(model, theta)), theta, atol=1e-12
    )
    idx = np.arange(0, len(pitch.t), 16)
    X = np.asarray(synthetic._markers(model, pitch.q[idx]))
    rng = np.random.default_rng(0)
    guess_theta = theta.copy()
    guess_theta[3:5] += 0.01
    guess_theta[calibration.N_SUBJECT :] += rng.normal(0.0, 0.005, theta.size - calibration.N_SUBJECT)
    guess_theta[7] += np.tan(np.deg2rad(5.0))  # the pronation axis's tilt toward the forearm's x
    guess = calibration.with_parameters(model, jnp.asarray(guess_theta))
    W = np.array([0.0 if n in jt.models.HIRASHIMA_MARKERS else 1.0 for n in model.marker_names])
    prior = calibration.Prior(1e-3, 0.05, 0.5, np.full((len(W), 3), 0.05))
    q0 = np.asarray(pitch.q[idx]) + np.deg2rad(3.0)
    c = calibration.calibrate(guess, X, W, q0, prior)
    assert bool(c.converged)
    assert abs(float(c.upper_arm_length) - 0.30) < 1e-3 and abs(float(c.forearm_length) - 0.27) < 1e-3
    arm = [model.marker_index(n) for n in ARM]
    assert 1e3 * np.abs(np.asarray(c.marker_offset)[arm] - np.asarray(model.marker_offset)[arm]).max() < 2.5
    assert float(np.asarray(c.rms_mm)[W > 0].max()) < 0.5
    fitted = np.asarray(calibration.parameters(c.model))
    assert abs(np.degrees(np.arctan(fitted[7]) - np.arctan(theta[7]))) < 0.5  # deg: back from 5 deg off
    held = calibration.calibrate(guess, X, W, q0, prior._replace(pronation=1e-5))
    assert np.abs(np.asarray(calibration.parameters(held.model))[7:9] - guess_theta[7:9]).max() < 1e-4


def test_lab_mapping_errors(tmp_path):
    text = (jt.mapping.mappings_dir() / "driveline.toml").read_text()
    cases = {
        'C7 = { segment = "trunk" }': (
            'C7 = { segment = "torso" }',
            "lab.C7.segment is 'torso', expected a segment",
        ),
        '"{S}FIN" = { segment = "hand" }': (
            '"{S}FIN" = { segment = "hand", weight = -1 }',
            "lab.{S}FIN.weight is -1",
        ),
        'CLAV = { segment = "trunk" }': (
            'CLAV = { segment = "trunk", offset = [0, 1] }',
            "lab.CLAV.offset is [0, 1]",
        ),
        'STRN = { segment = "trunk" }': (
            'STRN = { segment = "trunk", side = 1 }',
            "unknown key lab.STRN.side",
        ),
    }
    for old, (new, message) in cases.items():
        assert old in text
        path = tmp_path / "m.toml"
        path.write_text(text.replace(old, new))
        with pytest.raises(ValueError) as e:
            load_mapping(path)
        assert str(path) in str(e.value) and message in str(e.value), str(e.value)


def test_missing_lab_marker_is_a_per_trial_failure(truth):
    """A lab marker the file lacks: a failure that names it."""
    _, pitch = truth
    trial = synthetic.sample_markers(pitch, rate=360.0)
    keep = [k for k, n in enumerate(trial.labels) if n != "RMELB"]

    short = dataclasses.replace(
        trial, labels=tuple(trial.labels[k] for k in keep), markers=trial.markers[:, keep]
    )
    with pytest.raises(ValueError, match="RMELB"):
        pipeline.prepare(short, CFG)
    with pytest.raises(ValueError, match=r"ik.markers = 'lab', but the mapping .* has no \[lab\] section"):
        pipeline.prepare(trial, CFG.replace(mapping="virtual", ik_markers="lab"))


# --- the subject calibrated from a static trial (pipeline.calibrate_static) ---

STATIC = "static_01.c3d"


@pytest.fixture(scope="module")
def static(truth):
    """A static trial of the truth's thrower (arm abducted, elbow flexed 90 deg), 1 mm noise, as long as the
    throw's trial (181 frames at 360 Hz, so the filter's program is the throw's)."""
    return synthetic.static_trial(truth[0], duration_s=0.5, rate=360.0, noise_mm=1.0, seed=1, path=STATIC)


@pytest.fixture(scope="module")
def from_static(truth, known_hand, static):
    """``noisy``'s throw with the subject calibrated from ``static`` and held (the IK's start: a pose-only fit)."""
    return _run(truth, static, noise_mm=1.0, skin_mm=2.0, cutoff_hz=40.0, mapping=known_hand)


def test_static_trial_calibrates_the_lengths_and_offsets(truth, static, from_static):
    """1 mm noise: the arm's lengths within 2 mm of the truth (measured +1.0 and +0.3 mm), the trunk's and the
    forearm's offsets within 3 mm (0.2 and 0.2-0.5 mm). What one pose does not identify is held: the shoulder
    centre and the lengths at the virtual markers' values (computed here from the static markers by Driveline's
    rules). The shoulder rule's centre sits 2.8 cm from the truth's, so the upper arm's offsets, relative to it,
    are off by up to 15 mm (RUPA; the epicondyles 2-5 mm). The elbow's axes stay near their priors: the carrying
    angle, the same rotation at one pose as elbow_VV, settles between its prior (0) and the truth (12 deg), the
    pronation axis within 1 deg of the forearm's axis (the truth's: 3 deg)."""
    _, res = from_static
    ds = res[0]
    assert ds.attrs["static_file"] == STATIC and ds.attrs["ik_markers"] == "lab"
    assert ds.ik_converged.values.all()
    assert abs(float(ds.upper_arm_length) - 0.30) < 2e-3 and abs(float(ds.forearm_length) - 0.27) < 2e-3
    off, _ = _offset_errors_mm(truth, ds)
    trunk = [n for n, (b, _) in synthetic.LAB_MARKERS.items() if b == "trunk_LR"]
    assert max(off[n] for n in trunk + ["RFRM", "RWRA", "RWRB", "RFIN"]) < 3.0, off
    assert max(off[n] for n in ("RUPA", "RELB", "RMELB")) < 20.0, off
    # held at the virtual markers' medians: Driveline's rules on the static trial's markers
    x = {n: static.marker(n) for n in static.labels}
    t_low, t_up = 0.5 * (x["STRN"] + x["T10"]), 0.5 * (x["CLAV"] + x["C7"])
    axis = (t_up - t_low) / np.linalg.norm(t_up - t_low, axis=1)[:, None]
    sho = x["RSHO"] - 0.17 * np.linalg.norm(x["RSHO"] - x["LSHO"], axis=1)[:, None] * axis
    elb, wc = 0.5 * (x["RELB"] + x["RMELB"]), 0.5 * (x["RWRA"] + x["RWRB"])
    med = lambda v: float(np.median(np.linalg.norm(v, axis=1)))
    assert abs(float(ds.upper_arm_length) - med(sho - elb)) < 3e-4
    assert abs(float(ds.forearm_length) - med(elb - wc)) < 3e-4
    assert abs(float(np.linalg.norm(ds.shoulder_position)) - med(sho - t_low)) < 3e-4
    tilt = np.degrees(np.arccos(float(ds.pronation_axis.values[1])))
    assert 0.0 < tilt < 1.0, tilt  # near its prior's centre, the forearm's axis (the truth's: 3 deg)
    assert 0.0 < np.degrees(float(ds.carrying_angle)) < 12.0


def test_static_trial_with_the_true_joint_centres(truth, known_hand, static, tmp_path):
    """Where the mapping's rules put the joint centres right (here SHO = the truth's centre), a static trial
    identifies every offset: all within 3 mm (measured: RUPA 2.8 mm, the others 0.1-0.3 mm), and the throw's IR
    velocity within 5 % (measured +3.2 %; elbow extension -5.0 %, varus -8.7 %, IR moment -5.7 %, max ER
    +5.8 deg: the elbow's axes are the priors', not the truth's)."""
    text = Path(known_hand).read_text()
    old = next(line for line in text.splitlines() if line.startswith("SHO = "))
    mapping = tmp_path / "true_shoulder.toml"
    mapping.write_text(text.replace(old, 'SHO = { rule = "marker", marker = "SHO" }'))
    _, res = _run(truth, static, noise_mm=1.0, skin_mm=2.0, cutoff_hz=40.0, mapping=str(mapping))
    off, _ = _offset_errors_mm(truth, res[0])
    assert max(off.values()) < 3.0, off
    e = _errors(truth, res)
    assert abs(e["shoulder_ir_velocity_peak_deg_s"]) < 5.0, e


def test_static_calibration_against_the_dynamic_one(truth, noisy, from_static):
    """The same noisy throw, the subject calibrated from the static trial or from the throw's own frames
    (``noisy``). Measured against the truth (static / dynamic): IR velocity +13.8 / +2.3 %, elbow extension
    -4.9 / -4.0 %, varus moment -7.4 / -7.0 %, IR moment -2.6 / -4.6 %, max ER +7.4 / +2.7 deg. The moments and
    the elbow agree; the humerus's rotation does not: the static model's shoulder centre is the mapping's rule,
    2.8 cm from the truth's, which the throw's motion finds and one pose cannot
    (test_static_trial_with_the_true_joint_centres: +3.2 % with the true centre)."""
    s, d = _errors(truth, from_static[1]), _errors(truth, noisy[1])
    for k in (
        "elbow_extension_velocity_peak_deg_s",
        "elbow_varus_moment_peak_Nm",
        "shoulder_ir_moment_peak_Nm",
    ):
        assert abs(s[k]) < 10.0 and abs(s[k] - d[k]) < 5.0, (k, s, d)
    assert abs(s["shoulder_ir_velocity_peak_deg_s"]) < 16.0 and abs(s["shoulder_er_max_deg"]) < 9.0, s
    assert abs(d["shoulder_ir_velocity_peak_deg_s"]) < abs(s["shoulder_ir_velocity_peak_deg_s"]), (s, d)


def _calibrate_static(static, mapping, **kw):
    lab = list(load_mapping(mapping).lab_markers)
    return pipeline.calibrate_static(static, lab, "right", CFG.replace(mapping=mapping, **kw), 88.0)


def test_bad_static_trials(truth, known_hand, static):
    """Each way a static trial cannot serve: a ValueError naming the file, and the marker or frames."""
    model, pitch = truth
    path = load_mapping(known_hand).path
    keep = [k for k, n in enumerate(static.labels) if n != "RMELB"]
    short = dataclasses.replace(
        static, labels=tuple(static.labels[k] for k in keep), markers=static.markers[:, keep]
    )
    with pytest.raises(ValueError) as e:
        _calibrate_static(short, known_hand)
    assert str(e.value) == f"{STATIC}: the static trial has no marker 'RMELB', which the mapping {path} needs"

    brief = synthetic.static_trial(model, duration_s=0.1, rate=360.0, path=STATIC)
    with pytest.raises(ValueError) as e:
        _calibrate_static(brief, known_hand)
    assert str(e.value) == (
        f"{STATIC}: the static trial has 37 frames with every marker the mapping needs (0.103 s at 360 Hz); it "
        "needs at least 60 (calibration.frames = 60)"
    )

    X = np.array(static.markers)
    X[50:71, static.labels.index("RELB")] = np.nan  # 21 frames; gaps.max_fill_s = 0.03 s fills 10
    with pytest.raises(ValueError) as e:
        _calibrate_static(dataclasses.replace(static, markers=X), known_hand)
    assert str(e.value) == (
        f"{STATIC}: static trial gap longer than gaps.max_fill_s (10 frames): RELB frames 50-70 (21, 58.3 ms); "
        "fill them, or raise gaps.max_fill_s"
    )

    # a marker missing at the start: the marker-complete part is calibrated (181 frames: the programs above)
    late = synthetic.static_trial(model, duration_s=210 / 360, rate=360.0, noise_mm=1.0, seed=2, path=STATIC)
    X = np.array(late.markers)
    X[:30, late.labels.index("RELB")] = np.nan
    _, cal = _calibrate_static(dataclasses.replace(late, markers=X), known_hand)
    assert bool(cal.converged) and float(np.max(cal.rms_mm[7:])) < 3.0

    X = np.array(static.markers)
    X[:, static.labels.index("RFIN")] += np.linspace(0.0, 0.08, len(X))[:, None] * [
        1.0,
        0.0,
        0.0,
    ]  # MP = RFIN
    with pytest.raises(ValueError) as e:
        _calibrate_static(dataclasses.replace(static, markers=X), known_hand)
    m = re.fullmatch(
        rf"{STATIC}: not a static trial: the virtual marker MP moves over (\d+) mm \(its range over the 181 frames "
        r"used\), more than 50 mm; give a trial of the subject standing still in one pose",
        str(e.value),
    )
    assert m and abs(int(m.group(1)) - 80) <= 2, str(e.value)

    with pytest.raises(ValueError) as e:
        pipeline.prepare(
            synthetic.sample_markers(pitch, rate=360.0), CFG.replace(ik_markers="virtual"), static=static
        )
    assert str(e.value) == (
        f"{STATIC}: a static trial has no use with ik.markers = 'virtual' and the mapping "
        f"{load_mapping('driveline').path} (the IK fits the seven virtual markers, and the subject's model comes "
        "from <synthetic>'s own); use a mapping with a [lab] section and ik.markers = 'lab' or 'auto', or leave "
        "out the static trial"
    )


@pytest.mark.slow  # ~5 s: the calibration compiled for 2 steps (its step count is part of its program)
def test_a_static_calibration_that_does_not_converge(truth, known_hand, static):
    """Two Levenberg-Marquardt steps are not enough: the message names the static file."""
    with pytest.raises(ValueError) as e:
        _calibrate_static(static, known_hand, calibration_iterations=2)
    assert str(e.value).startswith(
        f"{STATIC}: the static calibration did not converge in 2 steps (worst marker "
    )
    assert str(e.value).endswith(
        "mm RMS); check the mapping's [lab] segments, or raise calibration.iterations"
    )
