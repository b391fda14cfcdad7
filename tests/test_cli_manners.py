"""The command line's manners: --version, usage when bare, a folder given to analyze, a config value of the
wrong type, and the units of CSV and TRC files from the mapping, the configuration or --units."""

import contextlib
import io

import numpy as np
import pytest

from jaxthrow import synthetic
from jaxthrow.cli import _version, main, read_trial
from jaxthrow.io import read_trc


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def test_version():
    rc, out, err = _run(["--version"])
    assert rc == 0 and out == f"jaxthrow {_version()}\n" and err == ""


def test_bare_command_prints_usage():
    rc, out, err = _run([])
    assert rc == 0 and err == ""
    assert out.startswith("usage: jaxthrow [-h] [--version]") and "analyze" in out and "batch" in out


def test_a_folder_given_to_analyze(tmp_path):
    rc, out, err = _run(["analyze", tmp_path])
    assert rc == 2 and out == ""
    assert err == (
        f"jaxthrow: error: {tmp_path}: is a folder: "
        f"use `jaxthrow batch {tmp_path} --out DIR` for a folder of trials\n"
    )


@pytest.mark.parametrize(
    "text, message",
    [
        ('[ik]\niterations = "many"\n', "ik.iterations = 'many': expected a positive integer"),
        ("[filter]\norder = 2.5\n", "filter.order = 2.5: expected a positive integer"),
        ("[calibration]\nframes = 1.5\n", "calibration.frames = 1.5: expected an integer >= 4"),
        ('[resample]\nrate_hz = "fast"\n', "resample.rate_hz = 'fast': expected a number"),
        ("[markers]\nmapping = 3\n", "markers.mapping = 3: expected a string"),
        ("[checks]\nheight_m = 2.0\n", "checks.height_m = 2.0: expected a list [low, high]"),
    ],
)
def test_a_wrong_type_in_the_config_names_the_type(tmp_path, text, message):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    rc, _, err = _run(["analyze", "x.c3d", "--config", cfg])
    assert rc == 2 and err == f"jaxthrow: error: {cfg}: {message}\n"


@pytest.fixture(scope="module")
def trial():
    return synthetic.sample_markers(synthetic.synthetic_pitch(), rate=200.0)


def _trc(trial, path, units_cell):
    names = "\t\t\t".join(trial.labels)
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits",
        f"200\t200\t{trial.n_frames}\t{len(trial.labels)}\t{units_cell}",
        f"Frame#\tTime\t{names}",
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(trial.labels))),
        "",
    ]
    x = 1e3 * trial.markers.reshape(trial.n_frames, -1)
    lines += [
        f"{k + 1}\t{t:.6f}\t" + "\t".join(f"{v:.6f}" for v in row)
        for k, (t, row) in enumerate(zip(trial.time, x))
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_trc_header_units_win_over_the_mapping(trial, tmp_path):
    with_units = _trc(trial, tmp_path / "a.trc", "mm")
    r = read_trc(with_units, default_units="m")
    np.testing.assert_allclose(r.markers, trial.markers, atol=1e-9)
    without = _trc(trial, tmp_path / "b.trc", "")
    r = read_trc(without, default_units="mm")
    np.testing.assert_allclose(r.markers, trial.markers, atol=1e-9)
    assert r.notes[0] == "no Units in the header; read as mm (the mapping's or the configuration's units)"
    with pytest.raises(ValueError, match="the header's Units"):
        read_trc(without)


def test_csv_units_from_the_mapping_or_units(trial, tmp_path):
    csv = tmp_path / "p.csv"
    head = ["time"] + [f"Subject:{m}_{a}" for m in trial.labels for a in "xyz"]
    rows = np.column_stack([trial.time, 1e3 * trial.markers.reshape(trial.n_frames, -1)])
    csv.write_text(",".join(head) + "\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    r = read_trial(csv, "mm")
    np.testing.assert_allclose(r.markers, trial.markers, atol=1e-9)
    assert r.labels == trial.labels
    assert r.notes == ("stripped the prefix 'Subject:' from 7 labels", "converted mm to m")
    assert np.allclose(read_trial(csv).markers, 1e3 * trial.markers, atol=1e-6)
