"""Layer 2, the throwing models: the 13-DOF model of Hirashima et al. (2008) and the 7-DOF arm of Liu & Gao, the
body-segment-parameter tables, the marker mappings, a trial's markers (``Trial``), its metadata and synthetic
pitches. Imports the rigid-body library (:mod:`jaxthrow.rbd`) only."""
