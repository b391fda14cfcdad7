"""Plausibility checks at the boundary (jaxthrow.checks): each names what it found, its limit and the [checks]
key that overrides it; a failing trial is a per-trial failure of a batch and an error (exit 2) of `analyze`."""

import contextlib
import dataclasses
import io

import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import synthetic
from jaxthrow.analysis import checks, pipeline
from jaxthrow.analysis.config import Config
from jaxthrow.cli import main

SYNTH = Config(mapping="virtual", handedness="right", body_mass_kg=88.0, method="metadata", cutoff_hz=20.0)


@pytest.fixture(scope="module")
def trial():
    return synthetic.sample_markers(synthetic.synthetic_pitch(), rate=200.0)


@pytest.fixture(scope="module")
def prepared(trial):
    return pipeline.prepare(trial, SYNTH)


def test_a_plausible_trial_passes(prepared):
    assert checks.problems(prepared, SYNTH) == []
    assert checks.check_prepared(prepared, SYNTH) is prepared
    lengths = checks.segment_lengths(prepared.markers)
    assert 0.25 < lengths["upper_arm_length_m"] < 0.35 and 0.05 < lengths["hand_length_m"] < 0.12
    assert (
        checks.trunk_tilt_deg(prepared.markers) < 45
        and 20 < checks.hand_speed_peak(prepared.markers, 2000.0) < 45
    )


def test_markers_in_mm_read_as_m(prepared):
    p = prepared._replace(markers=1e3 * prepared.markers)
    with pytest.raises(ValueError) as e:
        checks.check_prepared(p, SYNTH)
    msg = str(e.value)
    assert msg.startswith("<synthetic>: implausible trial: trunk T-LOW -> T-UP (median) ")
    ua = checks.segment_lengths(p.markers)["upper_arm_length_m"]
    assert (
        f"upper arm SHO -> ELB (median) {ua:.4g} m is outside checks.upper_arm_length_m = [0.15, 0.5]: are the "
        "units right (the mapping's meta.units, markers.units or --units)? Does the mapping give the right markers?; "
        "to accept it, set checks.upper_arm_length_m in the configuration"
    ) in msg
    speed = checks.hand_speed_peak(p.markers, 2000.0)
    assert msg.endswith(
        f"the hand (MP) peaks at {speed:.4g} m/s, more than checks.hand_speed_max_m_s = 60: are the units right "
        "(the mapping's meta.units, markers.units or --units)? To accept it, set checks.hand_speed_max_m_s in the "
        "configuration"
    )


def test_hand_speed_bound_and_its_override(prepared):
    speed = checks.hand_speed_peak(prepared.markers, 2000.0)
    low = SYNTH.replace(hand_speed_max_m_s=10.0)
    assert checks.problems(prepared, low) == [
        (
            f"the hand (MP) peaks at {speed:.4g} m/s, more than checks.hand_speed_max_m_s = 10: are the units right "
            "(the mapping's meta.units, markers.units or --units)? To accept it, set checks.hand_speed_max_m_s in "
            "the configuration"
        )
    ]


def test_a_wrong_up_axis_is_caught(prepared):
    x = prepared.markers
    sideways = np.stack([x[..., 0], -x[..., 2], x[..., 1]], axis=-1)  # the lab's -y taken as up
    p = prepared._replace(markers=sideways)
    tilt = checks.trunk_tilt_deg(sideways)
    assert tilt > 80
    assert checks.problems(p, SYNTH) == [
        (
            f"the thorax (T-LOW -> T-UP) leans {tilt:.0f} deg from the model's vertical (median over the window), "
            "more than checks.trunk_tilt_max_deg = 60: is the mapping's meta.up the lab's vertical axis? To accept "
            "it, set checks.trunk_tilt_max_deg in the configuration"
        )
    ]
    assert checks.problems(p, SYNTH.replace(trunk_tilt_max_deg=180.0)) == []


def test_body_mass_and_height(prepared):
    p = prepared._replace(body_mass_kg=194.0 * 2.2, trial=dataclasses.replace(prepared.trial, height=72.0))
    assert checks.problems(p, SYNTH) == [
        (
            "body mass 426.8 kg is outside checks.body_mass_kg = [30, 200]: is it in kg (subject.body_mass_kg, "
            "--body-mass or the metadata)?; to accept it, set checks.body_mass_kg in the configuration"
        ),
        (
            "height 72 m is outside checks.height_m = [1.2, 2.3]: is it in metres (the metadata)?; to accept it, "
            "set checks.height_m in the configuration"
        ),
    ]
    wide = SYNTH.replace(check_body_mass_kg=(30.0, 500.0), check_height_m=(1.0, 100.0))
    assert checks.problems(p, wide) == []


def test_a_failing_check_is_a_per_trial_failure(trial):
    big = dataclasses.replace(trial, markers=1e3 * trial.markers)
    r = jt.analyze_many([big], SYNTH)
    assert r.datasets == [] and "implausible trial" in r.failures[str(big.path)]
    with pytest.raises(ValueError, match="implausible trial"):
        jt.analyze(big, SYNTH)


def test_analyze_exits_2_on_a_trial_in_mm_read_as_m(trial, tmp_path):
    csv = tmp_path / "pitch.csv"
    head = ["time"] + [f"{m}_{a}" for m in trial.labels for a in "xyz"]
    rows = np.column_stack([trial.time, 1e3 * trial.markers.reshape(trial.n_frames, -1)])
    csv.write_text(",".join(head) + "\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    argv = [
        "analyze",
        csv,
        "--mapping",
        "virtual",
        "--hand",
        "right",
        "--body-mass",
        "88",
        "--out",
        tmp_path / "o",
    ]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    assert rc == 2 and err.getvalue().count("\n") == 1
    assert err.getvalue().startswith(f"jaxthrow: error: {csv}: implausible trial: ")
    assert "checks.upper_arm_length_m = [0.15, 0.5]" in err.getvalue()
    assert "checks.hand_speed_max_m_s = 60" in err.getvalue()
    assert not (tmp_path / "o").exists()


def test_bad_check_values_in_the_config():
    with pytest.raises(ValueError, match=r"checks.upper_arm_length_m = \[0.5, 0.1\], expected \[low, high\]"):
        Config(upper_arm_length_m=(0.5, 0.1))
    with pytest.raises(ValueError, match=r"checks.hand_speed_max_m_s = 0.0, expected > 0"):
        Config(hand_speed_max_m_s=0.0)
