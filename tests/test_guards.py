"""Run-time checks collected as flags (jaxthrow._guards): the pipeline's compiled programs hold no host callback
(so JAX's persistent compilation cache stores them), and every check still reaches the user with its message."""

import os
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxthrow as jt
from jaxthrow.analysis import pipeline
from jaxthrow.analysis.config import Config
from jaxthrow.io import bundled_trials
from jaxthrow.rbd import _cache, _guards
from jaxthrow.rbd import dynamics as dyn
from jaxthrow.throwing.models import release_ball


def callbacks(fn, *args):
    """The names of the host-callback primitives in ``fn``'s jaxpr (nested jaxprs included)."""
    return [w for w in str(jax.make_jaxpr(fn)(*args)).split() if "callback" in w]


def collected(fn):
    def f(*args):
        with _guards.collect() as flags:
            out = fn(*args)
            return out, flags()

    return f


def test_collected_checks_are_flags_not_callbacks():
    x = np.sin(np.linspace(0.0, 3.0, 50))[:, None] * np.ones((1, 3))
    filt = collected(lambda x: jt.signal.filtfilt(x, 10.0, 100.0))
    assert callbacks(filt, x) == []
    assert callbacks(lambda x: jt.signal.filtfilt(x, 10.0, 100.0), x)  # a direct call keeps its eqx.error_if
    out, flags = jax.jit(filt)(x)
    np.testing.assert_allclose(out, jt.signal.filtfilt(x, 10.0, 100.0))
    assert flags.failed() is None
    bad = x.copy()
    bad[3, 1] = np.nan
    _, flags = jax.jit(filt)(bad)
    with pytest.raises(ValueError, match="^trial.c3d: filtfilt: x contains NaN$"):
        flags.raise_any("trial.c3d")


def test_collected_under_vmap_and_branched():
    t = np.linspace(0.0, 1.0, 8)
    f = jax.jit(jax.vmap(collected(lambda t, y: jt.signal.spline_fit(t, y).c)))
    ts = np.stack([t, t])
    ts[1, 5] = ts[1, 4]
    _, flags = f(ts, np.ones((2, 8)))
    assert (
        flags.failed()
        == "spline_fit: t must be strictly increasing; first bad index 5 (t[5] is not greater than t[4])"
    )
    X = np.zeros((2, 3, 7, 3))
    X[0, 1, 2, 0] = np.nan
    model = jt.models.hirashima2008()
    q0 = np.zeros((2, 3, 13))
    g = jax.jit(jax.vmap(collected(lambda X, q0: jt.inverse_kinematics(model, X, q0=q0, iterations=2).q)))
    _, flags = g(X, q0)
    assert flags.failed() == "inverse_kinematics: markers contain NaN (fill or drop gaps first)"


def test_structure_checked_once_as_a_flag(rng):
    """assume_structure(known, models=...) within a collection: the models checked once, a flag, no callback;
    the same values as the per-call checked path; a model that disagrees: the flag's message (and NaN)."""
    base = jt.models.hirashima2008()
    models = [eqx.tree_at(lambda m: m.segment_mass, base, base.segment_mass * s) for s in (0.8, 1.0, 1.3)]
    known = dyn.common_structure([m for b in models for m in (b, release_ball(b))])
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *models)
    q, qd, qdd = rng.normal(size=(3, 13))

    def f(m):
        with _guards.collect() as flags, dyn.assume_structure(known, models=(m, release_ball(m))):
            tau = jt.rnea(release_ball(m, qd[0] > 0), q, qd, qdd)
            return (tau, jt.iaa.induced_and_component_accelerations(m, q, qd, tau)[0]), flags()

    assert callbacks(jax.vmap(f), stacked) == []
    (tau, _), flags = jax.jit(jax.vmap(f))(stacked)
    assert flags.failed() is None
    np.testing.assert_allclose(
        tau,
        jax.vmap(lambda m: jt.rnea(release_ball(m, qd[0] > 0), q, qd, qdd))(stacked),
        rtol=1e-12,
        atol=1e-12,
    )
    tilted = eqx.tree_at(lambda m: m.joint_axis, base, base.joint_axis.at[5].set(jnp.array([0.0, 0.6, 0.8])))
    (tau, _), flags = jax.jit(f)(tilted)
    with pytest.raises(
        ValueError, match="^x.c3d: assume_structure: the model's numbers differ from the structure"
    ):
        flags.raise_any("x.c3d")
    assert np.isnan(tau).all()  # the per-call backstop


def test_pipeline_programs_hold_no_callback():
    """The filter, the splines and stages 6-8 (``pipeline._batch``) of a bundled pitch (default configuration)
    are traced with their checks as flags: no host callback, so JAX's persistent cache stores them."""
    config = Config()
    trial = jt.read_c3d(bundled_trials()[0])
    p = pipeline.prepare(trial, config)
    fs, X, t = float(trial.rate), np.asarray(p.markers[:300, :7]), np.arange(300) / 360.0
    assert callbacks(lambda X: pipeline._filtered(X, None, fs, tuple(config.fc_grid(fs)), 2), X) == []
    assert callbacks(lambda X: pipeline._resampled(t, X, t[5:-5]), X) == []
    known = dyn.common_structure([p.model, release_ball(p.model)])
    stacked = jax.tree.map(lambda x: x[None], p.model)
    args = [jnp.asarray(a)[None] for a in (p.markers, p.q0, p.weights, p.cutoff_hz)]
    static = pipeline._statics(config)
    assert callbacks(lambda m, *a: pipeline._batch(m, *a, static, known), stacked, *args) == []
    markers = np.array(p.markers)
    markers[10, 8, 1] = np.nan  # the inputs are checked at the boundary, trial by trial, with IK's own checks
    with pytest.raises(ValueError, match=f"^{trial.path}: inverse_kinematics: markers contain NaN"):
        pipeline.run_prepared([p._replace(markers=markers)], config)


_EXPORT = """
import numpy as np, jax.numpy as jnp
from jaxthrow.rbd import _cache
traced = []
def fn(x):
    traced.append(1)
    return (jnp.sin(x) * 2,), {"messages": [["a", "b"]]}
out, meta = _cache.exported("test", fn, [np.ones(3)], key="k")(np.ones(3))
print(len(traced), meta["messages"], round(float(out[0][0]), 6))
"""


def test_exported_program_kept_across_processes(tmp_path):
    """_cache.exported: traced once, serialized into the cache folder's exported/; a later process loads it
    without tracing; a file it cannot read is traced afresh and replaced."""
    env = dict(os.environ, JAXTHROW_CACHE_DIR=str(tmp_path))

    def run():
        return subprocess.run(
            [sys.executable, "-c", _EXPORT], env=env, capture_output=True, text=True, check=True
        ).stdout

    value = round(2 * np.sin(1.0), 6)
    assert run().split("]]")[0] == "1 [['a', 'b'"
    assert run().strip() == f"0 [['a', 'b']] {value}"
    (file,) = (tmp_path / _cache.EXPORTED).glob("test-*.bin")
    file.write_bytes(b"not a program")
    assert run().strip() == f"1 [['a', 'b']] {value}"
    assert file.read_bytes() != b"not a program"
