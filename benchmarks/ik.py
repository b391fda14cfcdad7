"""Throughput of inverse kinematics on synthetic pitches, beside OpenSim's IK where it is installed.

Work: ``--trials`` (20) synthetic pitches (different trajectory seeds and noise seeds, 1 mm Gaussian noise
on the 7 virtual markers), ``--frames`` (700) frames each at 360 Hz, and the same markers resampled to
2000 Hz by a not-a-knot spline (~3900 frames each). Each trial gets its own subject model
(:func:`jaxthrow.models.hirashima2008_from_markers`) and start pose (:func:`jaxthrow.ik.initial_pose`);
:func:`jaxthrow.inverse_kinematics` runs ``jax.vmap``-ed over the trials in one jitted call. Compile time
(lower + compile) is reported apart from run time (median of ``--repeats`` runs), with the mean
Levenberg-Marquardt steps per frame, the fraction of frames converged and the marker residual.

OpenSim (``opensim`` Python package, which the project does not depend on): the same model, built through
the OpenSim API (one PinJoint / SliderJoint per DOF), and the same markers, solved frame by frame by
``InverseKinematicsSolver.track`` in a Python loop, in a subprocess run with ``--opensim-python``
(default ``$OPENSIM_PYTHON`` or ``/tmp/osvenv/bin/python``; it needs only numpy and opensim). Where that
interpreter or package is missing the script says so and measures jaxthrow alone.

    python benchmarks/ik.py [--trials 20] [--frames 700] [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import median_time

RATE_LOW, RATE_HIGH = 360.0, 2000.0
RELEASE_BEFORE_END_S = 0.25  # the throw's events lie within -0.3 .. +0.05 s of release


def make_trials(n, frames, noise_mm=1.0):
    """``n`` trials of ``frames`` frames at 360 Hz: markers ``(n, frames, 7, 3)``, time ``(frames,)``."""
    from jaxthrow.throwing.synthetic import sample_markers, synthetic_pitch

    duration = (frames + 2) / RATE_LOW
    X = []
    for i in range(n):
        pitch = synthetic_pitch(
            duration=duration,
            release_time=max(duration - RELEASE_BEFORE_END_S, 0.8 * duration),
            rate=RATE_LOW,
            seed=i,
        )
        trial = sample_markers(pitch, rate=RATE_LOW, noise_mm=noise_mm, seed=1000 + i)
        X.append(np.asarray(trial.markers[:frames]))
    t = np.arange(frames) / RATE_LOW
    return np.stack(X), t


def resample(X, t, rate):
    """Not-a-knot spline of each trial's markers on the grid ``t[0] + k / rate`` over the same span."""
    import jax

    from jaxthrow.analysis.signal import spline_eval, spline_fit

    tn = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate + 1e-9)) + 1) / rate
    f = jax.jit(jax.vmap(lambda x: spline_eval(spline_fit(t, x), tn)))
    return np.asarray(f(X)), tn


def subjects(X):
    """Per trial: the subject model (stacked over trials) and the start pose ``(n, 13)``."""
    import jax
    import jax.numpy as jnp

    from jaxthrow.analysis.ik import initial_pose
    from jaxthrow.throwing.models import HIRASHIMA_MARKERS, hirashima2008_from_markers

    models, q0 = [], []
    for x in X:
        m = hirashima2008_from_markers(dict(zip(HIRASHIMA_MARKERS, np.moveaxis(x, 1, 0))), 88.0)
        models.append(m)
        q0.append(initial_pose(m, dict(zip(m.marker_names, x[0]))))
    return jax.tree.map(lambda *a: jnp.stack(a), *models), np.stack(q0), models


def bench_jaxthrow(X, repeats):
    import jax
    import jax.numpy as jnp

    import jaxthrow as jt

    model, q0, _ = subjects(X)
    X, q0 = jnp.asarray(X), jnp.asarray(q0)
    f = jax.jit(jax.vmap(lambda m, x, q: jt.inverse_kinematics(m, x, q0=q)))
    t = time.perf_counter()
    compiled = f.lower(model, X, q0).compile()
    tc = time.perf_counter() - t
    t = time.perf_counter()
    r = jax.block_until_ready(compiled(model, X, q0))
    first = time.perf_counter() - t
    dt = median_time(lambda: jax.block_until_ready(compiled(model, X, q0)), repeats) if repeats > 1 else first
    it = np.asarray(r.iterations)
    e = np.asarray(r.residual_mm)
    return {
        "frames": int(it.size),
        "fps": it.size / dt,
        "run_s": dt,
        "compile_s": tc,
        "iters": float(it.mean()),
        "iters_batch": float(it.max(axis=0).mean()),
        "converged": float(np.asarray(r.converged).mean()),
        "resid_mm": float(np.sqrt(np.mean(e**2))),
        "resid_per_trial": np.sqrt(np.mean(e**2, axis=(1, 2))),
        "q": np.asarray(r.q),
    }


# ---- OpenSim (runs in its own interpreter: numpy and opensim only) ---------------------------------------


def _xyz_euler(R):
    """Body-fixed X-Y-Z angles ``(a, b, c)`` with ``R = Rx(a) Ry(b) Rz(c)`` (OpenSim's frame orientation)."""
    b = np.arcsin(np.clip(R[0, 2], -1.0, 1.0))
    return np.array([np.arctan2(-R[1, 2], R[2, 2]), b, np.arctan2(-R[0, 1], R[0, 0])])


def _align(a, e):
    """A rotation ``Ra`` with ``Ra e = a`` (unit vectors)."""
    a, e = a / np.linalg.norm(a), e / np.linalg.norm(e)
    v, c = np.cross(e, a), float(e @ a)
    if c < -1 + 1e-12:
        p = np.eye(3)[np.argmin(np.abs(e))]
        u = np.cross(e, p) / np.linalg.norm(np.cross(e, p))
        return 2 * np.outer(u, u) - np.eye(3)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def _osim_model(spec):
    """The jaxthrow chain in OpenSim: per DOF an offset frame on the parent at ``(p0, R0 Ra)`` and one on
    the child at ``(0, Ra)`` with ``Ra`` turning the joint's own axis (Z of a PinJoint, X of a SliderJoint)
    onto ``a``, so that the child sits at ``(p0 + R0 a q, R0 Rot(a, q))`` as in jaxthrow."""
    import opensim as osim

    m = osim.Model()
    m.setName("jaxthrow")
    bodies = []
    for i, name in enumerate(spec["dof_names"]):
        b = osim.Body(f"{name}_link", 1.0, osim.Vec3(0), osim.Inertia(1e-3, 1e-3, 1e-3))
        parent = m.getGround() if spec["parents"][i] < 0 else bodies[spec["parents"][i]]
        slider = spec["joint_types"][i] == "prismatic"
        Ra = _align(np.asarray(spec["axis"][i]), np.eye(3)[0 if slider else 2])
        po = _xyz_euler(np.asarray(spec["rotation"][i]) @ Ra)
        co = _xyz_euler(Ra)
        J = osim.SliderJoint if slider else osim.PinJoint
        j = J(name, parent, osim.Vec3(*spec["position"][i]), osim.Vec3(*po), b, osim.Vec3(0), osim.Vec3(*co))
        c = j.updCoordinate()
        c.setName(name)
        c.setRangeMin(-1e3)
        c.setRangeMax(1e3)
        c.set_clamped(False)
        m.addBody(b)
        m.addJoint(j)
        bodies.append(b)
    for name, bi, off in zip(spec["marker_names"], spec["marker_body"], spec["marker_offset"]):
        m.addMarker(osim.Marker(name, bodies[bi], osim.Vec3(*off)))
    m.finalizeConnections()
    return m


def opensim_worker(path):
    """Solve IK of every trial in the ``.npz`` at ``path`` with OpenSim; print one JSON line."""
    import opensim as osim

    d = np.load(path)
    specs = json.loads(str(d["specs"]))
    X, t, Qref, accuracy = d["X"], d["t"], d["Qref"], float(d["accuracy"])
    names = list(specs[0]["marker_names"])
    run_s = build_s = 0.0
    frames, errs, qerr, check = 0, [], [], 0.0
    for k, spec in enumerate(specs):
        t0 = time.perf_counter()
        model = _osim_model(spec)
        state = model.initSystem()
        coords = [model.getCoordinateSet().get(n) for n in spec["dof_names"]]
        # Marker placement check at jaxthrow's solution of frame 0.
        for c, v in zip(coords, Qref[k, 0]):
            c.setValue(state, float(v), False)
        model.realizePosition(state)
        ms = model.getMarkerSet()
        x0 = np.array([ms.get(n).getLocationInGround(state).to_numpy() for n in names])
        check = max(check, float(np.abs(x0 - np.asarray(spec["xref"])).max()))
        table = osim.TimeSeriesTableVec3()
        table.setColumnLabels(names)
        for i, tt in enumerate(t):
            row = osim.RowVectorVec3(len(names))
            for j in range(len(names)):
                row[j] = osim.Vec3(*X[k, i, j])
            table.appendRow(float(tt), row)
        weights = osim.SetMarkerWeights()
        for n in names:
            weights.cloneAndAppend(osim.MarkerWeight(n, 1.0))
        mref = osim.MarkersReference(table, weights)
        solver = osim.InverseKinematicsSolver(model, mref, osim.SimTKArrayCoordinateReference())
        solver.setAccuracy(accuracy)
        for c, v in zip(coords, spec["q0"]):
            c.setValue(state, float(v), False)
        state.setTime(float(t[0]))
        solver.assemble(state)
        build_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        Q = np.empty((len(t), len(coords)))
        for i, tt in enumerate(t):
            state.setTime(float(tt))
            solver.track(state)
            Q[i] = [c.getValue(state) for c in coords]
        run_s += time.perf_counter() - t0
        for i in range(len(t)):  # residuals, outside the timing
            for c, v in zip(coords, Q[i]):
                c.setValue(state, float(v), False)
            model.realizePosition(state)
            x = np.array([ms.get(n).getLocationInGround(state).to_numpy() for n in names])
            errs.append(np.linalg.norm(x - X[k, i], axis=1))
        frames += len(t)
        qerr.append(float(np.abs(Q - Qref[k]).max()))
    e = 1e3 * np.asarray(errs)
    print(
        json.dumps(
            {
                "frames": frames,
                "fps": frames / run_s,
                "run_s": run_s,
                "build_s": build_s,
                "resid_mm": float(np.sqrt(np.mean(e**2))),
                "q_vs_jaxthrow": float(max(qerr)),
                "marker_check_m": check,
                "version": osim.__version__,
            }
        )
    )


def bench_opensim(python, X, t, q_ref, accuracy, trials):
    """OpenSim on the first ``trials`` trials (a dict, or a string saying why it was not measured)."""
    if not python or not Path(python).exists():
        return f"OpenSim IK not measured: no interpreter with opensim at {python!r} (set --opensim-python)"
    probe = subprocess.run(
        [python, "-c", "import opensim, numpy; print(opensim.__version__)"],
        check=False,
        capture_output=True,
        text=True,
    )
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or [""])[-1]
        return f"OpenSim IK not measured: `import opensim` fails in {python}: {last}"
    import jaxthrow as jt

    _, _, models = subjects(X[:trials])
    specs = []
    for k, m in enumerate(models):
        arr = {
            a: np.asarray(getattr(m, a)).tolist() for a in ("joint_position", "joint_rotation", "joint_axis")
        }
        specs.append(
            {
                "dof_names": list(m.dof_names),
                "parents": list(m.parents),
                "joint_types": list(m.joint_types),
                "position": arr["joint_position"],
                "rotation": arr["joint_rotation"],
                "axis": arr["joint_axis"],
                "marker_names": list(m.marker_names),
                "marker_body": list(m.marker_body),
                "marker_offset": np.asarray(m.marker_offset).tolist(),
                "q0": q_ref[k, 0].tolist(),
                "xref": np.asarray(jt.marker_positions(m, q_ref[k, 0])).tolist(),
            }
        )
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "work.npz")
        np.savez(path, specs=json.dumps(specs), X=X[:trials], t=t, Qref=q_ref[:trials], accuracy=accuracy)
        res = subprocess.run(
            [python, __file__, "--opensim-worker", path], check=False, capture_output=True, text=True
        )
    if res.returncode != 0:
        return f"OpenSim IK failed: {res.stderr.strip()[-600:]}"
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--frames", type=int, default=700, help="frames per trial at 360 Hz")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="2 trials, 1 repeat, OpenSim on 1 trial")
    ap.add_argument("--opensim-python", default=os.environ.get("OPENSIM_PYTHON", "/tmp/osvenv/bin/python"))
    ap.add_argument("--opensim-trials", type=int, default=5, help="trials for OpenSim (the first ones)")
    ap.add_argument("--opensim-accuracy", type=float, default=1e-8)
    ap.add_argument("--opensim-worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.opensim_worker:
        opensim_worker(args.opensim_worker)
        return 0
    if args.quick:
        args.trials, args.repeats = 2, 1
        args.opensim_trials = 1
    os_trials = min(args.trials, args.opensim_trials)

    import jax

    X_low, t_low = make_trials(args.trials, args.frames)
    X_high, t_high = resample(X_low, t_low, RATE_HIGH)
    print(
        f"IK, 13-DOF model, 7 markers, 1 mm noise, {args.trials} trials, float64, jax {jax.__version__}, "
        f"{os.cpu_count()} cores; run time: median of {args.repeats}"
    )
    rows = []
    for label, X, t in (
        (f"{RATE_LOW:.0f} Hz", X_low, t_low),
        (f"{RATE_HIGH:.0f} Hz (spline)", X_high, t_high),
    ):
        r = bench_jaxthrow(X, args.repeats)
        o = bench_opensim(args.opensim_python, X, t, r["q"], args.opensim_accuracy, os_trials)
        rows.append((label, X.shape[1], r, o))

    print(
        f"\n{'grid':<18}{'frames/trial':>13}{'frames/s':>11}{'run s':>8}{'compile s':>10}"
        f"{'LM steps/frame':>15}{'(batch max)':>12}{'converged':>10}{'rms mm':>8}"
    )
    for label, T, r, _ in rows:
        print(
            f"{label:<18}{T:>13}{r['fps']:>11,.0f}{r['run_s']:>8.2f}{r['compile_s']:>10.2f}"
            f"{r['iters']:>15.2f}{r['iters_batch']:>12.2f}{r['converged']:>10.3f}{r['resid_mm']:>8.3f}"
        )
    print("  (batch max: the vmapped while_loop runs each frame until every trial's fit has stopped)")
    for label, _, r, o in rows:
        if isinstance(o, str):
            print(f"-- {label}: {o}")
            continue
        print(
            f"-- OpenSim {o['version']} IK ({label}, {o['frames']:,} frames, InverseKinematicsSolver.track in a "
            f"Python loop, accuracy {args.opensim_accuracy:g}): {o['fps']:,.0f} frames/s, "
            f"set-up {o['build_s']:.2f} s, "
            f"rms {o['resid_mm']:.3f} mm (jaxthrow on these trials "
            f"{np.sqrt(np.mean(r['resid_per_trial'][:os_trials] ** 2)):.3f}), "
            f"max |q - q_jaxthrow| {o['q_vs_jaxthrow']:.2e}, "
            f"marker placement check {o['marker_check_m']:.1e} m; jaxthrow / OpenSim = {r['fps'] / o['fps']:.2f}x"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
