"""Layer 1, the rigid-body library: models as trees of 1-DOF joints, spatial algebra, kinematics, dynamics (RNEA,
CRBA, the seed-convention terms), Kane's method and export to URDF / MJCF, with the machinery every layer uses
(the run-time checks, ``_guards``; the compilation cache, ``_cache``). It knows nothing of throwing, imports only
JAX, equinox and NumPy, and loads neither ezc3d, xarray nor matplotlib (``tests/test_layers.py``)."""
