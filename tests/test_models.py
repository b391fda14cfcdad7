"""The 13-DOF model's segment parameters from the BSIP tables, and the model built from markers."""

import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import bsip


def _segment(model, name):
    s = model.segment_index(name)
    m, c, inertia = model.segment_mass[s], model.segment_com[s], model.segment_inertia[s]
    return float(m), np.asarray(c), np.asarray(inertia), model.dof_names[model.segment_body[s]]


def _limb_inertia(m, L, rs, rt, rl, long_axis):
    """diag: the mean transverse moment on both transverse body axes, the longitudinal on the long axis."""
    I = np.full(3, 0.5 * (m * (rs * L) ** 2 + m * (rt * L) ** 2))
    I[long_axis] = m * (rl * L) ** 2
    return np.diag(I)


def test_default_model_is_de_leva_male_with_marker_endpoints():
    """Hand computation with de Leva's male numbers: SJC->EJC, EJC->WJC, WJC->MET3, and SUPR->MIDH for the
    trunk scaled to T-LOW -> T-UP with its CoM measured from T-LOW."""
    model = jt.models.hirashima2008()
    W, h = 88.0, np.sqrt(0.48**2 - 0.19**2)
    expected = {
        "trunk": (0.4346, (0, 0, (1 - 0.4486) * h), (h, 0.372, 0.347, 0.191, 2), "trunk_LR"),
        "upper_arm": (0.0271, (0, -0.5772 * 0.30, 0), (0.30, 0.285, 0.269, 0.158, 1), "shoulder_IE"),
        "forearm": (0.0162, (0, -0.4574 * 0.27, 0), (0.27, 0.276, 0.265, 0.121, 1), "elbow_PS"),
        "hand": (0.0061, (0, -0.7900 * 0.09, 0), (0.09, 0.628, 0.513, 0.401, 1), "wrist_UR"),
    }
    for name, (frac, com, (L, rs, rt, rl, ax), body) in expected.items():
        m, c, I, b = _segment(model, name)
        assert m == pytest.approx(frac * W, rel=1e-12), name
        np.testing.assert_allclose(c, com, rtol=1e-12, atol=1e-15, err_msg=name)
        np.testing.assert_allclose(I, _limb_inertia(frac * W, L, rs, rt, rl, ax), rtol=1e-12, err_msg=name)
        assert b == body


def test_female_de_leva():
    model = jt.models.hirashima2008(sex="female")
    m, c, I, _ = _segment(model, "hand")
    assert m == pytest.approx(0.0056 * 88.0) and c[1] == pytest.approx(-0.7474 * 0.09)
    np.testing.assert_allclose(I, _limb_inertia(0.0056 * 88.0, 0.09, 0.531, 0.454, 0.335, 1), rtol=1e-12)


def test_ae1992_model_uses_the_regressions():
    model = jt.models.hirashima2008(bsip="ae1992")
    W, L = 88.0, 0.30
    m, c, I, _ = _segment(model, "upper_arm")
    assert m == pytest.approx(-0.36785 + 1.15588 * L + 0.02712 * W, rel=1e-12)
    assert c[1] == pytest.approx(-0.529 * L, rel=1e-12)
    I1, I2, I3 = (
        -317.679 + 1007.85 * L + 1.85249 * W,
        -312.14 + 999.691 * L + 1.74277 * W,
        -11.1029 - 44.8794 * L + 0.71203 * W,
    )
    np.testing.assert_allclose(np.diag(I), np.array([(I1 + I2) / 2, I3, (I1 + I2) / 2]) * 1e-4, rtol=1e-12)
    _, c, _, _ = _segment(model, "hand")
    assert c[1] == pytest.approx(-0.891 * 0.09)
    _, c, _, _ = _segment(model, "trunk")
    assert c[2] == pytest.approx((1 - 0.493) * np.sqrt(0.48**2 - 0.19**2))


def test_ae1992_female_is_refused_for_missing_inertia():
    with pytest.raises(
        ValueError, match=r"'ae1992': trunk \(female\) SUPR->MIDT: the table gives neither radii"
    ):
        jt.models.hirashima2008(bsip="ae1992", sex="female")


def test_user_table_path_and_endpoint_refusal(tmp_path):
    table = bsip.load_table("de_leva")
    path = tmp_path / "copy.csv"
    bsip.save_table(table, path)
    a, b = jt.models.hirashima2008(), jt.models.hirashima2008(bsip=str(path))
    np.testing.assert_array_equal(a.segment_inertia, b.segment_inertia)
    # A table whose hand is measured to the fingertip only: the model (wrist -> MP) must not use it.
    fingertip = bsip.Table("fingertip", tuple(r for r in table.rows if r.endpoints != ("WJC", "MET3")))
    with pytest.raises(ValueError, match=r"'fingertip': hand \(male\) has no endpoint definition WJC->MET3"):
        jt.models.hirashima2008(bsip=fingertip)


def test_ball_is_a_separate_point_mass_on_the_hand():
    model = jt.models.hirashima2008(ball_mass=0.2, ball_offset=(0.02, -0.11, 0.01))
    m, c, I, body = _segment(model, "ball")
    assert m == 0.2 and body == "wrist_UR" == _segment(model, "hand")[3]
    np.testing.assert_array_equal(c, [0.02, -0.11, 0.01])
    np.testing.assert_array_equal(I, np.zeros((3, 3)))
    assert "ball" not in jt.models.hirashima2008(ball_mass=None).segment_names


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"shoulder_offset": 0.5}, r"shoulder_offset = 0.5, expected 0 <= offset < trunk_length = 0.48"),
        ({"hand_length": 0.0}, r"hand_length = 0.0, expected a positive length"),
        ({"sex": "f"}, r"sex 'f'"),
        ({"bsip": "winter"}, r"bsip table 'winter': not a built-in table"),
    ],
)
def test_bad_arguments(kw, message):
    with pytest.raises(ValueError, match=message):
        jt.models.hirashima2008(**kw)


SUBJECT = {
    "body_mass": 71.5,
    "trunk_length": 0.452,
    "shoulder_offset": 0.173,
    "upper_arm_length": 0.287,
    "forearm_length": 0.251,
    "hand_length": 0.083,
    "wrist_width": 0.057,
}


@pytest.fixture(scope="module")
def markers():
    """Virtual markers of the SUBJECT model at 4 poses (they depend on the lengths only, not on the table)."""
    model = jt.models.hirashima2008(**SUBJECT)
    q0, _, _ = jt.models.sample_state(model)
    rng = np.random.default_rng(7)
    Q = np.stack([np.zeros(13), q0, rng.uniform(-1.5, 1.5, 13), rng.uniform(-1.5, 1.5, 13)])
    X = np.stack([np.asarray(jt.marker_positions(model, q)) for q in Q])  # eager: faster than compiling here
    return {n: X[:, k] for k, n in enumerate(model.marker_names)}


@pytest.mark.parametrize("table", ["de_leva", "ae1992"])
def test_from_markers_recovers_the_model(markers, table):
    model = jt.models.hirashima2008(**SUBJECT, bsip=table)
    rebuilt = jt.models.hirashima2008_from_markers(markers, SUBJECT["body_mass"], bsip=table)
    for field in ("joint_position", "marker_offset", "segment_mass", "segment_com", "segment_inertia"):
        np.testing.assert_allclose(
            getattr(rebuilt, field), getattr(model, field), rtol=0, atol=1e-9, err_msg=field
        )
    assert rebuilt.segment_names == model.segment_names


def test_from_markers_errors(markers):
    fn = jt.models.hirashima2008_from_markers
    with pytest.raises(ValueError, match=r"missing marker 'WR-U'; needs T-LOW, T-UP"):
        fn({k: v for k, v in markers.items() if k != "WR-U"}, 70.0)
    bad = dict(markers, MP=markers["MP"].copy())
    bad["MP"][2, 1] = np.nan
    with pytest.raises(
        ValueError, match=r"marker 'MP' has NaN or infinite coordinates in 1 of 4 frames \(first at frame 2\)"
    ):
        fn(bad, 70.0)
    with pytest.raises(ValueError, match=r"marker 'ELB' has shape \(4, 2\), expected \(T, 3\)"):
        fn(dict(markers, ELB=markers["ELB"][:, :2]), 70.0)
    with pytest.raises(ValueError, match=r"different frame counts"):
        fn(dict(markers, ELB=markers["ELB"][:3]), 70.0)
    with pytest.raises(ValueError, match=r"'T-UP' and 'T-LOW' coincide"):
        fn(dict(markers, **{"T-UP": markers["T-LOW"]}), 70.0)


def test_release_ball_removes_its_mass_only():
    """After release the hand carries no ball: RNEA equals that of a model built without the ball."""
    with_ball = jt.models.hirashima2008()
    q, qd, qdd = jt.models.sample_state(with_ball)
    released = jt.models.release_ball(with_ball)
    without = jt.models.hirashima2008(ball_mass=None)
    np.testing.assert_allclose(jt.rnea(released, q, qd, qdd), jt.rnea(without, q, qd, qdd), atol=1e-10)
    assert not np.allclose(jt.rnea(with_ball, q, qd, qdd), jt.rnea(without, q, qd, qdd), atol=1e-3)
    np.testing.assert_array_equal(
        jt.models.release_ball(with_ball, False).segment_mass, with_ball.segment_mass
    )


def test_elbow_varus_dof_at_zero_is_the_13_dof_model_and_its_torque_is_the_varus_moment():
    """``hirashima2008(elbow_varus=True)``: with ``elbow_VV`` at 0 (still or moving in the other DOFs) the markers,
    the mass matrix (less VV's row and column) and the other DOFs' torques are the 13-DOF model's; in any motion
    VV's torque is the clinical varus moment (its axis is the joint coordinate system's floating axis, the
    flexion axis x the forearm's long axis, for a flexion axis normal to the humerus)."""
    import jax.numpy as jnp

    m13 = jt.models.hirashima2008(carrying_angle=0.2)
    m14 = jt.models.hirashima2008(carrying_angle=0.2, elbow_varus=True)
    vv = m14.dof_index(jt.models.ELBOW_VARUS)
    assert m14.nq == 14 and m14.dof_names[vv - 1] == "elbow_EF" and m14.dof_names[vv + 1] == "elbow_PS"
    keep = np.array([k for k in range(14) if k != vv])
    q, qd, qdd = jt.models.sample_state(m13)

    def widen(x, v=0.0):
        return np.insert(x, vv, v)

    np.testing.assert_allclose(
        jt.marker_positions(m14, widen(q)), jt.marker_positions(m13, q), rtol=0, atol=1e-14
    )
    M14 = np.asarray(jt.crba(m14, widen(q)))
    np.testing.assert_allclose(M14[np.ix_(keep, keep)], jt.crba(m13, q), rtol=1e-12, atol=1e-12)
    tau14 = np.asarray(jt.rnea(m14, widen(q), widen(qd), widen(qdd)))
    np.testing.assert_allclose(tau14[keep], jt.rnea(m13, q, qd, qdd), rtol=1e-11, atol=1e-9)
    rng = np.random.default_rng(3)
    for _ in range(3):
        a, b, c = widen(q, 0.1), widen(qd, 3.0), widen(qdd, -400.0)
        a, b, c = a + rng.normal(0, 0.1, 14), b + rng.normal(0, 2, 14), c + rng.normal(0, 100, 14)
        tau = jt.rnea(m14, a, b, c)
        varus = jt.clinical_moments(m14, jnp.asarray(a), jnp.asarray(b), jnp.asarray(c))[0]
        assert abs(float(tau[vv])) > 1.0
        assert float(varus) == pytest.approx(float(tau[vv]), rel=1e-10)


def test_ik_coordinate_weights_hold_a_dof_at_the_stationary_point():
    """``inverse_kinematics(coordinate_weights=c)``: at the solution the cost's gradient, ``J^T W r + c q``, is
    zero (an identity independent of the solver); with the 14-DOF model and markers that only a varus explains
    (the 13-DOF forearm turned 6 deg about the flexed upper arm's X), ``elbow_VV`` is 6 deg without the
    prior, and shrinks as ``c`` grows."""
    import jax
    import jax.numpy as jnp

    m14 = jt.models.hirashima2008(elbow_varus=True).with_markers(
        [
            jt.Point("RELB", "shoulder_IE", (0.0, -0.30, 0.04)),
            jt.Point("RMELB", "shoulder_IE", (0.0, -0.30, -0.04)),
        ]
    )
    vv = m14.dof_index(jt.models.ELBOW_VARUS)
    q, _, _ = jt.models.sample_state(jt.models.hirashima2008())
    truth = np.insert(q, vv, np.deg2rad(6.0))
    X = np.asarray(jt.marker_positions(m14, truth))[None]
    W = np.ones(X.shape[1])
    start = np.insert(q, vv, 0.0) + 0.02
    fits = {}
    for c in (0.0, 1e-4, 1e-2):
        cw = np.zeros(14)
        cw[vv] = c
        r = jt.inverse_kinematics(m14, X, W, q0=start, coordinate_weights=cw)
        qs = np.asarray(r.q[0])

        def cost(x, cw=cw):
            return 0.5 * jnp.sum((jt.marker_positions(m14, x) - X[0]) ** 2) + 0.5 * jnp.sum(cw * x**2)

        grad = jax.grad(cost)(jnp.asarray(qs))
        assert bool(r.converged[0]) and np.max(np.abs(grad)) < 1e-10, (c, grad)
        fits[c] = np.degrees(qs[vv])
    assert fits[0.0] == pytest.approx(6.0, abs=1e-6)
    assert 0.0 < fits[1e-2] < fits[1e-4] < 6.0, fits
    with pytest.raises(ValueError, match=r"coordinate_weights have shape \(13,\), expected \(14,\)"):
        jt.inverse_kinematics(m14, X, W, q0=start, coordinate_weights=np.zeros(13))
