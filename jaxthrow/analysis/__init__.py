"""Layer 3, the analysis: signal processing, subject calibration and IK, induced accelerations, re-simulation,
the pipeline and its configuration and results, the sensitivity studies. Imports the layers below
(:mod:`jaxthrow.rbd`, :mod:`jaxthrow.throwing`)."""
