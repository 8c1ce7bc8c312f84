"""mapmatch: find where a camera is by matching what it sees against a map.

The pipeline of Robots Positioning Using Particle Swarm Optimization (§3): feature
pixels → inverse perspective map → heading → distance-weighted map fitness (eq. 8–11)
→ particle swarm optimisation (eq. 6–7) → pose.

Everything a navigation stack needs is here::

    from mapmatch import Locator, Tracker
    loc = Locator("soccer_field", camera="camera.json")
    r = loc.locate(image, heading_deg=40.0, rng=0)          # one frame → LocateResult
    tr = Tracker(loc, rng=0)
    t = tr.step(image, heading_deg=40.0, odometry=(0.1, 0.0, 2.0))   # a stream → TrackResult
"""

from .cache import MapCache
from .errors import (
    CameraError,
    ImageError,
    MapError,
    MapmatchError,
    NoFeaturesError,
    OptimiserError,
    PluginError,
)
from .geometry import Camera, load_camera
from .locator import Locator
from .result import AttitudeCorrection, Hypothesis, LocateResult
from .tracking import Tracker, TrackerConfig, TrackResult

__version__ = "0.1.0"

__all__ = [
    "Locator", "LocateResult", "Hypothesis", "AttitudeCorrection",
    "Tracker", "TrackResult", "TrackerConfig",
    "Camera", "load_camera", "MapCache",
    "MapmatchError", "CameraError", "ImageError", "MapError", "NoFeaturesError",
    "OptimiserError", "PluginError", "__version__",
]
