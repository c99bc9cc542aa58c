"""Recorded runs: loaded into one :class:`Run` type (:mod:`.runs`: the thesis CSV, the arm's CSV,
rosbag2 bags), and the crash-safe rosbag2 recorder and readers (:mod:`.bagfile`)."""
from .runs import THESIS_ANGLE_LIMIT_PCT, DataError, Run, common_sample_time, cut_notes, load_runs, loading_notes, select

__all__ = ['THESIS_ANGLE_LIMIT_PCT', 'DataError', 'Run', 'common_sample_time', 'cut_notes', 'load_runs',
           'select', 'loading_notes']
