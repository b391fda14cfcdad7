"""jaxthrow: differentiable biomechanics of overarm throwing, in JAX (float64 throughout)."""

import os

# XLA's CPU fusion emitters recompute the joint chain inside each fused output (DESIGN.md, mujoco#2957):
# without them, measured here with jax 0.10.2 on 2 cores, RNEA runs ~1.35x faster, the analysis compiles
# ~2x faster and reverse-mode through forward dynamics ~5x faster. Set for this process unless XLA_FLAGS
# already names the flag; it takes effect only if no JAX computation ran before jaxthrow was imported.
if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from .dynamics import JointLoads, bias_terms, crba, forward_dynamics, joint_loads, rnea  # noqa: E402
from .export import to_mjcf, to_urdf  # noqa: E402
from .kinematics import (  # noqa: E402
    BaseMotion,
    Kinematics,
    forward_kinematics,
    marker_positions,
    point_jacobian,
    segment_jacobian,
)
from .model import Joint, Model, Point, Segment  # noqa: E402
from . import bsip, ik, kane, models, signal, synthetic  # noqa: E402
from .ik import IKResult, inverse_kinematics  # noqa: E402
from .iaa import (  # noqa: E402
    VELOCITY_COMPONENT_NAMES,
    component_accelerations,
    induced_accelerations,
    velocity_components,
)
from .io import Trial, read_c3d  # noqa: E402
from .simulate import resimulate  # noqa: E402
from .config import Config, load_config  # noqa: E402
from .results import Results, load as load_results  # noqa: E402
from .pipeline import analyze, analyze_many  # noqa: E402
from . import sensitivity  # noqa: E402

__all__ = [
    "VELOCITY_COMPONENT_NAMES",
    "Config",
    "Results",
    "analyze",
    "analyze_many",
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
    "models",
    "point_jacobian",
    "read_c3d",
    "rnea",
    "segment_jacobian",
    "signal",
    "to_mjcf",
    "to_urdf",
]
