"""mapmatch: find where a camera is by matching what it sees against a map.

The pipeline of Robots Positioning Using Particle Swarm Optimization (§3): feature
pixels → inverse perspective map → heading → distance-weighted map fitness (eq. 8–11)
→ particle swarm optimisation (eq. 6–7) → pose.
"""

from .geometry import Camera, load_camera
from .errors import (
    CameraError,
    ImageError,
    MapError,
    MapmatchError,
    NoFeaturesError,
    OptimiserError,
    PluginError,
)
from .locator import Locator
from .result import Hypothesis, LocateResult

__version__ = "0.1.0"

__all__ = [
    "Camera", "load_camera", "Locator", "LocateResult", "Hypothesis",
    "MapmatchError", "CameraError", "ImageError", "MapError", "NoFeaturesError",
    "OptimiserError", "PluginError", "__version__",
]
