"""The declarative marker mapping (jaxthrow/data/mappings/*.toml) and its validation."""

import dataclasses

import numpy as np
import pytest

from jaxthrow.io import bundled_trials, read_c3d
from jaxthrow.throwing.mapping import load_mapping, map_markers, mappings_dir
from jaxthrow.throwing.models import HIRASHIMA_MARKERS

LEFT_HANDED = "001002_003132_72_216_001_FF_924.c3d"


@pytest.fixture(scope="module")
def trials():
    return {p.name: read_c3d(p) for p in bundled_trials()}


def _reference(trial, side):
    """The Driveline rules written out directly (the Python rules this file replaced)."""
    m = trial.marker
    low, up = 0.5 * (m("STRN") + m("T10")), 0.5 * (m("CLAV") + m("C7"))
    axis = up - low
    width = np.linalg.norm(m("RSHO") - m("LSHO"), axis=1)
    x = {
        "T-LOW": low,
        "T-UP": up,
        "SHO": m(f"{side}SHO") - (0.17 * width / np.linalg.norm(axis, axis=1))[:, None] * axis,
        "ELB": 0.5 * (m(f"{side}ELB") + m(f"{side}MELB")),
        "WR-R": m(f"{side}WRA"),
        "WR-U": m(f"{side}WRB"),
        "MP": m(f"{side}FIN"),
    }
    return {k: v * np.array([1.0, -1.0 if side == "L" else 1.0, 1.0]) for k, v in x.items()}


def test_driveline_toml_reproduces_the_rules(trials):
    mp = load_mapping("driveline")
    assert mp.path == mappings_dir() / "driveline.toml" and tuple(mp.rules) == HIRASHIMA_MARKERS
    assert mp.target == "+x" and mp.units == "m" and np.array_equal(mp.rotation, np.eye(3))
    for name, t in trials.items():
        side = "L" if name == LEFT_HANDED else "R"
        vm = map_markers(t, mapping=mp)
        assert vm.handedness == ("left" if side == "L" else "right")
        assert tuple(vm.markers) == HIRASHIMA_MARKERS
        ref = _reference(t, side)
        for k in HIRASHIMA_MARKERS:
            np.testing.assert_allclose(vm.markers[k], ref[k], rtol=0, atol=1e-15, err_msg=f"{name} {k}")


def test_rotated_lab_frame(trials, tmp_path):
    """A lab with +y toward the target: rotating the markers there and mapping with target = "+y" gives
    the same virtual markers."""
    t = trials["000002_003034_73_207_002_FF_809.c3d"]
    text = (mappings_dir() / "driveline.toml").read_text().replace('target = "+x"', 'target = "+y"')
    (tmp_path / "turned.toml").write_text(text)
    x = t.markers.copy()
    turned = dataclasses.replace(t, markers=np.stack([-x[..., 1], x[..., 0], x[..., 2]], axis=-1))
    a, b = map_markers(t), map_markers(turned, mapping=tmp_path / "turned.toml")
    for k in HIRASHIMA_MARKERS:
        np.testing.assert_allclose(b.markers[k], a.markers[k], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            'rule = "mid", markers = ["{S}ELB"',
            'rule = "middle", markers = ["{S}ELB"',
            r"markers.ELB.rule is 'middle', expected one of marker, mid, joint_centre",
        ),
        ("fraction = 0.17", "fraction = 1.7", r"markers.SHO.fraction is 1.7, expected a number in \[0, 1\]"),
        ("fraction = 0.17", 'fraction = "0.17"', r"markers.SHO.fraction is '0.17', expected a float"),
        (", fraction = 0.17", "", r"missing key markers.SHO.fraction"),
        ("MP = {", "MCP = {", r"unknown virtual marker markers.MCP"),
        ('target = "+x"', 'target = "+w"', r"meta.target is '\+w', expected one of"),
        ('"{S}FIN"', '"{Side}FIN"', r"markers.MP.marker name '\{Side\}FIN' has a bad placeholder"),
        ('axis = ["T-LOW", "T-UP"]', 'axis = ["T-LOW", "SHO"]', r"markers.SHO.axis is \['T-LOW', 'SHO'\]"),
        ("\n[handedness]", "\n[hand]", r"unknown section \[hand\], expected meta, handedness, markers"),
        ("\n[handedness]", "\n#", r"missing section \[handedness\]"),
        ('lab = "Driveline"', 'lab = "Driveline', r"not valid TOML"),
    ],
)
def test_malformed_mapping_names_file_and_key(tmp_path, old, new, message):
    text = (mappings_dir() / "driveline.toml").read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(ValueError, match=rf"bad.toml: {message}"):
        load_mapping(bad)


def test_unknown_mapping_name_and_file(tmp_path):
    with pytest.raises(ValueError, match=r"no bundled mapping 'vicon' \(bundled: driveline, virtual\)"):
        load_mapping("vicon")
    with pytest.raises(ValueError, match=r"nothere.toml: no such file"):
        load_mapping(tmp_path / "nothere.toml")
