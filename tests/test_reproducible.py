"""A results folder reproduces itself: the mapping copied beside config.toml, which names it relatively, so that
`jaxthrow analyze FILE --config OUT/config.toml` from any directory gives the same summary.csv; its report and
the command's summary line say how the file was read; `jaxthrow report` keeps the title; results.nc keeps every
variable's units and long name."""

import contextlib
import io
import os

import numpy as np
import pytest
import xarray as xr

import jaxthrow as jt
from jaxthrow import report, synthetic
from jaxthrow.cli import main
from jaxthrow.throwing.mapping import mappings_dir


def _run(argv, cwd):
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main([str(a) for a in argv])
    finally:
        os.chdir(here)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A CSV in mm with prefixed labels, a mapping of its own (units mm), a config of its own; analysed from
    its folder with relative paths."""
    work = tmp_path_factory.mktemp("lab")
    trial = synthetic.sample_markers(synthetic.synthetic_pitch(), rate=200.0, noise_mm=0.0)
    head = ["time"] + [f"Subject:{m}_{a}" for m in trial.labels for a in "xyz"]
    rows = np.column_stack([trial.time, 1e3 * trial.markers.reshape(trial.n_frames, -1)])
    (work / "pitch.csv").write_text(
        ",".join(head) + "\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n"
    )
    mapping = (mappings_dir() / "virtual.toml").read_text().replace('units = "m"', 'units = "mm"')
    (work / "lab.toml").write_text(mapping)
    (work / "analysis.toml").write_text(
        '[markers]\nmapping = "lab.toml"\nhandedness = "right"\n[subject]\nbody_mass_kg = 88.0\n'
        "[filter]\ncutoff_hz = 20.0\n"
    )
    rc, out, err = _run(
        ["analyze", "pitch.csv", "--config", "analysis.toml", "--out", "out", "--no-figures"], work
    )
    assert rc == 0, err
    return work, out


def test_the_folder_holds_its_mapping_and_refers_to_it_relatively(folder):
    work, _ = folder
    out = work / "out"
    assert (out / "mapping.toml").read_text() == (work / "lab.toml").read_text()
    assert 'mapping = "mapping.toml"' in (out / "config.toml").read_text()
    assert jt.load_results(out).config.mapping == str((out / "mapping.toml").resolve())


def test_the_config_reproduces_the_summary_from_any_directory(folder, tmp_path):
    work, _ = folder
    rc, _, err = _run(
        [
            "analyze",
            work / "pitch.csv",
            "--config",
            work / "out" / "config.toml",
            "--out",
            "again",
            "--no-figures",
        ],
        tmp_path,
    )
    assert rc == 0, err
    first = (work / "out" / "summary.csv").read_text().splitlines()
    again = (tmp_path / "again" / "summary.csv").read_text().splitlines()
    assert first[0] == again[0]
    # the same numbers; only the source file's name differs, as it was typed (relative, then absolute)
    assert first[1].replace("pitch.csv", str(work / "pitch.csv"), 1) == again[1]


READ_AS = [
    "stripped the prefix 'Subject:' from 7 labels",
    "converted mm to m",
    "right-handed, given (markers.handedness or --hand)",
]


def test_the_report_and_the_summary_line_say_how_the_file_was_read(folder):
    work, stdout = folder
    assert f"read as: {'; '.join(READ_AS)}\n" in stdout
    report = (work / "out" / "report.md").read_text()
    assert "Read as:\n\n" + "".join(f"- {n}\n" for n in READ_AS) in report


def test_report_keeps_the_title(folder):
    work, _ = folder
    out = work / "out"
    (out / "report.md").unlink()
    rc, _, err = _run(["report", out], work)
    assert rc == 0, err
    assert (out / "report.md").read_text().startswith("# jaxthrow analysis of pitch.csv\n")


def test_every_variable_keeps_its_units_and_long_name(folder):
    work, _ = folder
    out = work / "out"
    with xr.open_dataset(out / "results.nc", engine="scipy") as f:
        for k, v in f.variables.items():
            assert v.attrs.get("units") and v.attrs.get("long_name"), k
        assert f.qd.attrs["units"] == "rad/s (revolute DOFs); m/s (prismatic DOFs; dof_type says which)"
        assert [str(x) for x in f.dof_type.values[:4]] == ["prismatic"] * 3 + ["revolute"]
        assert f.elbow_varus_moment.attrs["units"] == "N m" and f.time.attrs["units"] == "s"
    ds = jt.load_results(out)[0]
    for k in ds.variables:
        assert ds[k].attrs.get("units") and ds[k].attrs.get("long_name"), k
    assert ds.hand_speed.attrs["units"] == "m/s"
    assert jt.results.read_as(ds) == READ_AS


def test_the_report_ranks_contributions_and_gives_the_net(folder):
    work, _ = folder
    text = (work / "out" / "report.md").read_text()
    assert "| DOF | sign | largest contributions | net | velocity change |" in text
    assert "| elbow_EF | + flexion, − extension | " in text
    ds = jt.load_results(work / "out")[0]
    top, net, change = report.contributions(ds, "elbow_EF")
    assert [abs(v) for _, v in top] == sorted((abs(v) for _, v in top), reverse=True)
    assert net == pytest.approx(change, rel=1e-6, abs=1e-6)
