"""TRC and CSV marker files (jaxthrow.io.read_trc, read_csv_markers), written here from a bundled pitch."""

import numpy as np
import pytest

from jaxthrow.io import Gap, bundled_trials, read_c3d, read_csv_markers, read_trc
from jaxthrow.throwing.mapping import map_markers

N = 120  # frames written


@pytest.fixture(scope="module")
def ref():
    return read_c3d(bundled_trials()[0])


def _write_trc(path, trial, units="mm", scale=1e3, n=N, num_frames=None, time=None, cell=None):
    """``trial``'s first ``n`` frames as a TRC; ``cell = (frame, column, text)`` replaces one coordinate."""
    m = len(trial.labels)
    t = np.arange(n) / trial.rate if time is None else time
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{trial.rate:g}\t{trial.rate:g}\t{num_frames or n}\t{m}\t{units}\t{trial.rate:g}\t1\t{n}",
        "Frame#\tTime\t" + "\t".join(f"{s}\t\t" for s in trial.labels),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, m + 1)),
        "",
    ]
    for k in range(n):
        cells = [f"{v:.17g}" for v in trial.markers[k].ravel() * scale]
        if cell is not None and cell[0] == k:
            cells[cell[1]] = cell[2]
        lines.append(f"{k + 1}\t{t[k]:.17g}\t" + "\t".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_csv(path, trial, n=N, suffix="_{}", scale=1.0, cell=None):
    head = ["time"] + [f"{s}{suffix.format(a)}" for s in trial.labels for a in "xyz"]
    rows = [",".join(head)]
    for k in range(n):
        cells = [f"{v:.17g}" for v in trial.markers[k].ravel() * scale]
        if cell is not None and cell[0] == k:
            cells[cell[1]] = cell[2]
        rows.append(",".join([f"{k / trial.rate:.17g}"] + cells))
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("units, scale", [("mm", 1e3), ("m", 1.0), ("cm", 1e2)])
def test_trc_round_trip(ref, tmp_path, units, scale):
    t = read_trc(_write_trc(tmp_path / f"pitch_{units}.trc", ref, units, scale))
    assert t.labels == ref.labels and t.rate == ref.rate and t.units == units and t.n_frames == N
    np.testing.assert_allclose(t.markers, ref.markers[:N], rtol=0, atol=1e-9)
    assert t.gaps() == () and (("converted " + units + " to m" in t.notes) == (units != "m"))


def test_trc_units_argument_and_unknown_unit(ref, tmp_path):
    path = _write_trc(tmp_path / "furlong.trc", ref, "furlong", 1e3)
    with pytest.raises(
        ValueError, match=r"furlong.trc: the header's Units \(line 3\) is 'furlong', expected one of m"
    ):
        read_trc(path)
    t = read_trc(path, units="mm")
    np.testing.assert_allclose(t.markers, ref.markers[:N], rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match=r"furlong.trc: units is 'yd'"):
        read_trc(path, units="yd")


@pytest.mark.parametrize("suffix", ["_{}", ".{}"])
def test_csv_round_trip(ref, tmp_path, suffix):
    t = read_csv_markers(_write_csv(tmp_path / "pitch.csv", ref, suffix=suffix))
    assert t.labels == ref.labels and t.rate == pytest.approx(ref.rate, rel=1e-9) and t.units == "m"
    np.testing.assert_allclose(t.markers, ref.markers[:N], rtol=0, atol=1e-9)
    mm = read_csv_markers(_write_csv(tmp_path / "mm.csv", ref, suffix=suffix.upper(), scale=1e3), 360.0, "mm")
    assert mm.rate == 360.0 and mm.units == "mm" and mm.notes == ("converted mm to m",)
    np.testing.assert_allclose(mm.markers, ref.markers[:N], rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match=r"mm.csv: time step .* expected 1/300 Hz"):
        read_csv_markers(tmp_path / "mm.csv", rate=300.0)
    # a mapped CSV trial gives the same virtual markers as the C3D
    full = read_csv_markers(_write_csv(tmp_path / "full.csv", ref, n=ref.n_frames))
    for k, x in map_markers(full).markers.items():
        np.testing.assert_allclose(x, map_markers(ref).markers[k], rtol=0, atol=1e-9)


def test_gap_cells_become_nan_and_are_reported(ref, tmp_path):
    j = 3 * ref.labels.index("RWRA") + 1  # RWRA y
    for path in (
        _write_trc(tmp_path / "gap.trc", ref, cell=(7, j, "")),
        _write_csv(tmp_path / "gap.csv", ref, cell=(7, j, "n/a")),
    ):
        t = read_trc(path) if path.suffix == ".trc" else read_csv_markers(path)
        assert t.gaps() == (Gap("RWRA", 7, 7),)
        assert np.isnan(t.marker("RWRA")[7]).all() and np.isfinite(np.delete(t.markers, 7, axis=0)).all()
        assert any("1 missing, non-numeric" in s for s in t.notes)
        with pytest.raises(ValueError, match=rf"{path.name}: marker 'RWRA' has gaps in frames 7-7"):
            map_markers(t)


def test_time_must_increase(ref, tmp_path):
    time = np.arange(N) / ref.rate
    time[40] = time[39]
    with pytest.raises(ValueError, match=r"stuck.trc: time does not increase at frame 40 \(line 47\)"):
        read_trc(_write_trc(tmp_path / "stuck.trc", ref, time=time))
    time = np.arange(N) / ref.rate
    time[50:] += 1.0 / ref.rate  # a dropped frame
    with pytest.raises(
        ValueError, match=r"dropped.trc: time step .* before frame 50 \(line 57\), expected 1/360 Hz"
    ):
        read_trc(_write_trc(tmp_path / "dropped.trc", ref, time=time))
    path = _write_csv(tmp_path / "back.csv", ref)
    lines = path.read_text().splitlines()
    lines[11] = "0" + lines[11][lines[11].index(",") :]  # frame 10 at t = 0
    path.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"back.csv: time does not increase at frame 10 \(line 12\)"):
        read_csv_markers(path)


def test_truncated_and_ragged_files(ref, tmp_path):
    path = _write_trc(tmp_path / "cut.trc", ref)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # cut mid-row
    with pytest.raises(ValueError, match=r"cut.trc: line \d+ has \d+ values, expected 137 .*truncated file"):
        read_trc(path)
    path.write_text("\n".join(text.splitlines()[:50]) + "\n")  # cut between rows
    with pytest.raises(
        ValueError, match=r"cut.trc: 44 data rows \(last at line 50\), expected NumFrames = 120"
    ):
        read_trc(path)
    csv = _write_csv(tmp_path / "ragged.csv", ref)
    lines = csv.read_text().splitlines()
    lines[5] += ",1.0"
    csv.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"ragged.csv: line 6 has 137 values, expected 136"):
        read_csv_markers(csv)
    with pytest.raises(ValueError, match=r"nothere.trc: no such file"):
        read_trc(tmp_path / "nothere.trc")


def test_csv_bad_columns(ref, tmp_path):
    path = tmp_path / "cols.csv"
    path.write_text("t,A_x,A_y,A_z\n0,1,2,3\n")
    with pytest.raises(ValueError, match=r"cols.csv: no 'time' column"):
        read_csv_markers(path)
    path.write_text("time,A_x,A_y,B\n0,1,2,3\n")
    with pytest.raises(ValueError, match=r"cols.csv: column 4 'B' \(line 1\), expected <marker>_x"):
        read_csv_markers(path)
    path.write_text("time,A_x,A_y\n0,1,2\n")
    with pytest.raises(
        ValueError, match=r"cols.csv: marker 'A' has columns for \['x', 'y'\], expected x, y and z"
    ):
        read_csv_markers(path)
