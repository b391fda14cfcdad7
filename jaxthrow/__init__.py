"""jaxthrow: differentiable biomechanics of overarm throwing, in JAX (float64 throughout)."""

import os

# XLA flags for this process (DESIGN.md: the package chooses them and says so), each unless XLA_FLAGS
# already names it; they take effect only if no JAX computation ran before jaxthrow was imported.
# Measured here with jax 0.10.2 on 2 cores, 13-DOF model, 100,000 states (benchmarks/dynamics.py):
# - with the CPU fusion emitters, the mass matrix (one fused loop, :mod:`jaxthrow._scalar`) did not finish
#   compiling in 8 minutes; without them it compiles in 2.5 s (before its inputs were lifted onto lanes,
#   RNEA ran 2.5 M frames/s against 2.1 M with them, and compiled in half the time);
# - XNNPACK/YNNPACK fusion of elementwise chains split the fused loops: forward dynamics ran 1.0 M
#   frames/s against 0.70 M with it (measured before the lanes).
for _flag, _value in (("xla_cpu_use_fusion_emitters", "false"), ("xla_cpu_experimental_ynn_fusion_type", "")):
    if _flag not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --{_flag}={_value}").strip()

import jax

jax.config.update("jax_enable_x64", True)

from . import _cache

if jax.config.jax_compilation_cache_dir is None:  # a second run does not compile (jaxthrow._cache)
    _cache.enable()

from .dynamics import (
    JointLoads,
    bias_terms,
    crba,
    forward_dynamics,
    joint_loads,
    mass_matrix_solve,
    rnea,
)
from .export import to_mjcf, to_urdf
from .kinematics import (
    BaseMotion,
    Kinematics,
    forward_kinematics,
    marker_positions,
    point_jacobian,
    segment_jacobian,
)
from .model import Joint, Model, Point, Segment
from . import bsip, ik, kane, models, signal, synthetic
from .ik import IKResult, inverse_kinematics
from .iaa import (
    VELOCITY_COMPONENT_NAMES,
    component_accelerations,
    induced_accelerations,
    velocity_components,
)
from .io import Trial, read_c3d
from .simulate import resimulate
from .config import Config, load_config
from .results import Results, load as load_results
from .pipeline import analyze, analyze_many, clinical_moments
from . import sensitivity
from . import cluster  # imports Dask only when used

__all__ = [
    "VELOCITY_COMPONENT_NAMES",
    "Config",
    "Results",
    "analyze",
    "analyze_many",
    "clinical_moments",
    "cluster",
    "component_accelerations",
    "induced_accelerations",
    "load_config",
    "load_results",
    "resimulate",
    "sensitivity",
    "synthetic",
    "velocity_components",
    "BaseMotion",
    "IKResult",
    "ik",
    "bsip",
    "kane",
    "Joint",
    "JointLoads",
    "Kinematics",
    "Model",
    "Point",
    "Trial",
    "Segment",
    "bias_terms",
    "crba",
    "forward_dynamics",
    "forward_kinematics",
    "inverse_kinematics",
    "joint_loads",
    "marker_positions",
    "mass_matrix_solve",
    "models",
    "point_jacobian",
    "read_c3d",
    "rnea",
    "segment_jacobian",
    "signal",
    "to_mjcf",
    "to_urdf",
]
