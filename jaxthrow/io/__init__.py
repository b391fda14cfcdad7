"""File formats at the edge of the pipeline (NumPy, never traced): C3D, TRC and CSV markers and the bundled pitches."""

from ..throwing.trial import Gap, Trial
from .c3d import bundled_trials, driveline_dir, read_c3d
from .trc import read_csv_markers, read_trc

__all__ = ["Gap", "Trial", "bundled_trials", "driveline_dir", "read_c3d", "read_csv_markers", "read_trc"]
