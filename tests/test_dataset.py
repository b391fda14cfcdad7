"""A real dataset start to finish (issue 15): the metadata table, gaps, the compilation cache's folder, a batch
where every trial fails, and a batch resumed after it was killed."""

import contextlib
import csv
import dataclasses
import io
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jaxthrow.analysis import gaps
from jaxthrow.analysis.config import Config, load_config
from jaxthrow.cli import main
from jaxthrow.io import Gap, Trial, bundled_trials
from jaxthrow.rbd import _cache
from jaxthrow.throwing import metadata
from jaxthrow.throwing.mapping import load_mapping

OBP = """user,session,session_pitch,session_mass_kg,session_height_m,age_yrs,playing_level,pitch_speed_mph,filename_new,modelname_new
874,1562,1562_1,95.7096,1.8542,20.81,college,91.8,000874_001562_73_211_003_FF_918.c3d,000874_001562_model.c3d
2,3034,3034_1,93.8952,1.8542,20.05,college,80.9,000002_003034_73_207_002_FF_809,000002_003034_model.c3d
"""  # noqa: E501  (an OBP metadata table, verbatim)


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def test_metadata_table_matching(tmp_path):
    path = tmp_path / "metadata.csv"
    path.write_text(OBP)
    table = metadata.read_table(path)
    s = table.find("/data/000874_001562_73_211_003_FF_918.c3d")  # by file name
    assert (s.trial, s.body_mass_kg, s.height_m, s.handedness, s.release_time_s) == (
        "1562_1",
        95.7096,
        1.8542,
        None,
        None,
    )
    assert s.row["playing_level"] == "college"  # unknown columns kept as cells, not used
    assert table.find("000002_003034_73_207_002_FF_809.trc").trial == "3034_1"  # by stem
    with pytest.raises(ValueError) as e:
        table.lookup("/data/other_pitch.c3d")
    assert str(e.value) == (
        f"/data/other_pitch.c3d: no row in the metadata table {path} (column 'filename_new' has neither "
        "'other_pitch.c3d' nor 'other_pitch')"
    )
    trial = metadata.apply(
        Trial(Path("x/000874_001562_73_211_003_FF_918.c3d"), ("A",), np.zeros((2, 1, 3)), 360.0), s
    )
    assert trial.body_mass == 95.7096 and trial.height == 1.8542 and trial.metadata["trial"] == "1562_1"

    # another layout, by the config's column map; a relative table path is the config file's folder
    other = tmp_path / "subjects.csv"
    other.write_text("Trial,Mass,Hand,Release,Name,Notes\npitch_01,82,L,1.25,first,x\npitch_02,,right,,,\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[subject]\nmetadata = "subjects.csv"\n[metadata]\nfile = "Trial"\nbody_mass_kg = "Mass"\n'
        'handedness = "Hand"\nrelease_time_s = "Release"\ntrial = "Name"\n'
    )
    config = load_config(cfg)
    assert config.metadata == str(other)
    t = metadata.read_table(config.metadata, metadata.columns(config))
    a, b = t.find("pitch_01.c3d"), t.find("pitch_02.csv")
    assert (a.body_mass_kg, a.handedness, a.release_time_s, a.trial) == (82.0, "left", 1.25, "first")
    assert (b.body_mass_kg, b.handedness, b.trial) == (None, "right", None)

    mass, hand = {"file": "Trial", "body_mass_kg": "Mass"}, {"file": "Trial", "handedness": "Hand"}
    cases = [
        ("Trial,Mass\np1,abc\n", mass, f"{other}: line 2: Mass = 'abc', expected a positive number (kg)"),
        ("Trial,Mass\np1,-3\n", mass, f"{other}: line 2: Mass = '-3', expected a positive number (kg)"),
        ("Trial,Hand\np1,both\n", hand, f"{other}: line 2: Hand = 'both', expected right or left (R, L)"),
        (
            "File,Mass\np1,80\n",
            mass,
            (
                f"{other}: no column 'Trial' (the trial's file; set metadata.file to the "
                "column's name); columns: File, Mass"
            ),
        ),
        (
            "Trial,Weight\np1,80\n",
            mass,
            (
                f"{other}: no column 'Mass' (the trial's body mass kg; set "
                "metadata.body_mass_kg to the column's name); columns: Trial, Weight"
            ),
        ),
        ("Trial,Mass\np1,80\np1.c3d,81\n", mass, None),  # the name before the stem: no ambiguity
        (
            "Trial,Mass\np1.c3d,80\np1.c3d,81\n",
            mass,
            f"{other}: lines 2, 3 all name the trial p1.c3d; expected one row each",
        ),
    ]
    for i, (text, cols, message) in enumerate(cases):
        other.write_text(text)
        os.utime(other, ns=(i * 10**9, i * 10**9))  # a new version of the file: read again
        if message is None:
            assert metadata.read_table(other, cols).find("p1.c3d").body_mass_kg == 81.0
            continue
        with pytest.raises(ValueError) as e:
            metadata.read_table(other, cols).lookup("p1.c3d")
        assert str(e.value) == message


def test_bundled_rows_come_from_the_metadata_module():
    from jaxthrow.io import read_c3d

    trial = read_c3d(bundled_trials()[0])
    row = metadata.bundled().find(bundled_trials()[0])
    assert trial.body_mass == row.body_mass_kg and trial.height == row.height_m
    assert trial.metadata["trial"] == trial.metadata["session_pitch"] == row.trial


def _signal_trial(T=400, rate=360.0):
    t = np.arange(T) / rate
    x = np.stack(
        [0.3 * np.sin(2 * np.pi * 3.0 * t), 0.2 * np.cos(2 * np.pi * 5.0 * t) + 1.0, 0.05 * t**2], -1
    )
    X = np.stack([x, x + 0.1, x - 0.1], axis=1)  # markers A, B, C
    return Trial(Path("signal.c3d"), ("A", "B", "C"), X, rate), X


def test_gaps_are_filled_by_a_spline_against_a_known_signal():
    trial, truth = _signal_trial()
    X = np.array(truth)
    X[100:104, 0] = np.nan  # 4 frames (11 ms): filled
    X[200:230, 1] = np.nan  # 30 frames: too long
    X[:3, 2] = np.nan  # at the start of the file: nothing to fill from
    X[300:302, 2] = np.nan  # 2 frames: filled
    holed = dataclasses.replace(trial, markers=X)
    filled, done, left = gaps.fill_gaps(holed, ["A", "B", "C"], max_frames=10)
    assert done == (Gap("A", 100, 103), Gap("C", 300, 301))
    assert left == (Gap("B", 200, 229), Gap("C", 0, 2))
    err = np.abs(filled.markers[100:104, 0] - truth[100:104, 0]).max()
    k = np.arange(100, 104)
    linear = np.abs(np.interp(k, [99, 104], truth[[99, 104], 0, 0]) - truth[k, 0, 0]).max()
    assert err < 5e-5 and err < 0.02 * linear, (err, linear)  # m: 0.02 mm, against 2.6 mm by a straight line
    assert np.abs(filled.markers[300:302, 2] - truth[300:302, 2]).max() < 5e-6
    assert np.isnan(filled.markers[200:230, 1]).all() and np.isnan(filled.markers[:3, 2]).all()
    _, done, left_a = gaps.fill_gaps(holed, ["A"], max_frames=3)  # other markers are not looked at
    assert done == () and left_a == (Gap("A", 100, 103),)
    assert gaps.describe([Gap("A", 100, 103)], 360.0) == "A frames 100-103 (4, 11.1 ms)"

    # the long gaps: inside the window, refused; outside, the trial is cut around the window
    with pytest.raises(ValueError) as e:
        gaps.place_gaps(filled, left, (0.5, 0.7), 10)
    assert str(e.value) == (
        "signal.c3d: gap inside the analysis window (frames 172-260) longer than gaps.max_fill_s (10 frames) or "
        "at an end of the file: B frames 200-229 (30, 83.3 ms); fill them, or raise gaps.max_fill_s"
    )
    cut, first = gaps.place_gaps(
        dataclasses.replace(filled, metadata={"release_time_s": "0.9"}), left, (0.75, 1.0), 10
    )
    assert first == 230 and cut.n_frames == 400 - 230 and not np.isnan(cut.markers[:, :2]).any()
    assert float(cut.metadata["release_time_s"]) == pytest.approx(0.9 - 230 / 360.0)


def test_source_markers_of_a_mapping():
    mp = load_mapping("driveline")
    right = gaps.source_markers(mp, "right")
    assert (
        "RELB" in right
        and "RMELB" in right
        and "RWRA" in right
        and "LELB" not in right
        and "LWRA" not in right
    )
    assert set(right) | {"LWRA", "LELB"} <= set(gaps.source_markers(mp, None))  # auto: both sides


def test_cache_folder(tmp_path):
    assert _cache.cache_dir({"JAXTHROW_CACHE_DIR": "off"}) is None
    assert _cache.cache_dir({"JAXTHROW_CACHE_DIR": ""}) is None
    assert _cache.cache_dir({"JAXTHROW_CACHE_DIR": str(tmp_path)}) == tmp_path
    assert _cache.cache_dir({"XDG_CACHE_HOME": "/x/cache"}) == Path("/x/cache/jaxthrow/jax")
    assert _cache.cache_dir({}) == Path("~").expanduser() / ".cache" / "jaxthrow" / "jax"
    env = {k: v for k, v in os.environ.items() if k != "JAXTHROW_CACHE_DIR"}
    code = "import jax, jaxthrow; print(jax.config.jax_compilation_cache_dir)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**env, "XDG_CACHE_HOME": str(tmp_path)},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.strip() == str(tmp_path / "jaxthrow" / "jax") and (tmp_path / "jaxthrow" / "jax").is_dir()
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**env, "JAXTHROW_CACHE_DIR": "off"},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.strip() == "None"
    # conftest: the suite never writes the user's cache (it makes a fresh folder of its own, unless told one)
    assert Path(os.environ["JAXTHROW_CACHE_DIR"]).expanduser() != _cache.cache_dir(env)


def test_batch_where_every_trial_fails(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    for name in ("a.c3d", "b.c3d"):
        (folder / name).write_bytes(bundled_trials()[0].read_bytes()[:2000])
    rc, stdout, err = _run(["batch", folder, "--out", tmp_path / "out", "--no-figures"])
    assert rc == 1
    lines = err.splitlines()
    assert [s.split(":")[0] for s in lines] == ["FAILED a.c3d", "FAILED b.c3d", "2 failed"], err
    assert "not a readable C3D file" in lines[0] and lines[-1] == "2 failed: a.c3d, b.c3d"
    assert "Traceback" not in err and "concatenate" not in err
    assert stdout.splitlines()[-1].startswith("0 of 2 trials analysed")
    assert "a.c3d" in (tmp_path / "out" / "report.md").read_text()


def test_batch_metadata_without_a_row_fails_that_trial(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(bundled_trials()[0], folder / "unlisted.c3d")
    table = tmp_path / "metadata.csv"
    table.write_text(OBP)
    rc, _, err = _run(["batch", folder, "--out", tmp_path / "out", "--metadata", table, "--no-figures"])
    assert rc == 1
    assert (
        f"FAILED unlisted.c3d: {folder / 'unlisted.c3d'}: no row in the metadata table {table} (column "
        "'filename_new' has neither 'unlisted.c3d' nor 'unlisted')" in err.splitlines()
    )
    rc, _, err = _run(["batch", folder, "--out", tmp_path / "o2", "--metadata", tmp_path / "none.csv"])
    assert rc == 2 and err == f"jaxthrow: error: {tmp_path / 'none.csv'}: no such metadata table\n"


@pytest.mark.slow  # ~110 s: a batch started (and compiled) twice in subprocesses
def test_batch_resumes_after_a_kill(tmp_path):
    """SIGKILL a batch of the three bundled pitches (chunk 1: a step is two trials on two cores) once the first
    trial's results appear; the rerun skips those and does the rest."""
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    for p in bundled_trials():
        shutil.copy(p, folder)
    env = {**os.environ, "JAXTHROW_CACHE_DIR": str(tmp_path / "cache")}
    cmd = [
        sys.executable,
        "-m",
        "jaxthrow.cli",
        "batch",
        str(folder),
        "--out",
        str(out),
        "--no-figures",
        "--chunk",
        "1",
    ]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 600
    while not list((out / "trials").glob("*.c3d/results.nc")) and time.monotonic() < deadline:
        assert proc.poll() is None, "the batch ended before its first trial was written"
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = sorted(p.parent.name for p in (out / "trials").glob("*.c3d/results.nc"))
    assert 1 <= len(first) < 3
    # a kill between a trial's folder and the summary leaves the older summary
    if (out / "summary.csv").exists():
        with open(out / "summary.csv", newline="") as f:
            rows = list(csv.DictReader(f))  # complete rows, never a truncated file
        assert len(rows) <= len(first) and all(r["trial"] and r["shoulder_ir_moment_peak_Nm"] for r in rows)
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"{len(first)} of 3 trials were done before" in done.stdout
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["trial"] for r in rows) == sorted(
        metadata.bundled().find(p).trial for p in bundled_trials()
    )
    again = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "3 of 3 trials were done before" in again.stdout
    force = _run(["batch", folder, "--out", out, "--config", "driveline", "--no-figures"])
    assert force[0] == 2 and "holds results made with another configuration" in force[2]


def test_config_gap_and_metadata_keys():
    c = Config()
    assert c.max_fill_s == 0.03 and c.metadata is None and metadata.columns(c) == metadata.OBP_COLUMNS
    with pytest.raises(ValueError, match=r"gaps.max_fill_s = -1, expected >= 0 s"):
        Config(max_fill_s=-1)
    with pytest.raises(ValueError, match=r"metadata.file = '', expected a column name"):
        Config(metadata_file="")


def test_metadata_static_file_column(tmp_path):
    """``metadata.static_file`` (column ``static_file``): the subject's static trial, relative to the table's
    folder (an absolute path as written); absent or empty: none."""
    path = tmp_path / "meta.csv"
    path.write_text(
        "filename_new,session_mass_kg,static_file\n"
        "p1.c3d,80,static/s1.c3d\n"
        "p2.c3d,80,/data/s2.trc\n"
        "p3.c3d,80,\n"
    )
    table = metadata.read_table(path)
    assert table.find("p1.c3d").static_file == str(tmp_path / "static" / "s1.c3d")
    assert table.find("p2.c3d").static_file == "/data/s2.trc" and table.find("p3.c3d").static_file is None
    trial = Trial(Path("p1.c3d"), ("A",), np.zeros((2, 1, 3)), 360.0)
    assert metadata.apply(trial, table.find("p1.c3d")).metadata["static_file"] == str(
        tmp_path / "static/s1.c3d"
    )
    assert not metadata.apply(trial, table.find("p3.c3d")).metadata.get("static_file")  # the empty cell
    with pytest.raises(
        ValueError, match=r"no column 'static' \(the trial's static file; set metadata.static_file"
    ):
        metadata.read_table(path, {"static_file": "static"})  # a renamed column must exist
