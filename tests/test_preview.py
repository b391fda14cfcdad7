"""`jaxthrow preview`: the one-frame preview on the bundled pitches, its pieces, and user errors."""

import contextlib
import io
import itertools
import re
import shutil

import jax.numpy as jnp
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow import preview as demo
from jaxthrow.cli import main
from jaxthrow.io import bundled_trials
from jaxthrow.models import HIRASHIMA_MARKERS, sample_state


def _run(argv):
    """``main(argv)``: exit status, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def demo_run():
    return _run(["preview"])


def _blocks(text):
    """The printed block of each trial, by file name."""
    return {b.split("\n", 1)[0].strip(): b for b in text.split("== ")[1:]}


def _row(block, label):
    """The numbers after ``label`` on the first line of ``block`` that starts with it."""
    line = next(s for s in block.splitlines() if s.strip().startswith(label))
    return [float(x) for x in line.split(label, 1)[1].split()]


@pytest.mark.slow  # ~25 s: the provisional one-frame preview on the bundled pitches
def test_demo_prints_the_torque_tables(demo_run):
    rc, out, err = demo_run
    assert rc == 0 and err == ""
    assert "ONE-FRAME PREVIEW" in out and "CC BY-NC-SA 4.0" in out
    blocks = _blocks(out)
    assert sorted(blocks) == sorted(p.name for p in bundled_trials())
    for name, b in blocks.items():
        assert ("left-handed (mirrored y -> -y)" in b) == name.startswith("001002")
        for dof in jt.models.HIRASHIMA_DOFS + jt.models.liu_gao().dof_names:
            assert re.search(rf"^\s+{dof}\s+-?\d", b, re.M), (name, dof)
        rms = _row(b, "13-DOF  ")
        assert len(rms) == len(HIRASHIMA_MARKERS) and max(rms) < 40.0 and rms[-1] < 15.0  # mm
        assert float(re.search(r"= RNEA to (\S+) N m", b).group(1)) < 1e-8
        varus, ir = _row(b, "elbow varus moment N m"), _row(b, "shoulder IR moment N m")
        # 13-DOF, 7-DOF, Driveline's peak: mid-acceleration both moments resist the lagging forearm
        assert 40 < ir[0] < 200 and 30 < varus[0] < 200
        assert ir[1] == pytest.approx(ir[0], rel=0.15) and varus[1] == pytest.approx(varus[0], rel=0.15)
        assert ir[0] < ir[2] and varus[0] < varus[2]  # one frame is not the peak
        tau_ie = [s for s in b.split("7-DOF arm")[0].splitlines() if s.strip().startswith("shoulder_IE")]
        assert float(tau_ie[0].split()[4]) == pytest.approx(ir[0], abs=0.11)  # rnea = joint_loads


def test_cli_user_errors_are_one_line(tmp_path):
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(bundled_trials()[0].read_bytes()[:1000])
    unknown = shutil.copy(bundled_trials()[0], tmp_path / "someone.c3d")
    cases = {
        ("nonsense",): "invalid choice: 'nonsense'",
        ("preview", "/nonexistent.c3d"): "/nonexistent.c3d: no such file",
        ("preview", str(cut)): "cut.c3d: not a readable C3D file",
        ("preview", str(unknown)): "someone.c3d: body mass unknown",
        ("preview", "--body-mass", "-1"): "--body-mass -1.0: expected a positive mass",
        ("preview", "--hand", "both"): "argument --hand: invalid choice",
    }
    for argv, message in cases.items():
        rc, out, err = _run(list(argv))
        assert rc == 2 and out == "", argv
        assert err.count("\n") == 1 and err.startswith("jaxthrow: error: ") and message in err, (argv, err)


def test_initial_pose_inverts_marker_positions():
    model = jt.models.hirashima2008()
    q = sample_state(model)[0]
    x = np.asarray(jt.marker_positions(model, q))
    np.testing.assert_allclose(demo.initial_pose(model, dict(zip(model.marker_names, x))), q, atol=1e-9)


def test_fit_recovers_known_poses():
    model = jt.models.hirashima2008()
    q = sample_state(model)[0]
    Q = q + np.linspace(0.0, 0.05, 2 * demo.HALF_WINDOW + 1)[:, None]
    X = np.stack([np.asarray(jt.marker_positions(model, qi)) for qi in Q])
    q0 = demo.initial_pose(model, dict(zip(model.marker_names, X[0] + 0.01)))  # 1 cm off
    fit = demo.fit_model(model, X, q0)
    assert bool(fit.converged.all()) and float(fit.error.max()) < 1e-9
    np.testing.assert_allclose(fit.q, Q, atol=1e-8)


def test_clinical_moments_static_signs():
    """Both models with the arm abducted 90 deg, at rest in gravity ``-g Z``, elbow straight or flexed 90 deg
    (forearm forward). The elbow's moment on the forearm, hand and ball is ``M = g sum m (r_y, -r_x, 0)``
    (``r`` from the elbow): straight, the varus axis is +X and ``varus = g sum m r_y``; flexed, the varus and
    internal-rotation axes are both +Y and ``r_x`` is the straight arm's ``-r_y``. So all three are
    ``g sum m r_y`` of the straight arm (< 0: valgus, external rotation)."""
    m13 = jt.models.hirashima2008()
    L = m13.joint_position[m13.dof_index("wrist_FE")]
    r_y = {"forearm": m13.segment_com[m13.segment_index("forearm")][1],
           "hand": (L + m13.segment_com[m13.segment_index("hand")])[1],
           "ball": (L + m13.segment_com[m13.segment_index("ball")])[1]}  # fmt: skip
    expected = 9.80665 * sum(m13.segment_mass[m13.segment_index(s)] * r for s, r in r_y.items())
    z13, z7 = jnp.zeros(13), jnp.zeros(7)
    flexed13, flexed7 = z13.at[m13.dof_index("elbow_EF")].set(np.pi / 2), z7.at[4].set(np.pi / 2)
    *_, straight = demo.dynamics(m13, z13, z13, z13, z7, z7, z7)
    *_, flexed = demo.dynamics(m13, flexed13, z13, z13, flexed7, z7, z7)
    assert float(expected) < -1.0
    np.testing.assert_allclose(straight[:, 0], expected, rtol=1e-9)  # varus, both models
    np.testing.assert_allclose(flexed, expected, rtol=1e-9)  # varus and internal rotation, both models


def test_dynamics_agree_with_rnea():
    model = jt.models.hirashima2008()
    q, qd, qdd = sample_state(model)
    q7 = np.deg2rad([10.0, -20.0, 30.0, 5.0, 80.0, -10.0, 20.0])
    tau, tau7, tau7_u, check, clinical = demo.dynamics(model, q, qd, qdd, q7, 10 * q7, 100 * q7)
    assert float(clinical[0, 1]) == pytest.approx(float(tau[model.dof_index("shoulder_IE")]), rel=1e-10)
    np.testing.assert_allclose(tau, jt.rnea(model, q, qd, qdd), rtol=1e-12)
    assert float(check) < 1e-9 and float(tau7_u[2]) == pytest.approx(
        float(tau7[2]), rel=1e-10
    )  # u3 = qd3 + ...


def test_tait_bryan_round_trip(rng):
    def R(axis, a):
        c, s = np.cos(a), np.sin(a)
        j, k = (axis + 1) % 3, (axis + 2) % 3
        M = np.eye(3)
        M[j, j], M[j, k], M[k, j], M[k, k] = c, -s, s, c
        return M

    for axes in itertools.permutations(range(3)):
        a = rng.uniform(-3.0, 3.0, 3) * np.array([1.0, 0.5, 1.0])
        M = R(axes[0], a[0]) @ R(axes[1], a[1]) @ R(axes[2], a[2])
        np.testing.assert_allclose(demo.tait_bryan(M, axes), a, atol=1e-12)
