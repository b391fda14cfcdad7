"""C3D reading (jaxthrow.io) and the Driveline -> virtual-marker mapping (jaxthrow.mapping)."""

import dataclasses
import re

import ezc3d
import numpy as np
import pytest

from jaxthrow.io import Gap, bundled_trials, read_c3d
from jaxthrow.throwing.mapping import map_markers, throwing_side
from jaxthrow.throwing.models import HIRASHIMA_MARKERS, hirashima2008_from_markers

NEEDED = (
    "C7",
    "CLAV",
    "STRN",
    "T10",
    "RSHO",
    "LSHO",
    "RELB",
    "RMELB",
    "RWRA",
    "RWRB",
    "RFIN",
    "LELB",
    "LMELB",
    "LWRA",
    "LWRB",
    "LFIN",
)
LEFT_HANDED = "001002_003132_72_216_001_FF_924.c3d"


@pytest.fixture(scope="module")
def trials():
    return {p.name: read_c3d(p) for p in bundled_trials()}


def _mirrored(trial):
    """The trial reflected in the lab's x-z plane, with L and R marker labels swapped."""
    swap = {"R": "L", "L": "R"}
    labels = tuple(swap[s[0]] + s[1:] if s[0] in swap and s[1:] else s for s in trial.labels)
    x = trial.markers.copy()
    x[..., 1] *= -1.0
    return dataclasses.replace(trial, labels=labels, markers=x)


def _rewrite(src, dst, units="mm", scale=1e3, prefix="Skeleton_001_", zero=None):
    """A copy of ``src``: labels prefixed, coordinates in ``units``, ``zero = (label, frames)`` set to 0."""
    c = ezc3d.c3d(str(src))
    point = c["parameters"]["POINT"]
    labels = list(point["LABELS"]["value"])
    point["LABELS"]["value"] = [prefix + s for s in labels]
    point["UNITS"]["value"] = [units]
    pts = c["data"]["points"]
    pts[:3] *= scale
    if zero is not None:
        pts[:3, labels.index(zero[0]), zero[1]] = 0.0
    c["data"]["points"] = pts
    c.write(str(dst))
    return dst


def test_bundled_trials_load(trials):
    assert sorted(trials) == sorted(p.name for p in bundled_trials()) and len(trials) == 3
    masses = {
        "000002_003034_73_207_002_FF_809.c3d": 93.8952,
        "000874_001562_73_211_003_FF_918.c3d": 95.7096,
        LEFT_HANDED: 97.9776,
    }
    for name, t in trials.items():
        assert t.rate == 360.0 and t.units == "m" and t.notes == ()
        assert t.markers.shape == (t.n_frames, len(t.labels), 3) and t.n_frames > 500
        assert not any(re.search(r":|Skeleton", s) for s in t.labels)
        assert set(NEEDED) <= set(t.labels)
        assert t.gaps() == () and np.isfinite(t.markers).all()
        width = np.linalg.norm(t.marker("RSHO") - t.marker("LSHO"), axis=1)
        assert 0.25 < np.median(width) < 0.5  # metres, not mm
        assert t.body_mass == pytest.approx(masses[name]) and 1.7 < t.height < 2.0
        assert t.time[-1] == pytest.approx((t.n_frames - 1) / 360.0)


def test_missing_marker_names_file_and_close_matches(trials):
    t = trials[LEFT_HANDED]
    with pytest.raises(ValueError, match=rf"{LEFT_HANDED}: no marker 'RSHOO' \(close matches: RSHO"):
        t.marker("RSHOO")


def test_prefixes_units_and_gaps(tmp_path):
    src = bundled_trials()[0]
    ref = read_c3d(src)
    t = read_c3d(_rewrite(src, tmp_path / "prefixed.c3d", zero=("RWRA", slice(10, 20))))
    assert t.labels == ref.labels and t.units == "mm"
    assert "converted mm to m" in t.notes and any("(0, 0, 0) treated as gaps" in n for n in t.notes)
    assert t.gaps() == (Gap("RWRA", 10, 19),)
    assert np.isnan(t.marker("RWRA")[10:20]).all()
    np.testing.assert_allclose(t.marker("RFIN"), ref.marker("RFIN"), atol=1e-6)
    with pytest.raises(ValueError, match=r"prefixed.c3d: marker 'RWRA' has gaps in frames 10-19"):
        map_markers(t)


def test_unknown_unit(tmp_path):
    bad = _rewrite(bundled_trials()[0], tmp_path / "furlongs.c3d", units="furlong", scale=1.0)
    with pytest.raises(
        ValueError, match=r"furlongs.c3d: POINT:UNITS is 'furlong', expected one of m, cm, mm"
    ):
        read_c3d(bad)


def test_truncated_and_missing_files(tmp_path):
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(bundled_trials()[0].read_bytes()[:1000])
    with pytest.raises(ValueError, match=r"cut.c3d: not a readable C3D file"):
        read_c3d(cut)
    text = tmp_path / "notes.c3d"
    text.write_text("not a c3d file")
    with pytest.raises(ValueError, match=r"notes.c3d: not a readable C3D file"):
        read_c3d(text)
    with pytest.raises(ValueError, match=r"nothere.c3d: no such file"):
        read_c3d(tmp_path / "nothere.c3d")


def test_mapping_gives_plausible_segments_and_handedness(trials):
    for name, t in trials.items():
        vm = map_markers(t)
        assert vm.handedness == ("left" if name == LEFT_HANDED else "right") == throwing_side(t)
        assert set(vm.markers) == set(HIRASHIMA_MARKERS)
        x = vm.markers
        wc = 0.5 * (x["WR-R"] + x["WR-U"])
        med = lambda a, b: np.median(np.linalg.norm(a - b, axis=1))
        assert 0.25 < med(x["SHO"], x["ELB"]) < 0.36
        assert 0.22 < med(x["ELB"], wc) < 0.32
        assert 0.05 < med(wc, x["MP"]) < 0.12
        # a right-hander now: at the peak hand speed (trunk facing +x) the throwing shoulder is at -y of T-UP
        k = np.argmax(np.linalg.norm(np.gradient(x["MP"], axis=0), axis=1))
        assert x["SHO"][k, 1] - x["T-UP"][k, 1] < -0.1
        model = hirashima2008_from_markers(x, t.body_mass)
        assert model.nq == 13


def test_mirrored_right_hander_maps_to_the_same_markers(trials):
    t = trials["000874_001562_73_211_003_FF_918.c3d"]
    right = map_markers(t)
    m = _mirrored(t)
    for hand in (None, "left"):
        left = map_markers(m, hand)
        assert left.handedness == "left"
        for name in HIRASHIMA_MARKERS:
            np.testing.assert_allclose(left.markers[name], right.markers[name], rtol=0, atol=1e-12)


def test_mapping_refuses_bad_input(trials):
    t = trials["000002_003034_73_207_002_FF_809.c3d"]
    with pytest.raises(ValueError, match=r"handedness 'both'"):
        map_markers(t, "both")
    turned = dataclasses.replace(t, markers=t.markers * np.array([-1.0, -1.0, 1.0]))  # 180 deg about z
    with pytest.raises(ValueError, match=r"809.c3d: at its peak speed .* expected \+x toward the target"):
        map_markers(turned)
    no_fin = dataclasses.replace(t, labels=tuple("XFIN" if s == "RFIN" else s for s in t.labels))
    with pytest.raises(ValueError, match=r"no marker 'RFIN' \(close matches: .*LFIN"):
        map_markers(no_fin, "right")
