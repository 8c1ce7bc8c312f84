"""Frame-to-frame tracking: predict from odometry, polish the prediction, fall back to global.

* :class:`Tracker` — one camera stream (``step`` per frame);
* :class:`TrackerConfig` — its options, in groups of declared parameters;
* :mod:`.kalman` — the motion model as pure predict/update functions;
* :mod:`.policies` — the gate, the doubt, the recheck, the fall search, the gap clock;
* :class:`Symmetry`, :func:`map_symmetries` — the map's twins.
"""

from . import kalman
from .config import (AttitudeSensor, HypothesisSet, LocalSearch, LostGate, MotionModel, Recheck, Recovery,
                     TrackerConfig)
from .kalman import predict_pose
from .result import TrackResult
from .symmetry import Symmetry, map_symmetries
from .tracker import Tracker

__all__ = ["AttitudeSensor", "HypothesisSet", "LocalSearch", "LostGate", "MotionModel", "Recheck", "Recovery",
           "Symmetry", "TrackResult", "Tracker", "TrackerConfig", "kalman", "map_symmetries", "predict_pose"]
