"""Frame-to-frame tracking: predict from odometry, polish the prediction, fall back to global."""

from .tracker import Symmetry, Tracker, TrackResult, map_symmetries, predict_pose

__all__ = ["Symmetry", "Tracker", "TrackResult", "map_symmetries", "predict_pose"]
