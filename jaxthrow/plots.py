"""Figures of one trial's results, after Hirashima et al. (2008) Figs. 4-10 and Liu & Gao Figs. 3-5.

Every function takes the trial's results as an :class:`xarray.Dataset` (coordinates ``time`` (s, 0 at
ball release), ``dof``, ``source`` (the DOFs, ``"V"``, ``"g"``), ``component`` (``A0 .. C3``), ``marker``,
``joint``, ``axis``; SI data variables ``q, qd, qdd, tau, induced_acceleration, component_acceleration,
velocity_component, contribution, component_contribution, joint_moment, elbow_varus_moment,
shoulder_ir_moment, hand_speed, marker_residual_mm``) and returns a :class:`matplotlib.figure.Figure`.
Angles are drawn in deg, deg/s and deg/s^2, translations in m, m/s, m/s^2 and N; time in ms.

This module is an edge: NumPy, xarray and matplotlib only; it never imports JAX. The figures are plain
:class:`~matplotlib.figure.Figure` objects, not pyplot's: no global state, no GUI backend (``savefig``
renders with Agg), nothing to close; the journal style is applied while they are built, through
:func:`matplotlib.rc_context`, and leaves the global ``rcParams`` untouched.
"""

from __future__ import annotations

import functools
import warnings
from pathlib import Path

import matplotlib as mpl
import numpy as np
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .analysis.pipeline import PRESCRIBED_DOFS

TRANSLATIONS = ("trunk_FB", "trunk_UD", "trunk_RL")
TRUNK = ("trunk_FB", "trunk_UD", "trunk_RL", "trunk_PA", "trunk_LM", "trunk_LR")
JOINT_DOFS = {
    "shoulder": ("shoulder_FE", "shoulder_ED", "shoulder_IE"),
    "elbow": ("elbow_EF", "elbow_VV", "elbow_PS"),
    "wrist": ("wrist_FE", "wrist_UR"),
}
DOF_TITLES = {
    "trunk_FB": "trunk forward/backward translation",
    "trunk_UD": "trunk upward/downward translation",
    "trunk_RL": "trunk right/left translation",
    "trunk_PA": "trunk posterior/anterior rotation",
    "trunk_LM": "trunk lateral/medial rotation",
    "trunk_LR": "trunk leftward/rightward rotation",
    "shoulder_FE": "shoulder horizontal flexion/extension",
    "shoulder_ED": "shoulder elevation/depression",
    "shoulder_IE": "shoulder internal/external rotation",
    "elbow_EF": "elbow extension/flexion",
    "elbow_VV": "elbow varus/valgus",
    "elbow_PS": "elbow pronation/supination",
    "wrist_FE": "wrist flexion/extension",
    "wrist_UR": "wrist ulnar/radial deviation",
}
# Which way each DOF is positive, and negative (jaxthrow.models).
SIGNS = {
    "trunk_FB": ("forward", "backward"),
    "trunk_UD": ("up", "down"),
    "trunk_RL": ("leftward", "rightward"),
    "trunk_PA": ("anterior tilt", "posterior tilt"),
    "trunk_LM": ("tilt to the throwing side", "tilt to the glove side"),
    "trunk_LR": ("leftward rotation", "rightward rotation"),
    "shoulder_FE": ("horizontal flexion", "horizontal extension"),
    "shoulder_ED": ("elevation", "depression"),
    "shoulder_IE": ("internal rotation", "external rotation"),
    "elbow_EF": ("flexion", "extension"),
    "elbow_VV": ("varus", "valgus"),
    "elbow_PS": ("pronation", "supination"),
    "wrist_FE": ("flexion", "extension"),
    "wrist_UR": ("ulnar deviation", "radial deviation"),
}
# Each joint moment's components (the proximal segment's axes) named by the anatomical motion that each resists
# or drives, positive way first: exact at the model's zero pose (jaxthrow.models: every body frame the world's,
# the arm abducted 90 deg in the frontal plane, long axes along -Y), and for the elbow at 90 deg of flexion.
MOMENT_AXES = {
    "shoulder": {"x": "adduction +", "y": "internal rotation +", "z": "horizontal flexion +"},
    "elbow": {"x": "supination + (at 90° flexion)", "y": "varus + (at 90° flexion)", "z": "flexion +"},
    "wrist": {"x": "ulnar deviation +", "y": "pronation +", "z": "flexion +"},
}


def sign_label(dof: str) -> str:
    """Which way ``dof`` is positive: ``"+ flexion, − extension"``."""
    pos, neg = SIGNS.get(dof, ("positive", "negative"))
    return f"+ {pos}, − {neg}"


# The line colours and styles of Hirashima et al. (2008), Fig. 4's caption.
SOURCE_STYLES = {
    "trunk_FB": ("#00b4d8", "-"),
    "trunk_UD": ("#00b4d8", ":"),
    "trunk_RL": ("#00b4d8", "--"),
    "trunk_LM": ("#d62ad6", "-"),
    "trunk_LR": ("#d62ad6", ":"),
    "trunk_PA": ("#d62ad6", "--"),
    "shoulder_IE": ("#e0301e", "-"),
    "shoulder_ED": ("#e0301e", ":"),
    "shoulder_FE": ("#e0301e", "--"),
    "elbow_EF": ("#2ca02c", "-"),
    "elbow_VV": ("#2ca02c", "-."),
    "elbow_PS": ("#2ca02c", ":"),
    "wrist_FE": ("#1f4fd8", ":"),
    "wrist_UR": ("#1f4fd8", "--"),
    "V": ("black", ":"),
    "g": ("black", "--"),
}
_COMPONENT_COLORS = ("#d62ad6", "#e0301e", "#2ca02c", "#1f4fd8")  # segment 0 trunk .. 3 hand
_COMPONENT_STYLES = {"A": ":", "B": "-", "Bg": "--", "C": "-."}
_MEASURED = {"color": "black", "lw": 2.0, "ls": "-", "zorder": 3}
_RELEASE = {"color": "0.35", "lw": 0.8, "ls": "-", "zorder": 0}
_WINDOW = {"color": "0.85", "zorder": -1, "lw": 0}
_LEGEND = {"fontsize": 8, "frameon": False, "handlelength": 2.6, "borderaxespad": 0.0}

STYLE = {
    "font.size": 9,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 8,
    "savefig.dpi": 150,
}


def _styled(fn):
    """Build the figure under :data:`STYLE`."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with mpl.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper


def is_translation(dof: str, ds=None) -> bool:
    """Whether ``dof`` is a prismatic DOF (m, m/s, N) rather than an angle: the results ``ds``'s ``dof_type`` (the
    model's joint types); without ``ds``, or for results saved before they held it, whether it is one of the
    13-DOF model's trunk translations (:data:`TRANSLATIONS`)."""
    if ds is not None and "dof_type" in ds.coords and dof in _str(ds["dof"].values):
        return str(ds["dof_type"].values[_str(ds["dof"].values).index(dof)]) == "prismatic"
    return dof in TRANSLATIONS


def source_label(source: str, ds=None) -> str:
    """Legend name of an induced-acceleration source: ``"τ shoulder IE"``, ``"F trunk FB"``, ``"V"``,
    ``"g"`` (gravity, as ``g`` everywhere), ``"elbow VV motion"`` (a DOF the IAA prescribes)."""
    if source in ("V", "g"):
        return source
    segment, name = source.split("_", 1)
    if source in PRESCRIBED_DOFS:
        return f"{segment} {name} motion"
    return f"{'F' if is_translation(source, ds) else 'τ'} {segment} {name}"


def component_label(component: str) -> str:
    """Mathtext name of a velocity-dependent component: ``"A0" -> "$A_{0}$"``, ``"Bg1" -> "$B_{g1}$"``."""
    return f"${component[0]}_{{{component[1:]}}}$"


def _component_style(component: str):
    return _COMPONENT_COLORS[int(component[-1])], _COMPONENT_STYLES[component[:-1]]


def _units(dof: str, ds=None):
    """Display scale and units of ``dof``'s (velocity, acceleration, generalized force) (:func:`is_translation`)."""
    if is_translation(dof, ds):
        return 1.0, ("m/s", "m/s$^2$", "N")
    return 180.0 / np.pi, ("deg/s", "deg/s$^2$", "N m")


def _power(*arrays) -> tuple[float, str]:
    """A factor ``10^-3k`` that brings the largest ``|value|`` below 1000, and its label prefix
    (``"10$^{3}$ "``), so that tick labels stay short and no offset text is needed."""
    peak = max((float(np.nanmax(np.abs(a))) for a in arrays if np.size(a)), default=0.0)
    k = int(np.floor(np.log10(peak) / 3)) if np.isfinite(peak) and peak >= 1000.0 else 0
    return 10.0 ** (-3 * k), (f"10$^{{{3 * k}}}$ " if k else "")


def _ms(ds: xr.Dataset):
    return 1e3 * np.asarray(ds["time"].values, dtype=float)


def _str(values) -> list[str]:
    return [str(v) for v in np.asarray(values)]


def analysis_window(ds: xr.Dataset, dof: str) -> tuple[float, float]:
    """The integration window (s) of ``contribution`` for ``dof``: from ``attrs["window_start_s"]``
    (default -0.2 s) to ``ds["window_end_s"].sel(dof=dof)`` where the Dataset has that variable, else to
    release, and for a trunk DOF to the time of its peak ``|qd|`` in that span."""
    t0 = float(ds.attrs.get("window_start_s", -0.2))
    if "window_end_s" in ds:
        return t0, float(ds["window_end_s"].sel(dof=dof))
    if dof not in TRUNK:
        return t0, 0.0
    t = np.asarray(ds["time"].values, dtype=float)
    qd = np.asarray(ds["qd"].sel(dof=dof).values, dtype=float)
    inside = (t >= t0) & (t <= 0.0)
    if not inside.any():
        return t0, 0.0
    k = np.flatnonzero(inside)[np.argmax(np.abs(qd[inside]))]
    return t0, float(t[k])


def _decorate_time(ax, ds, window=None):
    if window is not None:
        ax.axvspan(1e3 * window[0], 1e3 * window[1], **_WINDOW)
    ax.axvline(0.0, **_RELEASE)
    ax.axhline(0.0, color="0.6", lw=0.5, zorder=0)
    t = _ms(ds)
    ax.set_xlim(t[0], t[-1])


def _mark_release(ax):
    ax.annotate(
        "release",
        xy=(0.0, 1.0),
        xycoords=("data", "axes fraction"),
        xytext=(0, 1),
        textcoords="offset points",
        ha="center",
        va="bottom",
        fontsize=7,
        color="0.35",
    )


def _title(ds: xr.Dataset, what: str) -> str:
    trial = ds.attrs.get("trial", "")
    return f"{trial}: {what}" if trial else what


def _top(values: np.ndarray, names: list[str], n: int) -> list[str]:
    """The ``n`` names with the largest ``|values|``, in their original order."""
    keep = sorted(np.argsort(-np.abs(values), kind="stable")[: max(n, 0)])
    return [names[k] for k in keep]


def _bars(ax, names, values, labels, colors, xlabel, highlight=None):
    y = np.arange(len(names))
    ax.barh(y, values, color=colors, edgecolor="black", linewidth=0.4, height=0.7)
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.axvline(0.0, color="black", lw=0.6)
    ax.set_xlabel(xlabel)
    ax.tick_params(axis="y", length=0)
    if highlight is not None and highlight in names:
        ax.get_yticklabels()[names.index(highlight)].set_fontweight("bold")
    finite = np.abs(values[np.isfinite(values)])
    lim = 1.08 * float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    ax.set_xlim(-lim, lim)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=4, symmetric=True))
    ax.grid(axis="x", color="0.9", lw=0.5)
    ax.set_axisbelow(True)
    if not finite.size or finite.max() == 0:
        ax.text(
            0.5,
            0.5,
            "all zero (empty window?)",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=8,
            color="0.35",
            bbox={"facecolor": "white", "edgecolor": "none"},
        )


@_styled
def fig_dof(ds: xr.Dataset, dof: str, n_major: int = 4) -> Figure:
    """Hirashima et al. Figs. 4-9 for one DOF: (a) velocity, (b) measured acceleration and the
    ``n_major`` induced accelerations of largest ``|contribution|`` (the analysis window shaded),
    (c) the DOF's generalized force, (d) the time-integrated contributions of all 15 sources."""
    dofs = _str(ds["dof"].values)
    if dof not in dofs:
        raise ValueError(f"fig_dof: unknown dof {dof!r}; dofs: {', '.join(dofs)}")
    scale, (u_v, u_a, u_f) = _units(dof, ds)
    sources = _str(ds["source"].values)
    t = _ms(ds)
    window = analysis_window(ds, dof)
    contribution = scale * np.asarray(ds["contribution"].sel(dof=dof).values, dtype=float)
    induced = scale * np.asarray(ds["induced_acceleration"].sel(dof=dof).values, dtype=float)
    kind = "" if is_translation(dof, ds) else "angular "

    fig = Figure(figsize=(10.5, 7.2), layout="constrained")
    gs = fig.add_gridspec(3, 2, width_ratios=(2.3, 1.0))
    ax_v = fig.add_subplot(gs[0, 0])
    ax_a = fig.add_subplot(gs[1, 0], sharex=ax_v)
    ax_f = fig.add_subplot(gs[2, 0], sharex=ax_v)
    ax_d = fig.add_subplot(gs[:, 1])

    velocity = scale * np.asarray(ds["qd"].sel(dof=dof).values, dtype=float)
    fv, prefix_v = _power(velocity)
    ax_v.plot(t, fv * velocity, **_MEASURED)
    ax_v.set_title(f"(a) {kind}velocity", loc="left")
    sign = sign_label(dof)
    # long ones on two lines: no overlap in the column
    sign = sign.replace(", ", ",\n") if len(sign) > 24 else sign
    ax_v.set_ylabel(f"velocity ({prefix_v}{u_v})\n{sign}")
    _decorate_time(ax_v, ds)
    _mark_release(ax_v)

    measured = scale * np.asarray(ds["qdd"].sel(dof=dof).values, dtype=float)
    major = _top(contribution, sources, n_major)
    shown = induced[:, [sources.index(s) for s in major]]
    f, prefix = _power(measured, shown)
    ax_a.plot(t, f * measured, label="measured", **_MEASURED)
    for s, y in zip(major, shown.T):
        color, ls = SOURCE_STYLES.get(s, ("0.4", "-"))
        ax_a.plot(t, f * y, color=color, ls=ls, lw=1.4, label=source_label(s, ds))
    ax_a.set_title(f"(b) {kind}acceleration and its major contributors", loc="left")
    ax_a.set_ylabel(f"acceleration ({prefix}{u_a})\n{sign}")
    _decorate_time(ax_a, ds, window)
    ax_a.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), **_LEGEND)

    force = np.asarray(ds["tau"].sel(dof=dof).values, dtype=float)
    ff, prefix_f = _power(force)
    ax_f.plot(t, ff * force, **_MEASURED)
    ax_f.set_title(f"(c) {'force' if is_translation(dof, ds) else 'torque'}", loc="left")
    ax_f.set_ylabel(f"{'force' if is_translation(dof, ds) else 'torque'} ({prefix_f}{u_f})\n{sign}")
    ax_f.set_xlabel("time from ball release (ms)")
    _decorate_time(ax_f, ds)
    for ax in (ax_v, ax_a):
        ax.tick_params(labelbottom=False)

    colors = [SOURCE_STYLES.get(s, ("0.5", "-"))[0] for s in sources]
    _bars(
        ax_d,
        sources,
        contribution,
        [source_label(s, ds) for s in sources],
        colors,
        f"integrated acceleration ({u_v})\n{sign}\nnet {np.nansum(contribution):+.4g} = change in velocity",
        highlight=dof,
    )
    ax_d.set_title(f"(d) contributions, {1e3 * window[0]:.0f} to {1e3 * window[1]:.0f} ms", loc="left")
    fig.align_ylabels([ax_v, ax_a, ax_f])
    fig.suptitle(_title(ds, DOF_TITLES.get(dof, dof)), fontsize=11)
    return fig


@_styled
def fig_decomposition(
    ds: xr.Dataset, dofs=("shoulder_IE", "elbow_EF", "wrist_FE"), n_major: int = 4
) -> Figure:
    """Hirashima et al. Fig. 10: per DOF (one row), the accelerations induced by the velocity-dependent
    torque ``V`` (black) and its ``n_major`` largest kinematic components over time (window shaded), and
    the time integrals of all 15 components (``component_contribution``)."""
    known = _str(ds["dof"].values)
    for d in dofs:
        if d not in known:
            raise ValueError(f"fig_decomposition: unknown dof {d!r}; dofs: {', '.join(known)}")
    components = _str(ds["component"].values)
    t = _ms(ds)
    fig = Figure(figsize=(10.5, 2.5 * len(dofs) + 0.6), layout="constrained")
    gs = fig.add_gridspec(len(dofs), 2, width_ratios=(2.3, 1.0))
    first = None
    time_axes = []
    letters = "abcdefghijklmnopqrstuvwxyz"
    for i, dof in enumerate(dofs):
        scale, (u_v, u_a, _) = _units(dof, ds)
        window = analysis_window(ds, dof)
        ax = fig.add_subplot(gs[i, 0], sharex=first)
        first = first or ax
        bx = fig.add_subplot(gs[i, 1])
        acc = scale * np.asarray(ds["component_acceleration"].sel(dof=dof).values, dtype=float)
        integral = scale * np.asarray(ds["component_contribution"].sel(dof=dof).values, dtype=float)
        total = scale * np.asarray(ds["induced_acceleration"].sel(dof=dof, source="V").values, dtype=float)
        major = _top(integral, components, n_major)
        shown = acc[:, [components.index(c) for c in major]]
        f, prefix = _power(total, shown)
        ax.plot(t, f * total, color="black", lw=2.0, label="V (sum)")
        for c, y in zip(major, shown.T):
            color, ls = _component_style(c)
            ax.plot(t, f * y, color=color, ls=ls, lw=1.4, label=component_label(c))
        _decorate_time(ax, ds, window)
        ax.set_ylabel(f"acceleration ({prefix}{u_a})\n{sign_label(dof)}")
        time_axes.append(ax)
        ax.set_title(f"({letters[2 * i]}) {DOF_TITLES.get(dof, dof)}: acceleration induced by V", loc="left")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), **_LEGEND)
        if i == 0:
            _mark_release(ax)
        if i == len(dofs) - 1:
            ax.set_xlabel("time from ball release (ms)")
        else:
            ax.tick_params(labelbottom=False)
        _bars(
            bx,
            components,
            integral,
            [component_label(c) for c in components],
            [_component_style(c)[0] for c in components],
            f"integrated acceleration ({u_v})",
        )
        bx.tick_params(axis="y", labelsize=7.5)
        bx.set_title(
            f"({letters[2 * i + 1]}) contributions, {1e3 * window[0]:.0f} to {1e3 * window[1]:.0f} ms",
            loc="left",
        )
    fig.align_ylabels(time_axes)
    fig.suptitle(
        _title(ds, "components of the velocity-dependent torque's induced acceleration"), fontsize=11
    )
    return fig


@_styled
def fig_joint_torques(ds: xr.Dataset) -> Figure:
    """Liu & Gao Figs. 3-5: per joint (one column), the generalized torques ``tau`` of the joint's DOFs, each
    the joint moment about that DOF's anatomical axis, named with its positive direction (top), and the joint
    moment at the joint centre in the proximal segment's frame, its components named by the anatomical axis
    each is about (:data:`MOMENT_AXES`; bottom; with the elbow varus and shoulder internal-rotation moments)."""
    t = _ms(ds)
    joints = _str(ds["joint"].values)
    axes_names = _str(ds["axis"].values)
    fig = Figure(figsize=(11, 6.6), layout="constrained")
    axes = fig.subplots(2, len(joints), sharex=True, squeeze=False)
    extra = {
        "shoulder": ("shoulder_ir_moment", "internal rotation + (clinical)"),
        "elbow": ("elbow_varus_moment", "varus +, valgus − (clinical)"),
    }
    axis_styles = {"x": ("#e0301e", "-"), "y": ("#2ca02c", "-"), "z": ("#1f4fd8", "-")}
    for j, joint in enumerate(joints):
        top, bottom = axes[0, j], axes[1, j]
        for d in JOINT_DOFS.get(joint, ()):
            if d in ds["dof"].values:
                color, ls = SOURCE_STYLES[d]
                pos = SIGNS[d][0]
                top.plot(t, ds["tau"].sel(dof=d).values, color=color, ls=ls, lw=1.5, label=f"{pos} +")
        top.set_title(f"({'abc'[j]}) {joint}: torque per DOF", loc="left")
        moment = ds["joint_moment"].sel(joint=joint)
        for a in axes_names:
            color, ls = axis_styles.get(a, ("0.4", "-"))
            name = MOMENT_AXES.get(joint, {}).get(a, f"about {a}")
            bottom.plot(t, moment.sel(axis=a).values, color=color, ls=ls, lw=1.3, label=f"{name} ({a})")
        if joint in extra and extra[joint][0] in ds:
            bottom.plot(t, ds[extra[joint][0]].values, color="black", ls="--", lw=1.3, label=extra[joint][1])
        frame = {"shoulder": "trunk", "elbow": "upper-arm", "wrist": "forearm"}.get(joint, "proximal")
        bottom.set_title(f"({'def'[j]}) {joint}: joint moment, {frame} axes", loc="left")
        bottom.set_xlabel("time from ball release (ms)")
        for ax in (top, bottom):
            _decorate_time(ax, ds)
            ax.legend(loc="best", **{**_LEGEND, "fontsize": 7})
        if j == 0:
            top.set_ylabel("torque (N m)")
            bottom.set_ylabel("moment (N m)")
            _mark_release(top)
    fig.suptitle(_title(ds, "shoulder, elbow and wrist torques"), fontsize=11)
    return fig


@_styled
def fig_residuals(ds: xr.Dataset) -> Figure:
    """Inverse-kinematics fit: the mean residual per marker (mm, bars, with the maximum as a tick) and
    the residual of every marker over time; the fitted markers only, where the dataset has their weights."""
    if "marker_weight" in ds:
        ds = ds.isel(marker=np.flatnonzero(ds["marker_weight"].values > 0))
    r = ds["marker_residual_mm"]
    markers = _str(ds["marker"].values)
    values = np.asarray(r.transpose("time", "marker").values, dtype=float)
    with warnings.catch_warnings():  # a marker missing in every frame: NaN bar, no warning
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(values, axis=0)
        peak = np.nanmax(values, axis=0)
    # no repeats
    colors = mpl.colormaps["tab10" if len(markers) <= 10 else "tab20"](np.arange(len(markers)) % 20)
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    ax_m, ax_t = fig.subplots(1, 2, width_ratios=(1, 2.2))
    x = np.arange(len(markers))
    ax_m.bar(x, mean, color=colors, edgecolor="black", linewidth=0.4, width=0.7, label="mean")
    ax_m.plot(x, peak, ls="none", marker="_", markersize=12, color="black", label="maximum")
    ax_m.set_xticks(x, markers, rotation=30, ha="right")
    ax_m.set_ylabel("residual (mm)")
    top = float(np.max(peak[np.isfinite(peak)], initial=0.0)) or 1.0
    ax_m.set_ylim(0.0, 1.3 * top)
    ax_m.set_title("(a) residual per marker", loc="left")
    ax_m.legend(loc="upper center", ncol=2, **_LEGEND)
    t = _ms(ds)
    for k, m in enumerate(markers):
        ax_t.plot(t, values[:, k], color=colors[k], lw=1.1, label=m)
    _decorate_time(ax_t, ds)
    _mark_release(ax_t)
    ax_t.set_ylim(bottom=0.0)
    ax_t.set_xlabel("time from ball release (ms)")
    ax_t.set_ylabel("residual (mm)")
    ax_t.set_title("(b) residual over time", loc="left")
    ax_t.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), **_LEGEND)
    fig.suptitle(_title(ds, "inverse-kinematics marker residuals"), fontsize=11)
    return fig


def _jobs(ds: xr.Dataset, dofs):
    dofs = _str(ds["dof"].values) if dofs is None else list(dofs)
    jobs = [(f"dof_{d}", lambda d=d: fig_dof(ds, d)) for d in dofs]
    return jobs + [
        ("decomposition", lambda: fig_decomposition(ds)),
        ("joint_torques", lambda: fig_joint_torques(ds)),
        ("residuals", lambda: fig_residuals(ds)),
    ]


def figure_names(ds: xr.Dataset, dofs=None) -> list[str]:
    """The file stems :func:`save_figures` writes, in order: ``dof_<name>`` for each of ``dofs`` (default:
    every DOF of ``ds``), then ``decomposition``, ``joint_torques``, ``residuals``."""
    return [name for name, _ in _jobs(ds, dofs)]


def save_figures(ds: xr.Dataset, folder, fmt: str = "png", dofs=None, dpi: int = 150) -> list[Path]:
    """Write every figure of the trial into ``folder`` (created if missing) as ``<stem>.<fmt>``, the stems
    of :func:`figure_names` (``dofs`` default: every DOF of ``ds``). Each figure is dropped once
    written (they are not pyplot figures, so nothing stays open); returns the paths in that order."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in _jobs(ds, dofs):
        path = folder / f"{name}.{fmt}"
        with mpl.rc_context(STYLE):
            make().savefig(path, dpi=dpi)
        paths.append(path)
    return paths
