"""Camera profiles of the bench: the robots' cameras, each with how its attitude sways.

``default`` is the conventions' example camera the bench has always used. The others are the
cameras real teams field: a NAO v6's top camera (about 56° wide, 0.45 m high, looking nearly
level: its horizon crosses the image, lines lie 2–8 m away), its bottom camera (40° down, near
lines and feet) and a KidSize robot's wide-angle lens with strong barrel distortion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera

__all__ = ["CameraProfile", "PROFILES", "camera_profile"]


def _fx(width: int, hfov_deg: float) -> float:
    return (width / 2) / math.tan(math.radians(hfov_deg / 2))


@dataclass(frozen=True)
class CameraProfile:
    """A camera of the bench and its unannounced sway.

    Attributes
    ----------
    name : str
        The profile's name (``--camera-profile``).
    camera : dict
        Its ``camera.json`` (what the locator is told).
    tilt_sigma_deg, roll_sigma_deg, height_sigma_m : float
        Stationary 1-σ of the wobble of the actual camera about it (the match's AR(1)).
    summary : str
        One line for the report.
    """

    name: str
    camera: dict[str, Any] = field(repr=False)
    tilt_sigma_deg: float = 1.0
    roll_sigma_deg: float = 1.0
    height_sigma_m: float = 0.01
    summary: str = ""

    def nominal(self, *, tilt_deg: float | None = None) -> Camera:
        """The profile's camera, with another nominal tilt when given (degrees)."""
        cam = Camera.from_dict(self.camera)
        return cam if tilt_deg is None else cam.with_(tilt_deg=float(tilt_deg))


PROFILES: dict[str, CameraProfile] = {
    "default": CameraProfile(
        "default", {"width": 640, "height": 480, "fx": 320.0, "fy": 320.0, "cx": 319.5, "cy": 239.5,
                    "height_m": 0.60, "tilt_deg": 30.0, "roll_deg": 0.0},
        summary="the conventions' example: 90° wide, 0.6 m high, 30° down"),
    "nao-v6-top": CameraProfile(
        "nao-v6-top", {"width": 640, "height": 480, "fx": round(_fx(640, 56.3), 2), "fy": round(_fx(640, 56.3), 2),
                       "cx": 319.5, "cy": 239.5, "height_m": 0.45, "tilt_deg": 5.0, "roll_deg": 0.0},
        tilt_sigma_deg=1.0, roll_sigma_deg=1.0, height_sigma_m=0.01,
        summary="NAO v6 top camera: 56.3° wide (fx 598 px), 0.45 m high, 5° down (the horizon mid-image)"),
    "nao-v6-bottom": CameraProfile(
        "nao-v6-bottom", {"width": 640, "height": 480, "fx": round(_fx(640, 56.3), 2),
                          "fy": round(_fx(640, 56.3), 2), "cx": 319.5, "cy": 239.5, "height_m": 0.41,
                          "tilt_deg": 40.0, "roll_deg": 0.0},
        tilt_sigma_deg=1.0, roll_sigma_deg=1.0, height_sigma_m=0.01,
        summary="NAO v6 bottom camera: 56.3° wide, 0.41 m high, 40° down (near lines, feet)"),
    "kidsize-wide": CameraProfile(
        "kidsize-wide", {"width": 640, "height": 480, "fx": 250.0, "fy": 250.0, "cx": 319.5, "cy": 239.5,
                         "height_m": 0.65, "tilt_deg": 25.0, "roll_deg": 0.0,
                         "dist": [-0.22, 0.04, 0.0, 0.0, 0.0]},
        tilt_sigma_deg=1.0, roll_sigma_deg=1.0, height_sigma_m=0.01,
        summary="KidSize wide-angle lens: fx 250 px, strong barrel distortion (k1 −0.22, k2 0.04: 122° wide), 0.65 m high, "
                "25° down"),
}


def camera_profile(name: str) -> CameraProfile:
    """The named profile.

    Raises
    ------
    MapmatchError
        For an unknown name (listing the known ones).
    """
    try:
        return PROFILES[name]
    except KeyError:
        raise MapmatchError(f"unknown camera profile {name!r}; known: {', '.join(PROFILES)}") from None
