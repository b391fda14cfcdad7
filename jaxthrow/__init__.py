"""jaxthrow: differentiable biomechanics of overarm throwing, in JAX (float64 throughout)."""

import importlib
import importlib.util
import os
import sys

# XLA flags for this process (DESIGN.md: the package chooses them and says so), each unless XLA_FLAGS
# already names it; they take effect only if no JAX computation ran before jaxthrow was imported.
# Measured here with jax 0.10.2 on 2 cores, 13-DOF model, 100,000 states (benchmarks/dynamics.py):
# - with the CPU fusion emitters, the mass matrix (one fused loop, :mod:`jaxthrow.rbd._scalar`) did not finish
#   compiling in 8 minutes; without them it compiles in 2.5 s (before its inputs were lifted onto lanes,
#   RNEA ran 2.5 M frames/s against 2.1 M with them, and compiled in half the time);
# - XNNPACK/YNNPACK fusion of elementwise chains split the fused loops: forward dynamics ran 1.0 M
#   frames/s against 0.70 M with it (measured before the lanes).
for _flag, _value in (("xla_cpu_use_fusion_emitters", "false"), ("xla_cpu_experimental_ynn_fusion_type", "")):
    if _flag not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --{_flag}={_value}").strip()

import jax

jax.config.update("jax_enable_x64", True)

from .rbd import _cache

if jax.config.jax_compilation_cache_dir is None:  # a second run does not compile (jaxthrow.rbd._cache)
    _cache.enable()

from .rbd.dynamics import (
    JointLoads,
    bias_terms,
    crba,
    forward_dynamics,
    joint_loads,
    mass_matrix_solve,
    rnea,
)
from .rbd.export import to_mjcf, to_urdf
from .rbd.kinematics import (
    BaseMotion,
    Kinematics,
    forward_kinematics,
    marker_positions,
    point_jacobian,
    segment_jacobian,
)
from .rbd.model import Joint, Model, Point, Segment
from .rbd import kane
from .throwing import bsip, models, synthetic
from .throwing.trial import Trial
from .analysis import ik, signal
from .analysis.ik import IKResult, inverse_kinematics
from .analysis.iaa import (
    VELOCITY_COMPONENT_NAMES,
    component_accelerations,
    induced_accelerations,
    velocity_components,
)
from .analysis.simulate import resimulate
from .analysis.config import Config, load_config

# Loaded when first used (PEP 562), so that importing the library layers (``import jaxthrow.rbd``, which runs this
# file first) loads neither ezc3d (the C3D reader) nor xarray (the results, and the pipeline that makes them) nor
# matplotlib: ``jt.<name>`` -> ``(module, attribute)``, attribute None for the module itself.
_LAZY = {
    "read_c3d": ("io", "read_c3d"),
    "Results": ("analysis.results", "Results"),
    "load_results": ("analysis.results", "load"),
    "analyze": ("analysis.pipeline", "analyze"),
    "analyze_many": ("analysis.pipeline", "analyze_many"),
    "clinical_moments": ("analysis.pipeline", "clinical_moments"),
    "cluster": ("cluster", None),  # imports Dask only when used
    "io": ("io", None),
}

# The modules' paths before the layers (issue 17) still import, for users' code and notebooks:
# ``jaxthrow.pipeline`` is ``jaxthrow.analysis.pipeline`` (``import``, ``from ... import``, and ``jt.pipeline``),
# the same module object, loaded when first used. The repository itself imports the new paths.
_MOVED = {
    name: layer
    for layer, names in (
        ("rbd", "spatial model kinematics dynamics kane export"),
        ("throwing", "bsip models mapping synthetic trial metadata"),
        (
            "analysis",
            "signal ik calibration iaa simulate isb gaps checks pipeline sensitivity results config",
        ),
    )
    for name in names.split()
}


def __getattr__(name):
    if name in _LAZY:
        module, attribute = _LAZY[name]
        found = importlib.import_module(f"{__name__}.{module}")
        value = found if attribute is None else getattr(found, attribute)
    elif name in _MOVED:
        value = importlib.import_module(f"{__name__}.{_MOVED[name]}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


class _MovedFinder:
    """``import jaxthrow.<old path>``: the module at its new path (:data:`_MOVED`), under both names. The import
    system sets the module's ``__spec__`` to the old path's between :meth:`create_module` and :meth:`exec_module`;
    the latter puts the module's own back, or the relative imports inside its functions would resolve against the
    old path's package (``ImportWarning: __package__ != __spec__.parent``)."""

    _specs: dict = {}

    @staticmethod
    def find_spec(fullname, path=None, target=None):
        package, _, name = fullname.rpartition(".")
        if package == __name__ and name in _MOVED:
            return importlib.util.spec_from_loader(fullname, _MovedFinder)

    @staticmethod
    def create_module(spec):
        package, _, name = spec.name.rpartition(".")
        module = importlib.import_module(f"{package}.{_MOVED[name]}.{name}")
        _MovedFinder._specs[spec.name] = module.__spec__
        return module

    @staticmethod
    def exec_module(module):
        module.__spec__ = _MovedFinder._specs.pop(module.__spec__.name)


def __dir__():
    return sorted({*globals(), *_LAZY, *_MOVED})


# First, before the path finders: an old path is the new module, never a stale file of that name elsewhere
# (another checkout's editable install, an old copy of the package).
sys.meta_path.insert(0, _MovedFinder)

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
