"""The command line: the demo writes every promised file, analyze and batch on the bundled real pitches (one
corrupt file among them), a results folder regenerates its figures, and user mistakes are one line."""

import contextlib
import csv
import io
import shutil

import numpy as np
import pytest

from jaxthrow.analysis.results import SUMMARY_COLUMNS, load
from jaxthrow.cli import main
from jaxthrow.io import bundled_trials


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


FIGURES = ["decomposition.png", "joint_torques.png", "residuals.png"] + [
    f"dof_{d}.png" for d in ("trunk_FB", "trunk_LR", "shoulder_IE", "elbow_EF", "wrist_FE")
]


def _summary(folder):
    with open(folder / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow  # ~85 s: the whole demo (`make demo` runs it)
def test_demo_writes_every_file_and_the_folder_regenerates(tmp_path):
    out = tmp_path / "demo"
    rc, stdout, err = _run(["demo", "--out", out])
    assert rc == 0, err
    assert str(out) in stdout and "report.md" in stdout
    for name in ("results.nc", "summary.csv", "config.toml", "report.md"):
        assert (out / name).stat().st_size > 0, name
    figs = out / "figures" / "synthetic_fastball"
    for name in FIGURES:
        assert (figs / name).stat().st_size > 10_000, name
    report = (out / "report.md").read_text()
    assert "against the ground truth" in report and "![decomposition]" in report
    rows = _summary(out)
    assert len(rows) == 1 and set(SUMMARY_COLUMNS) <= set(rows[0])
    shutil.rmtree(figs)
    (out / "report.md").unlink()
    rc, stdout, err = _run(["report", out])
    assert rc == 0, err
    assert all((figs / name).is_file() for name in FIGURES) and (out / "report.md").is_file()


def test_analyze_and_batch_on_the_bundled_pitches(tmp_path):
    for i, path in enumerate(bundled_trials()):
        out = tmp_path / path.stem
        rc, stdout, err = _run(["analyze", path, "--out", out] + (["--no-figures"] if i else []))
        assert rc == 0, err
        row = _summary(out)[0]
        assert 20 < float(row["release_hand_speed_m_s"]) < 40 and float(row["marker_residual_mean_mm"]) < 20
        assert row["handedness"] == ("left" if path.name.startswith("001002") else "right")
    assert (tmp_path / bundled_trials()[0].stem / "figures").is_dir()

    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(bundled_trials()[1], folder)  # one good trial: the chunk of 1 compiled above
    (folder / "broken.c3d").write_bytes(bundled_trials()[0].read_bytes()[:2000])
    rc, stdout, err = _run(["batch", folder, "--out", tmp_path / "batch", "--no-figures"])
    assert rc == 1
    assert "FAILED broken.c3d" in err and "1 failed: broken.c3d" in err and "analyze  [" in err
    assert "1 of 2 trials analysed" in stdout
    rows = _summary(tmp_path / "batch")
    assert len(rows) == 1
    assert "broken.c3d" in (tmp_path / "batch" / "report.md").read_text()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["analyze", "/nonexistent.c3d"], "/nonexistent.c3d: no such file"),
        (["analyze", "notes.txt"], "unknown file type '.txt'"),
        (["analyze", bundled_trials()[0], "--config", "/nonexistent.toml"], "no such configuration file"),
        (["analyze", bundled_trials()[0], "--mapping", "vicon"], "no bundled mapping 'vicon'"),
        (["batch", "/nonexistent", "--out", "x"], "/nonexistent: no such folder"),
        (["batch", "."], "the following arguments are required: --out"),
        (["report", "/nonexistent"], "no results.nc"),
        (["analyze", bundled_trials()[0], "--body-mass", "0"], "expected a positive mass"),
        (["analyze", bundled_trials()[0], "--hand", "both"], "argument --hand: invalid choice"),
        (
            ["analyze", bundled_trials()[0], "--static", "/nonexistent.csv"],
            "--static /nonexistent.csv: no such file",
        ),
        (["batch", ".", "--out", "x", "--static", "s.txt"], "--static s.txt: unknown file type '.txt'"),
        (["nonsense"], "invalid choice: 'nonsense'"),
        (["preview"], "invalid choice: 'preview'"),  # retired (issue 17): `analyze` runs the whole pipeline
    ],
)
def test_user_errors_are_one_line(argv, message, tmp_path):
    rc, out, err = _run(argv)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("jaxthrow: error: ") and message in err, err


def test_unreadable_or_unknown_trial_is_one_line(tmp_path):
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(bundled_trials()[0].read_bytes()[:1000])
    rc, out, err = _run(["analyze", cut])
    assert rc == 2 and out == "" and err.count("\n") == 1 and "cut.c3d: not a readable C3D file" in err, err
    rc, out, err = _run(["analyze", bundled_trials()[0], "--static", cut])
    assert rc == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith(f"jaxthrow: error: --static {cut}: not a readable C3D file ("), err
    unknown = shutil.copy(bundled_trials()[0], tmp_path / "someone.c3d")  # not in the bundled metadata
    rc, out, err = _run(["analyze", unknown, "--out", tmp_path / "o"])
    assert rc == 2 and err.count("\n") == 1 and "someone.c3d: body mass unknown" in err, err


def test_bad_config_key_is_one_line(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[filter]\ncutof_hz = 20\n")
    rc, out, err = _run(["analyze", bundled_trials()[0], "--config", cfg, "--out", tmp_path / "o"])
    assert rc == 2 and "unknown key filter.cutof_hz" in err and err.count("\n") == 1


def test_analyze_and_batch_with_a_static_trial(tmp_path):
    """``--static``: the subject calibrated from a static trial (here the first frame of a bundled pitch, held for
    as many frames with 0.5 mm noise: the pitch's compiled programs serve), named in the report; in a batch, one
    static trial for the folder, left out of the trials when it is in it, or each trial's from the metadata table's
    ``static_file`` column."""
    from jaxthrow.io import read_c3d

    path = bundled_trials()[1]  # analysed above (one trial a chunk)
    trial = read_c3d(path)  # as many frames as the pitch (no gap cuts it): its filter's program serves
    assert not np.isnan(trial.markers[0]).any()
    rng = np.random.default_rng(0)
    x = trial.markers[0] + rng.normal(0.0, 5e-4, trial.markers.shape)
    folder = tmp_path / "in"
    folder.mkdir()
    static = folder / "static.csv"  # the Driveline mapping's units: m
    head = ["time"] + [f"{m}_{a}" for m in trial.labels for a in "xyz"]
    rows = np.column_stack([trial.time, x.reshape(trial.n_frames, -1)])
    static.write_text(",".join(head) + "\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    rc, stdout, err = _run(["analyze", path, "--static", static, "--out", tmp_path / "a", "--no-figures"])
    assert rc == 0, err
    assert f"(static trial {static})" in stdout
    report = (tmp_path / "a" / "report.md").read_text()
    assert f"Subject model (calibrated from static trial {static} in " in report
    assert load(tmp_path / "a")[0].attrs["static_file"] == str(static)
    row = _summary(tmp_path / "a")[0]
    assert 20 < float(row["release_hand_speed_m_s"]) < 40

    shutil.copy(path, folder)
    rc, stdout, err = _run(["batch", folder, "--static", static, "--out", tmp_path / "b", "--no-figures"])
    assert rc == 0, err
    assert "1 of 1 trials analysed" in stdout
    assert load(tmp_path / "b")[0].attrs["static_file"] == str(static)
    table = tmp_path / "meta.csv"  # the metadata.static_file column: relative to the table's folder
    table.write_text(f"filename_new,static_file\n{path.name},in/static.csv\n")
    rc, stdout, err = _run(["batch", folder, "--metadata", table, "--out", tmp_path / "m", "--no-figures"])
    assert rc == 0 and "1 of 1 trials analysed" in stdout, err
    assert load(tmp_path / "m")[0].attrs["static_file"] == str((tmp_path / "in" / "static.csv").resolve())
    rc, stdout, err = _run(["batch", folder, "--out", tmp_path / "b", "--no-figures"])  # without it: refused
    assert rc == 2 and err == (
        f"jaxthrow: error: {tmp_path / 'b'}: holds results of subjects calibrated from the static trial {static}; "
        f"rerun with --static {static}, give --force to redo every trial, or choose another --out\n"
    ), err
