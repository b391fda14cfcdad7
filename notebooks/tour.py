# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A guided tour of jaxthrow
#
# This notebook walks one real fastball from the bundled Driveline OpenBiomechanics pitches through the
# whole analysis of Hirashima et al. (2008): markers, filtering, inverse kinematics, inverse dynamics,
# induced accelerations, the decomposition of the velocity-dependent torque, forward re-simulation, and
# finally a gradient that only a differentiable pipeline gives for free: how the hand's speed at
# release changes with the forearm's mass.
#
# It runs top to bottom in about two minutes on two CPU cores (most of it is compiling the analysis once).
# The test suite executes it as a script (`tests/test_notebook.py`), so every cell here is known to work.
#
# Units are SI throughout (m, s, kg, rad, N, N m); time is in seconds from ball release (0). The model
# frame is Z up, X toward the target, Y to the thrower's left; a left-hander is mirrored into a
# right-hander.

# %%
import os
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

import jaxthrow as jt
import jaxthrow.io
from jaxthrow import plots

OUT = Path(os.environ["TOUR_OUT"]) if "TOUR_OUT" in os.environ else None  # where the script run saves figures


def show(fig: Figure, name: str) -> Figure:
    """Return the figure (a notebook displays it); save it too when ``TOUR_OUT`` names a folder."""
    if OUT is not None:
        OUT.mkdir(parents=True, exist_ok=True)
        fig.savefig(OUT / f"{name}.png", dpi=80)
    return fig


# %% [markdown]
# ## 1. Load a pitch
#
# `jaxthrow.io.bundled_trials()` lists the three bundled C3D files; `jt.read_c3d` reads one into a
# `Trial`: the lab's marker trajectories `(T, 3)` in metres, the sampling rate and the metadata
# (body mass, pitch speed, ...).

# %%
path = jaxthrow.io.bundled_trials()[0]
trial = jt.read_c3d(path)
print(
    f"{path.name}: {trial.n_frames} frames at {trial.rate:g} Hz, {len(trial.labels)} markers, "
    f"body mass {trial.body_mass:.1f} kg, pitch speed {trial.metadata.get('pitch_speed_mph')} mph"
)

# %% [markdown]
# ## 2. Map the lab's markers to the model's
#
# The 13-DOF model of Hirashima et al. needs seven virtual markers: two on the trunk (`T-LOW`, `T-UP`), the
# shoulder, elbow and wrist joint centres (`SHO`, `ELB`, `WR-R`, `WR-U`) and the hand (`MP`: in the paper the
# third metacarpophalangeal joint; Driveline's hand marker `RFIN`, near the 2nd metacarpal head, stands in for
# it). A mapping file (TOML) says how each is made from the lab's markers, and how the lab's axes turn into the
# model's; `"driveline"` is bundled. The throwing arm is detected from the faster wrist.

# %%
vm = jt.mapping.map_markers(trial)
print(vm.handedness, {name: x.shape for name, x in vm.markers.items()})

# %% [markdown]
# ## 3. How much to filter: Winter's residual analysis
#
# Each virtual marker is low-passed by a zero-lag Butterworth filter (`jt.signal.filtfilt`) at its own
# cutoff. The cutoff comes from Winter's residual analysis: the rms residual `R(fc)` between the marker and
# its filtered self falls steeply while the filter removes signal and linearly once only noise is left; the
# line fitted to the linear part meets 0 Hz at the noise level, and the cutoff is where `R` first comes
# down to it. Here for the hand marker, with the grid the pipeline uses (1 Hz to a quarter of the rate; the
# residual on a log scale).

# %%
config = jt.Config()
fs = trial.rate
ra = jt.signal.residual_cutoff(vm.markers["MP"], fs, np.asarray(config.fc_grid(fs)), config.order)
print(f"MP: cutoff {float(ra.cutoff):.1f} Hz, noise level {1e3 * float(ra.noise_level):.2f} mm")

fig = Figure(figsize=(5.5, 3.2), layout="constrained")
ax = fig.add_subplot()
fc = np.asarray(ra.fc_grid)
ax.plot(fc, 1e3 * np.asarray(ra.residuals), "k-", label="R(fc)")
ax.plot(fc, 1e3 * (float(ra.noise_level) + float(ra.noise_slope) * fc), "k--", lw=0.8, label="noise line")
ax.axhline(1e3 * float(ra.noise_level), color="0.6", lw=0.8)
ax.axvline(float(ra.cutoff), color="C3", label=f"cutoff {float(ra.cutoff):.1f} Hz")
ax.set(
    xlabel="cutoff frequency (Hz)",
    ylabel="rms residual (mm)",
    yscale="log",
    title="Residual analysis, MP marker",
)
ax.legend(frameon=False)
show(fig, "residual_analysis")

# %% [markdown]
# ## 4. The whole analysis in one call
#
# `jt.analyze(trial, config)` runs the pipeline: filter each marker at its residual cutoff, find release
# (the hand's peak speed plus 7 ms), resample onto a 2000 Hz grid from -250 to +50 ms, build the subject's
# model from the markers and the body-segment parameter tables, fit inverse kinematics at every frame,
# and compute the generalized forces `tau = M(q) qdd - V(q, qd) - g(q)`, the induced accelerations
# `M^-1 tau_j`, `M^-1 V`, `M^-1 g`, the 15 components of `V`, their integrals and a forward
# re-simulation. Every choice is a field of `jt.Config` (and a key of its TOML file).
#
# The result is a `Results` with one labelled `xarray.Dataset` per trial and a summary row.

# %%
results = jt.analyze(trial, config)
ds = results[0]
row = results.summary[0]
print(
    f"release hand speed {row['release_hand_speed_m_s']:.1f} m/s; peak elbow extension velocity "
    f"{row['elbow_extension_velocity_peak_deg_s']:.0f} deg/s; peak elbow varus moment "
    f"{row['elbow_varus_moment_peak_Nm']:.0f} N m"
)
ds  # noqa: B018 (a notebook displays the last expression)

# %% [markdown]
# ## 5. Inverse kinematics: how well does the model fit the markers?
#
# The rigid 13-DOF model cannot follow every marker exactly; the residual is each model marker's distance
# from its measurement (`marker_residual_mm`, time x marker). With the Driveline mapping the IK fits its lab
# markers (weight > 0; the residual figure shows those); the seven virtual markers are measured but not fitted,
# and their residual, about a centimetre at SHO and ELB (13-14 mm on this pitch), is how far the calibrated
# joint centres lie from the mapping's rules (the acromion moved down a fixed fraction, the mid-epicondyles),
# not a misfit. The trunk is one rigid segment from the pelvis to the neck, so its markers fit only to a
# centimetre or two. A marker far worse than its neighbours points at a mapping or a marker-placement problem.

# %%
mean = ds.marker_residual_mm.mean("time")
print("mean residual (mm):", {str(k): round(float(v), 1) for k, v in zip(ds.marker.values, mean.values)})
assert float(ds.ik_converged.mean()) > 0.9
show(plots.fig_residuals(ds), "residuals")

# %% [markdown]
# ## 6. Torques and induced accelerations of one DOF
#
# `fig_dof` is Figs. 4-9 of Hirashima et al. for one DOF: (a) its velocity, (b) its measured acceleration
# and the accelerations induced by each source (the 13 generalized forces, `V` and gravity), which sum to
# it, and (c) their integrals over the window: each source's contribution to the velocity at release.
# Elbow extension is negative `elbow_EF` (flexion positive).

# %%
c = ds.contribution.sel(dof="elbow_EF")
top = np.argsort(-np.abs(c.values))[:3]
print(
    "elbow_EF velocity contributions (deg/s):",
    {str(c.source.values[k]): round(float(np.degrees(c.values[k]))) for k in top},
)
show(plots.fig_dof(ds, "elbow_EF"), "dof_elbow_EF")

# %% [markdown]
# The generalized torques themselves, per joint (Liu & Gao's Figs. 3-5):

# %%
show(plots.fig_joint_torques(ds), "joint_torques")

# %% [markdown]
# ## 7. The decomposition of the velocity-dependent torque
#
# `V` is not one force: Hirashima et al. split it into 15 kinematic components (`A0 .. C3`, Eqs. 6-7), each
# a product of segment angular velocities, and ask which of them drives the distal joints. `fig_decomposition`
# is their Fig. 10.

# %%
show(plots.fig_decomposition(ds), "decomposition")

# %% [markdown]
# ## 8. Re-simulation: closing the loop
#
# Integrating the equations of motion forward under the inverse-dynamics forces, from -150 ms to release,
# must land on the IK pose; the distance of each re-simulated marker from the IK one at release checks the
# whole inverse pipeline (Table 2 of Hirashima et al.).

# %%
err = ds.resimulation_error_mm
print(
    "re-simulation error at release (mm):",
    {str(k): f"{float(v):.1e}" for k, v in zip(ds.marker.values, err.values)},
)
assert float(err.max()) < 1.0

# %% [markdown]
# ## 9. One gradient: release hand speed with respect to forearm mass
#
# Everything above is JAX, so derivatives come through any of it. Here is a question the inverse analysis
# cannot answer by itself: *with the same joint torques, how much faster or slower would the hand be at
# release if the forearm were heavier?* We re-simulate with `jt.resimulate` from the pitch's own state and
# torques, take the hand (`MP`) speed at the end as `|J(q) qd|` (a `jax.jvp` of the marker position along
# `qd`), and differentiate with `jax.grad` with respect to a scale factor `s` on the forearm's mass
# (its inertia about its centre of mass held fixed).
#
# The model is the subject's, from `jaxthrow.pipeline.prepare` (stages 1-5 of the pipeline), with the ball in
# the hand. The torques are the analysis's, `ds.tau`, on its 2000 Hz grid; its sample at release was computed
# with the ball already gone, so we replace it by the ball-in-hand value from `jt.rnea` (the limit from
# inside the window). The window is the pipeline's re-simulation window, the last 150 ms before release
# (`config.resimulation_start_s`, 600 RK4 steps of 0.25 ms); the reverse-mode gradient through it compiles in
# about 20 s. Fixed torques make this a sensitivity of the equations of motion, not a prediction of how a
# thrower with a heavier forearm would throw (who would use different torques).

# %%
model = jt.pipeline.prepare(trial, config).model
t_start = config.resimulation_start_s
window = (ds.time.values >= t_start - 1e-9) & (ds.time.values <= 1e-9)
t = ds.time.values[window]
q, qd, qdd = (ds[k].values[window] for k in ("q", "qd", "qdd"))
tau = ds.tau.values[window].copy()
tau[-1] = np.asarray(jt.rnea(model, q[-1], qd[-1], qdd[-1]))
forearm = model.segment_index("forearm")
mp = model.marker_index("MP")


def release_speed(s):
    """Hand speed (m/s) at release, re-simulated with the forearm's mass scaled by ``s``."""
    m = eqx.tree_at(lambda m: m.segment_mass, model, model.segment_mass.at[forearm].multiply(s))
    sim = jt.resimulate(m, t, tau, q[0], qd[0], t_start=t_start, t_end=0.0)
    v = jax.jvp(lambda q: jt.marker_positions(m, q)[mp], (sim.q[-1],), (sim.qd[-1],))[1]
    return jnp.linalg.norm(v)


speed, dspeed = jax.jit(jax.value_and_grad(release_speed))(1.0)
print(
    f"re-simulated release speed {float(speed):.3f} m/s (analysis: {float(ds.hand_speed.sel(time=0.0)):.3f})"
)
print(
    f"d speed / d s = {float(dspeed):+.4f} m/s per unit scale, i.e. "
    f"{float(dspeed) / float(model.segment_mass[forearm]):+.4f} m/s per kg of forearm"
)

# %% [markdown]
# Check it against a central finite difference of the forward simulation:

# %%
f = jax.jit(release_speed)
h = 1e-4
fd = (float(f(1.0 + h)) - float(f(1.0 - h))) / (2 * h)
print(
    f"grad {float(dspeed):+.8f}, central difference {fd:+.8f}, relative difference "
    f"{abs(float(dspeed) - fd) / abs(fd):.1e}"
)
assert abs(float(speed) - float(ds.hand_speed.sel(time=0.0))) < 0.05 * float(speed)
assert abs(float(dspeed) - fd) <= 1e-5 * abs(fd)

# %% [markdown]
# ## Where next
#
# - `jaxthrow analyze my_pitch.c3d --out results/` does all of this from the command line, and
#   `jaxthrow report results/` writes every figure and a report; `jt.analyze_many` runs many trials at once.
# - Another lab's marker set: write a mapping TOML (see `jaxthrow/data/mappings/driveline.toml`) and pass
#   `jt.Config(mapping="my_lab.toml")`.
# - `docs/api.md` lists the public API with its equations, shapes and frames.

# %%
if OUT is not None:
    import json

    (OUT / "tour.json").write_text(
        json.dumps(
            {
                "release_speed_m_s": float(speed),
                "grad": float(dspeed),
                "fd": fd,
                "cutoff_MP_hz": float(ra.cutoff),
                "resimulation_error_max_mm": float(err.max()),
            }
        )
    )
