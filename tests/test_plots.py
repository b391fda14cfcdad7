"""Figures from a results Dataset: every axis draws data, legends where the papers have them, files written
and regenerated from a NetCDF round trip. The Dataset is built from the synthetic pitch's ground truth
(IAA columns from a constant stand-in mass matrix, V the remainder so that they sum to qdd; components a
random partition of V)."""

import ast
import io
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure
from scipy.special import erf

from jaxthrow import plots, synthetic
from jaxthrow.throwing.models import HIRASHIMA_DOFS

COMPONENTS = ("A0", "A1", "A2", "A3", "B0", "B1", "B2", "Bg0", "Bg1", "Bg2", "Bg3", "C0", "C1", "C2", "C3")
MARKERS = ("T-LOW", "T-UP", "SHO", "ELB", "WR-R", "WR-U", "MP")
JOINTS = ("shoulder", "elbow", "wrist")


def _window_integral(t, y, t0, t1):
    """``int_{t0}^{t1} y dt`` over the leading axis (trapezoid on the samples inside)."""
    inside = (t >= t0) & (t <= t1)
    return np.trapezoid(y[inside], t[inside], axis=0)


def _erf_steps(traj, t):
    """``q, qd, qdd (T, nq)`` of the synthetic pitch's error-function steps, in closed form (NumPy)."""
    q0, a, c, w = (np.asarray(x)[None] for x in traj)
    x = (t[:, None, None] - c) / w
    phi = np.exp(-0.5 * x**2) / np.sqrt(2 * np.pi)
    q = q0[0] + np.sum(a * 0.5 * (1.0 + erf(x / np.sqrt(2.0))), axis=-1)
    return q, np.sum(a * phi / w, axis=-1), np.sum(-a * x * phi / w**2, axis=-1)


def make_results(seed: int = 0) -> xr.Dataset:
    """A results Dataset with the documented schema, 601 frames at 2000 Hz from -250 to +50 ms.

    ``q, qd, qdd``: the synthetic pitch's motion; a constant stand-in mass matrix ``M`` (scaled per DOF
    to the pitch's torque / acceleration ratio; compiling CRBA per frame would take most of the test's
    time budget), a stand-in ``V`` and ``g``, ``tau = M qdd - V - g``; the IAA columns are
    ``M^-1 e_j tau_j``, ``M^-1 V`` and ``M^-1 g``, so they sum to ``qdd``."""
    rng = np.random.default_rng(seed)
    t = -0.25 + np.arange(601) / 2000.0
    q, qd, qdd = _erf_steps(synthetic.trajectory(seed), t)
    n, nq = q.shape
    root = rng.standard_normal((nq, nq))
    corr = root @ root.T / nq + np.eye(nq)
    corr /= np.sqrt(np.outer(np.diag(corr), np.diag(corr)))
    d = np.where(np.arange(nq) < 3, 8.0, 0.4)  # sqrt of a mass (kg) or an inertia (kg m^2)
    M = d[:, None] * (0.3 * corr + 0.7 * np.eye(nq)) * d[None, :]
    Minv = np.linalg.inv(M)
    V = -0.5 * _erf_steps(synthetic.trajectory(seed), t + 0.01)[2] @ M.T  # a stand-in, 10 ms ahead of qdd
    g = np.broadcast_to(d**2 * rng.normal(0.0, 2.0, nq), (n, nq))
    tau = qdd @ M.T - V - g
    direct = Minv[None] * tau[:, None, :]
    v_acc, g_acc = V @ Minv.T, g @ Minv.T
    induced = np.concatenate([direct, v_acc[..., None], g_acc[..., None]], axis=-1)
    weights = rng.dirichlet(np.ones(15), size=nq)  # (nq, 15)
    wiggle = np.sin(
        2 * np.pi * rng.uniform(3, 12, (1, nq, 15)) * t[:, None, None] + rng.uniform(0, 6, (1, nq, 15))
    )
    wiggle -= wiggle.mean(axis=-1, keepdims=True)
    comp_acc = v_acc[..., None] * weights + 0.1 * np.abs(v_acc).max(axis=0)[None, :, None] * wiggle
    comp_torque = np.einsum("ij,tjc->tic", M, comp_acc)

    window_start = -0.2
    contribution = np.empty((nq, nq + 2))
    component_contribution = np.empty((nq, 15))
    for i, d in enumerate(HIRASHIMA_DOFS):
        t1 = 0.0
        if d.startswith("trunk"):
            inside = (t >= window_start) & (t <= 0.0)
            t1 = t[inside][np.argmax(np.abs(qd[inside, i]))]
        contribution[i] = _window_integral(t, induced[:, i], window_start, t1)
        component_contribution[i] = _window_integral(t, comp_acc[:, i], window_start, t1)

    idx = {d: k for k, d in enumerate(HIRASHIMA_DOFS)}
    rot = np.linalg.qr(rng.standard_normal((3, 3, 3)))[0]
    joint_tau = np.stack(
        [
            tau[:, [idx["shoulder_FE"], idx["shoulder_ED"], idx["shoulder_IE"]]],
            np.c_[tau[:, [idx["elbow_EF"], idx["elbow_PS"]]], 0.5 * tau[:, idx["shoulder_IE"]]],
            np.c_[tau[:, [idx["wrist_FE"], idx["wrist_UR"]]], 0.2 * tau[:, idx["elbow_PS"]]],
        ],
        axis=1,
    )  # (T, 3, 3)
    joint_moment = np.einsum("jab,tjb->tja", rot, joint_tau)
    phase = rng.uniform(0.0, 2 * np.pi, (1, len(MARKERS)))
    residual = rng.uniform(1.0, 5.0, (1, len(MARKERS))) * (
        1.0 + 0.4 * np.sin(2 * np.pi * 8 * t[:, None] + phase)
    )

    dof_dims = ("time", "dof")
    ds = xr.Dataset(
        {
            "q": (dof_dims, q, {"units": "rad (m for trunk_FB, trunk_UD, trunk_RL)"}),
            "qd": (dof_dims, qd, {"units": "rad/s (m/s for trunk_FB, trunk_UD, trunk_RL)"}),
            "qdd": (dof_dims, qdd, {"units": "rad/s^2 (m/s^2 for trunk_FB, trunk_UD, trunk_RL)"}),
            "tau": (dof_dims, tau, {"units": "N m (N for trunk_FB, trunk_UD, trunk_RL)"}),
            "induced_acceleration": (("time", "dof", "source"), induced, {"units": "rad/s^2"}),
            "component_acceleration": (("time", "dof", "component"), comp_acc, {"units": "rad/s^2"}),
            "velocity_component": (("time", "dof", "component"), comp_torque, {"units": "N m"}),
            "contribution": (("dof", "source"), contribution, {"units": "rad/s"}),
            "component_contribution": (("dof", "component"), component_contribution, {"units": "rad/s"}),
            "joint_moment": (("time", "joint", "axis"), joint_moment, {"units": "N m"}),
            "elbow_varus_moment": ("time", joint_moment[:, 1, 0], {"units": "N m"}),
            "shoulder_ir_moment": ("time", tau[:, idx["shoulder_IE"]], {"units": "N m"}),
            "hand_speed": ("time", 35.0 * np.exp(-(((t + 0.005) / 0.06) ** 2)), {"units": "m/s"}),
            "marker_residual_mm": (("time", "marker"), residual, {"units": "mm"}),
        },
        coords={
            "time": ("time", t, {"units": "s"}),
            "dof": list(HIRASHIMA_DOFS),
            "source": [*HIRASHIMA_DOFS, "V", "g"],
            "component": list(COMPONENTS),
            "marker": list(MARKERS),
            "joint": list(JOINTS),
            "axis": ["x", "y", "z"],
        },
        attrs={
            "trial": "synthetic_0",
            "window_start_s": window_start,
            "release_time_s": 0.25,
            "source_file": "synthetic_pitch(seed=0)",
        },
    )
    return ds


@pytest.fixture(scope="module")
def results():
    return make_results()


def _has_data(ax) -> bool:
    lines = [ln for ln in ax.get_lines() if np.size(ln.get_xdata()) > 2]
    bars = [p for p in ax.patches if p.get_width() != 0 and p.get_height() != 0]
    return bool(lines or bars)


def _check(fig, n_axes, n_legends):
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert len(axes) == n_axes
    for ax in axes:
        assert _has_data(ax) or "all zero" in " ".join(t.get_text() for t in ax.texts), ax.get_title()
        assert ax.get_title(loc="left"), "every panel is titled"
    legends = [ax.get_legend() for ax in axes if ax.get_legend() is not None]
    assert len(legends) == n_legends
    for leg in legends:
        assert all(t.get_text() for t in leg.get_texts())


def test_the_fixture_obeys_the_identities(results):
    ia = results["induced_acceleration"]
    np.testing.assert_allclose(ia.sum("source"), results["qdd"], atol=1e-9 * float(abs(results["qdd"]).max()))
    np.testing.assert_allclose(
        results["component_acceleration"].sum("component"),
        ia.sel(source="V"),
        atol=1e-9 * float(abs(ia).max()),
    )


@pytest.mark.parametrize("dof", HIRASHIMA_DOFS)
def test_fig_dof(results, dof):
    fig = plots.fig_dof(results, dof, n_major=4)
    _check(fig, 4, 1)
    ax_b = fig.get_axes()[1]
    labels = [t.get_text() for t in ax_b.get_legend().get_texts()]
    assert labels[0] == "measured" and len(labels) == 5
    top = np.argsort(-np.abs(results["contribution"].sel(dof=dof).values))[:4]
    expected = {plots.source_label(str(results["source"].values[k])) for k in top}
    assert set(labels[1:]) == expected
    bars = fig.get_axes()[3]
    assert len(bars.patches) == 15
    assert _has_data(bars) or dof == "trunk_UD"  # its |qd| peaks at the window's start: empty window
    assert [t.get_text() for t in bars.get_yticklabels()][-2:] == ["V", "g"]


def test_labels():
    assert plots.source_label("shoulder_IE") == "τ shoulder IE"
    assert plots.source_label("trunk_FB") == "F trunk FB"
    assert plots.source_label("g") == "g" and plots.source_label("V") == "V"
    assert plots.component_label("Bg1") == "$B_{g1}$" and plots.component_label("A0") == "$A_{0}$"


def test_dof_kinds_come_from_the_results(results):
    """A DOF's kind (angle or translation) is read from the results' ``dof_type`` (the model's joint types), not
    from its name: a model whose elbow_PS were prismatic gets m/s and N, in the labels and the figures."""
    assert "dof_type" not in results.coords  # the names' rule: results saved before dof_type existed
    assert plots.is_translation("trunk_FB", results) and not plots.is_translation("elbow_PS", results)
    kinds = [
        "prismatic" if d in ("trunk_FB", "trunk_UD", "trunk_RL", "elbow_PS") else "revolute"
        for d in HIRASHIMA_DOFS
    ]
    ds = results.assign_coords(dof_type=("dof", kinds))
    assert plots.is_translation("elbow_PS", ds) and not plots.is_translation("shoulder_IE", ds)
    assert (
        plots.source_label("elbow_PS", ds) == "F elbow PS" and plots.source_label("elbow_PS") == "τ elbow PS"
    )
    labels = [ax.get_ylabel() for ax in plots.fig_dof(ds, "elbow_PS").axes]
    assert any("m/s" in y for y in labels) and any("(N)" in y for y in labels), labels
    assert not any("deg" in y for y in labels), labels


def test_fig_decomposition(results):
    fig = plots.fig_decomposition(results, n_major=3)
    _check(fig, 6, 3)
    for ax in fig.get_axes()[1::2]:
        assert len(ax.patches) == 15
    assert len(fig.get_axes()[0].get_legend().get_texts()) == 4  # V and the three major components


def test_fig_joint_torques(results):
    fig = plots.fig_joint_torques(results)
    _check(fig, 6, 6)
    assert len(fig.get_axes()[0].get_lines()) >= 3  # shoulder FE, ED, IE


def test_fig_residuals(results):
    fig = plots.fig_residuals(results)
    _check(fig, 2, 2)
    assert len(fig.get_axes()[0].patches) == len(MARKERS)


def test_plots_is_an_edge(results):
    """No JAX and no pyplot in the module; building a figure leaves the global rcParams alone."""
    tree = ast.parse(Path(plots.__file__).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not {m for m in imported if m.split(".")[0] == "jax" or m == "matplotlib.pyplot"}
    before = dict(matplotlib.rcParams)
    plots.fig_residuals(results)
    assert dict(matplotlib.rcParams) == before


def test_missing_values_are_drawn_without_warnings(results):
    ds = results.copy(deep=True)
    ds["marker_residual_mm"].loc[{"marker": "MP"}] = np.nan
    ds["contribution"].loc[{"dof": "elbow_EF", "source": "g"}] = np.nan
    for fig, n_axes, n_legends in ((plots.fig_residuals(ds), 2, 2), (plots.fig_dof(ds, "elbow_EF"), 4, 1)):
        _check(fig, n_axes, n_legends)
        fig.savefig(io.BytesIO(), format="png", dpi=30)


def test_unknown_dof_is_an_error(results):
    with pytest.raises(ValueError, match="unknown dof"):
        plots.fig_dof(results, "knee_FE")


def test_figure_names_cover_every_dof(results):
    names = plots.figure_names(results)
    assert names == [f"dof_{d}" for d in HIRASHIMA_DOFS] + ["decomposition", "joint_torques", "residuals"]


def test_save_figures_and_netcdf_round_trip(results, tmp_path):
    dofs = ("shoulder_IE",)  # each figure takes ~0.5 s to lay out and draw; fig_dof is tested per DOF above
    paths = plots.save_figures(results, tmp_path / "a", dofs=dofs, dpi=40)
    names = [p.name for p in paths]
    assert names == [f"{n}.png" for n in plots.figure_names(results, dofs)]
    assert names == ["dof_shoulder_IE.png", "decomposition.png", "joint_torques.png", "residuals.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 2000

    nc = tmp_path / "results.nc"
    results.to_netcdf(nc, engine="scipy")
    with xr.open_dataset(nc, engine="scipy") as back:
        assert back.attrs["trial"] == results.attrs["trial"]
        again = plots.save_figures(back, tmp_path / "b", dofs=dofs, dpi=40)
    assert [p.name for p in again] == names
    assert all(p.stat().st_size > 2000 for p in again)


def test_analysis_window(results):
    assert plots.analysis_window(results, "elbow_EF") == (-0.2, 0.0)
    t0, t1 = plots.analysis_window(results, "trunk_LR")
    qd = results["qd"].sel(dof="trunk_LR", time=slice(-0.2, 0.0))
    assert t0 == -0.2 and t1 == float(qd["time"][int(np.argmax(np.abs(qd.values)))])
    ds = results.assign(window_end_s=("dof", np.full(len(HIRASHIMA_DOFS), -0.05)))
    assert plots.analysis_window(ds, "trunk_LR") == (-0.2, -0.05)


def test_axes_say_which_way_is_positive_and_moments_are_named_anatomically(results):
    fig = plots.fig_dof(results, "elbow_EF")
    ax_v, _, ax_f, ax_d = fig.get_axes()
    assert ax_v.get_ylabel() == "velocity (10$^{3}$ deg/s)\n+ flexion, − extension"
    assert ax_f.get_ylabel().endswith("\n+ flexion, − extension")
    net = float(np.degrees(results["contribution"].sel(dof="elbow_EF").sum()))
    assert (
        ax_d.get_xlabel()
        == f"integrated acceleration (deg/s)\n+ flexion, − extension\nnet {net:+.4g} = change in velocity"
    )
    fig = plots.fig_joint_torques(results)
    labels = [t.get_text() for ax in fig.get_axes() for t in ax.get_legend().get_texts()]
    assert not any("M_" in s for s in labels)
    assert "varus + (at 90° flexion) (y)" in labels and "internal rotation + (y)" in labels
    assert "varus +, valgus − (clinical)" in labels and "internal rotation +" in labels
    assert plots.sign_label("shoulder_IE") == "+ internal rotation, − external rotation"
