"""Body-segment parameter tables: the shipped data against the published numbers, scaling against hand
computations, endpoint definitions, user CSV files, validation, and gradients."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxthrow import bsip

# de Leva (1996) Table 4 mass in % of body mass (also BMClab/BMC BSP_ZdeLeva.txt and Gurchiek's deleva.m).
_SEGMENTS = ("head", "trunk", "upper_arm", "forearm", "hand", "thigh", "shank", "foot")
DELEVA_MASS_PCT = {
    "male": dict(zip(_SEGMENTS, (6.94, 43.46, 2.71, 1.62, 0.61, 14.16, 4.33, 1.37))),
    "female": dict(zip(_SEGMENTS, (6.68, 42.57, 2.55, 1.38, 0.56, 14.78, 4.81, 1.29))),
}
BILATERAL = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")


@pytest.fixture(scope="module")
def de_leva():
    return bsip.load_table("de_leva")


@pytest.fixture(scope="module")
def ae():
    return bsip.load_table("ae1992")


def _mass_fraction(table, segment, sex):
    """The segment's mass fraction, checked to be the same for every endpoint definition it has."""
    fractions = {r.mass_fraction for r in table.rows if r.segment == segment and r.sex == sex}
    assert len(fractions) == 1, (segment, sex, fractions)
    return fractions.pop()


@pytest.mark.parametrize("sex", bsip.SEXES)
def test_de_leva_whole_body_mass_is_100_percent(de_leva, sex):
    for seg, pct in DELEVA_MASS_PCT[sex].items():
        assert _mass_fraction(de_leva, seg, sex) == pytest.approx(pct / 100, abs=1e-12), seg
    total = sum((2 if s in BILATERAL else 1) * _mass_fraction(de_leva, s, sex) for s in DELEVA_MASS_PCT[sex])
    assert total == pytest.approx(1.0, abs=0.005)


@pytest.mark.parametrize("sex", bsip.SEXES)
def test_de_leva_trunk_parts_sum_to_trunk(de_leva, sex):
    parts = sum(_mass_fraction(de_leva, s, sex) for s in ("upper_trunk", "middle_trunk", "lower_trunk"))
    assert parts == pytest.approx(_mass_fraction(de_leva, "trunk", sex), abs=1e-12)


def test_de_leva_has_both_endpoint_definitions(de_leva):
    for sex in bsip.SEXES:
        for seg, ends in [
            ("hand", ("WJC", "MET3")),
            ("hand", ("WJC", "DAC3")),
            ("trunk", ("CERV", "MIDH")),
            ("trunk", ("SUPR", "MIDH")),
            ("upper_trunk", ("CERV", "XYPH")),
        ]:
            row = bsip.find_row(de_leva, seg, sex, ends)
            assert all(not math.isnan(r) for r in row.radii), (seg, sex, ends)


@pytest.mark.parametrize("sex", bsip.SEXES)
def test_ae1992_upper_plus_lower_trunk_is_whole_trunk(ae, sex):
    parts = _mass_fraction(ae, "upper_trunk", sex) + _mass_fraction(ae, "lower_trunk", sex)
    assert parts == pytest.approx(_mass_fraction(ae, "trunk", sex), abs=1e-12)


# Typical sizes (body mass kg; lengths m) of the athletes Ae et al. measured.
AE_SIZES = {
    "male": (65.0, {"trunk": 0.52, "upper_arm": 0.29, "forearm": 0.24, "hand": 0.075}),
    "female": (55.0, {"trunk": 0.50, "upper_arm": 0.27, "forearm": 0.22, "hand": 0.065}),
}
AE_ENDS = {
    "trunk": ("SUPR", "MIDT"),
    "upper_arm": ("ACRO", "EJC"),
    "forearm": ("EJC", "WJC"),
    "hand": ("WJC", "MET3"),
}
DELEVA_ENDS = {
    "trunk": ("SUPR", "MIDH"),
    "upper_arm": ("SJC", "EJC"),
    "forearm": ("EJC", "WJC"),
    "hand": ("WJC", "MET3"),
}


@pytest.mark.parametrize("sex", bsip.SEXES)
def test_ae1992_mass_regressions_agree_with_mass_fractions(ae, sex):
    """At typical sizes, a0 + a1 L + a2 W is the tabulated fraction of W to within 10 % (catches typos)."""
    W, lengths = AE_SIZES[sex]
    for seg, L in lengths.items():
        row = bsip.find_row(ae, seg, sex, AE_ENDS[seg])
        a0, a1, a2 = row.mass_regression
        assert a0 + a1 * L + a2 * W == pytest.approx(row.mass_fraction * W, rel=0.10), seg


def test_ae1992_transverse_radii_close_to_de_leva(ae, de_leva):
    W, lengths = AE_SIZES["male"]
    for seg, L in lengths.items():
        p = bsip.scale_segment(ae, seg, "male", W, L, AE_ENDS[seg])
        k = np.sqrt(np.asarray(p.inertia) / float(p.mass)) / L
        r = bsip.find_row(de_leva, seg, "male", DELEVA_ENDS[seg]).radii
        assert np.mean(k[:2]) == pytest.approx(np.mean(r[:2]), rel=0.10), seg


# Hand computations with the published numbers typed in here (not read from the table).
@pytest.mark.parametrize(
    "segment, sex, ends, mass_frac, com_frac, radii",
    [
        ("upper_arm", "male", ("SJC", "EJC"), 0.0271, 0.5772, (0.285, 0.269, 0.158)),
        ("forearm", "male", ("EJC", "WJC"), 0.0162, 0.4574, (0.276, 0.265, 0.121)),
        ("hand", "male", ("WJC", "MET3"), 0.0061, 0.7900, (0.628, 0.513, 0.401)),
        ("hand", "male", ("WJC", "DAC3"), 0.0061, 0.3624, (0.288, 0.235, 0.184)),
        ("trunk", "male", ("CERV", "MIDH"), 0.4346, 0.5138, (0.328, 0.306, 0.169)),
        ("trunk", "male", ("SUPR", "MIDH"), 0.4346, 0.4486, (0.372, 0.347, 0.191)),
        ("upper_trunk", "male", ("CERV", "XYPH"), 0.1596, 0.5066, (0.505, 0.320, 0.465)),
        ("upper_arm", "female", ("SJC", "EJC"), 0.0255, 0.5754, (0.278, 0.260, 0.148)),
        ("forearm", "female", ("EJC", "WJC"), 0.0138, 0.4559, (0.261, 0.257, 0.094)),
        ("hand", "female", ("WJC", "MET3"), 0.0056, 0.7474, (0.531, 0.454, 0.335)),
        ("trunk", "female", ("CERV", "MIDH"), 0.4257, 0.4964, (0.307, 0.292, 0.147)),
    ],
)
def test_scale_de_leva_matches_hand_computation(de_leva, segment, sex, ends, mass_frac, com_frac, radii):
    W, L = 81.3, 0.287
    p = bsip.scale_segment(de_leva, segment, sex, W, L, ends)
    m = mass_frac * W
    assert float(p.mass) == pytest.approx(m, rel=1e-12)
    assert float(p.com) == pytest.approx(com_frac * L, rel=1e-12)
    np.testing.assert_allclose(p.inertia, [m * (r * L) ** 2 for r in radii], rtol=1e-12)


def test_scale_ae1992_matches_hand_computation(ae):
    W, L = 72.0, 0.31
    p = bsip.scale_segment(ae, "upper_arm", "male", W, L, ("ACRO", "EJC"))
    assert float(p.mass) == pytest.approx(-0.36785 + 1.15588 * L + 0.02712 * W, rel=1e-12)
    assert float(p.com) == pytest.approx(0.529 * L, rel=1e-12)
    I_cm2 = [
        -317.679 + 1007.85 * L + 1.85249 * W,
        -312.14 + 999.691 * L + 1.74277 * W,
        -11.1029 - 44.8794 * L + 0.71203 * W,
    ]
    np.testing.assert_allclose(p.inertia, np.array(I_cm2) / 1e4, rtol=1e-12)  # kg cm^2 -> kg m^2
    frac = bsip.scale_segment(ae, "upper_arm", "male", W, L, ("ACRO", "EJC"), mass_from="fraction")
    assert float(frac.mass) == pytest.approx(0.027 * W, rel=1e-12)
    np.testing.assert_allclose(
        frac.inertia, p.inertia, rtol=1e-12
    )  # regression inertia is independent of mass
    f = bsip.scale_segment(ae, "forearm", "female", 58.0, 0.23, ("EJC", "WJC"))
    assert float(f.mass) == pytest.approx(-0.33838 + 2.42059 * 0.23 + 0.01079 * 58.0, rel=1e-12)
    assert float(f.inertia[2]) == pytest.approx((-6.19627 + 22.5716 * 0.23 + 0.14122 * 58.0) / 1e4, rel=1e-12)


def test_endpoint_definition_must_match(de_leva, ae):
    met3 = bsip.scale_segment(de_leva, "hand", "male", 80.0, 0.09, ("WJC", "MET3"))
    dac3 = bsip.scale_segment(de_leva, "hand", "male", 80.0, 0.19, ("WJC", "DAC3"))
    assert float(met3.com) == pytest.approx(0.790 * 0.09) and float(dac3.com) == pytest.approx(0.3624 * 0.19)
    with pytest.raises(
        ValueError, match=r"hand \(male\) has no endpoint definition WJC->TIP; it has WJC->MET3"
    ):
        bsip.scale_segment(de_leva, "hand", "male", 80.0, 0.19, ("WJC", "TIP"))
    with pytest.raises(ValueError, match=r"'ae1992': hand \(male\) has no endpoint definition WJC->DAC3"):
        bsip.scale_segment(ae, "hand", "male", 80.0, 0.19, ("WJC", "DAC3"))
    # The classic bug: the upper arm's CoM measured from the distal end.
    with pytest.raises(ValueError, match=r"upper_arm \(male\) has no endpoint definition EJC->SJC"):
        bsip.scale_segment(de_leva, "upper_arm", "male", 80.0, 0.3, ("EJC", "SJC"))


def test_lookup_errors(de_leva, ae):
    with pytest.raises(ValueError, match=r"unknown segment 'humerus'; known: head, trunk"):
        bsip.find_row(de_leva, "humerus", "male", ("SJC", "EJC"))
    with pytest.raises(ValueError, match=r"sex 'M', expected one of \('male', 'female'\)"):
        bsip.find_row(de_leva, "hand", "M", ("WJC", "MET3"))
    with pytest.raises(
        ValueError, match=r"'ae1992': hand \(female\) WJC->MET3: the table gives neither radii"
    ):
        bsip.scale_segment(ae, "hand", "female", 55.0, 0.07, ("WJC", "MET3"))
    with pytest.raises(ValueError, match=r"upper_trunk \(male\) SUPR->RIB10: no mass regression"):
        bsip.scale_segment(ae, "upper_trunk", "male", 65.0, 0.3, ("SUPR", "RIB10"), mass_from="regression")
    with pytest.raises(ValueError, match=r"mass_from 'kg'"):
        bsip.scale_segment(ae, "hand", "male", 65.0, 0.07, ("WJC", "MET3"), mass_from="kg")
    with pytest.raises(ValueError, match=r"argument 'body_mass' has shape \(2,\), expected a scalar"):
        bsip.scale_segment(de_leva, "hand", "male", jnp.ones(2), 0.09, ("WJC", "MET3"))
    with pytest.raises(ValueError, match=r"bsip table 'dempster': not a built-in table \(de_leva, ae1992\)"):
        bsip.load_table("dempster")


USER_CSV = """\
# my lab's table: columns in another order, one row with an inertia regression and no radii
sex,segment,distal,proximal,com_fraction,mass_fraction,r_longitudinal,r_transverse,r_sagittal
male,upper_arm,EJC,SJC,0.436,0.028,0.15,0.31,0.322
female,upper_arm,EJC,SJC,0.45,0.026,,,
"""


def test_user_csv(tmp_path, de_leva):
    path = tmp_path / "mine.csv"
    path.write_text(USER_CSV)
    t = bsip.load_table(path)
    assert t.name == str(path) and t.segments == ("upper_arm",)
    p = bsip.scale_segment(t, "upper_arm", "male", 70.0, 0.3, ("SJC", "EJC"))
    m = 0.028 * 70.0
    assert float(p.mass) == pytest.approx(m) and float(p.com) == pytest.approx(0.436 * 0.3)
    np.testing.assert_allclose(
        p.inertia, [m * (0.322 * 0.3) ** 2, m * (0.31 * 0.3) ** 2, m * (0.15 * 0.3) ** 2]
    )
    with pytest.raises(ValueError, match="neither radii of gyration nor inertia regressions"):
        bsip.scale_segment(t, "upper_arm", "female", 60.0, 0.3, ("SJC", "EJC"))


@pytest.mark.parametrize("name", ["de_leva", "ae1992"])
def test_save_load_round_trip(tmp_path, name):
    t = bsip.load_table(name)
    path = tmp_path / "copy.csv"
    bsip.save_table(t, path)
    back = bsip.load_table(path)
    assert len(back.rows) == len(t.rows)
    for a, b in zip(t.rows, back.rows):
        np.testing.assert_equal(tuple(a), tuple(b))  # NaN == NaN here


@pytest.mark.parametrize(
    "text, message",
    [
        ("segment,sex,proximal,distal,com_fraction,mass_pct\n", r"unknown column\(s\) \['mass_pct'\]"),
        ("segment,sex,proximal,mass_fraction\n", r"missing required column\(s\) \['distal', 'com_fr"),
        (
            "segment,sex,proximal,distal,mass_fraction,com_fraction\nhand,male,WJC,MET3,0.0061,abc\n",
            r"line 2: column 'com_fraction' is 'abc', expected a number",
        ),
        (
            "segment,sex,proximal,distal,mass_fraction,com_fraction\nhand,male,WJC,MET3,0.61,79.0\n",
            r"line 2: com_fraction 79.0, expected a fraction in \(0, 1\] \(not percent\)",
        ),
        (
            "segment,sex,proximal,distal,mass_fraction,com_fraction\nhand,M,WJC,MET3,0.0061,0.79\n",
            r"line 2: sex 'M'",
        ),
        (
            "segment,sex,proximal,distal,mass_fraction,com_fraction\nhand,male,,MET3,0.0061,0.79\n",
            r"line 2: empty 'proximal'",
        ),
        (
            "segment,sex,proximal,distal,mass_fraction,com_fraction\nhand,male,WJC,MET3,0.0061\n",
            r"line 2: 5 cells, expected 6",
        ),
        (
            (
                "segment,sex,proximal,distal,mass_fraction,com_fraction,r_sagittal,r_transverse,r_longitudinal\n"
                "hand,male,WJC,MET3,0.0061,0.79,0.628,0.513,\n"
            ),
            r"radii of gyration given in part",
        ),
        (
            "segment,sex,proximal,distal,com_fraction,mass_a0,mass_a1,mass_a2\nhand,male,WJC,MET3,0.79,,,\n",
            r"line 2: no mass",
        ),
        (
            (
                "# c\nsegment,sex,proximal,distal,mass_fraction,com_fraction\nhand,male,WJC,MET3,0.0061,0.79\n"
                "hand,male,WJC,MET3,0.0062,0.79\n"
            ),
            r"line 4: duplicate row for hand \(male\) WJC->MET3",
        ),
    ],
)
def test_csv_validation(text, message):
    with pytest.raises(ValueError, match=message):
        bsip.parse_table(text, "t.csv")


@pytest.mark.parametrize(
    "name, segment, ends", [("de_leva", "hand", ("WJC", "MET3")), ("ae1992", "upper_arm", ("ACRO", "EJC"))]
)
def test_gradients_match_finite_differences(name, segment, ends):
    t = bsip.load_table(name)

    def f(W, L):
        p = bsip.scale_segment(t, segment, "male", W, L, ends)
        return jnp.concatenate([jnp.stack([p.mass, p.com]), p.inertia])

    W, L = jnp.asarray(77.0), jnp.asarray(0.29)
    check_grads(f, (W, L), order=2, modes=("fwd", "rev"), eps=1e-4)
    dm_dW = jax.grad(lambda W: bsip.scale_segment(t, segment, "male", W, L, ends).mass)(W)
    row = bsip.find_row(t, segment, "male", ends)
    expected = row.mass_fraction if name == "de_leva" else row.mass_regression[2]
    assert float(dm_dW) == pytest.approx(expected, rel=1e-12)
