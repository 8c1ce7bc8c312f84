"""Readings of the sensors a caller may pass (compass, odometry, clock, attitude sensor), checked once."""

from __future__ import annotations

import math
from typing import Any

from .errors import MapmatchError

__all__ = ["attitude_reading", "compass_reading", "odometry_reading", "timestamp_reading", "head_angles",
           "head_reading"]


def attitude_reading(attitude_deg: Any, sigma_deg: Any) -> tuple[float, float, float] | None:
    """An attitude sensor's ``(tilt_deg, roll_deg)`` and its 1-σ as one checked triple.

    Parameters
    ----------
    attitude_deg : (float, float) or None
        The camera's tilt and roll (``camera.json``'s convention), degrees.
    sigma_deg : float
        The reading's 1-σ error, degrees, in [0.001, 90].

    Returns
    -------
    (tilt_deg, roll_deg, sigma_deg) or None
        None when ``attitude_deg`` is None.

    Raises
    ------
    MapmatchError
        When the reading is not two numbers of degrees within ±180 or the σ is outside
        [0.001, 90].
    """
    if attitude_deg is None:
        return None
    try:
        t, r = (float(v) for v in attitude_deg)
        sig = float(sigma_deg)
    except (TypeError, ValueError):
        raise MapmatchError(f"attitude_deg must be (tilt_deg, roll_deg) and attitude_sigma_deg a number, "
                            f"got {attitude_deg!r} and {sigma_deg!r}") from None
    if not (math.isfinite(t) and math.isfinite(r) and abs(t) <= 180.0 and abs(r) <= 180.0):
        raise MapmatchError(f"attitude_deg must be two finite numbers of degrees within ±180, got {attitude_deg!r}")
    # below a thousandth of a degree the prior's weight overflows; above 90° it says nothing
    if not (math.isfinite(sig) and _MIN_SIGMA_DEG <= sig <= 90.0):
        raise MapmatchError(f"attitude_sigma_deg must be a number of degrees in [0.001, 90], got {sigma_deg!r}")
    return t, r, sig


_MIN_SIGMA_DEG = 1e-3


def compass_reading(value: Any) -> float | None:
    """A compass reading in degrees; None for None or a non-finite number (no reading).

    Raises
    ------
    MapmatchError
        When ``value`` is not a number.
    """
    return _reading(value, "heading_deg must be a number of degrees or None")


def timestamp_reading(value: Any) -> float | None:
    """A timestamp in seconds; None for None or a non-finite number (no timestamp)."""
    return _reading(value, "timestamp must be a number of seconds or None")


def odometry_reading(odometry: Any) -> tuple[float, float, float]:
    """``(dx, dy, dtheta_deg)`` as three finite floats (metres, metres, degrees).

    Raises
    ------
    MapmatchError
        When ``odometry`` is not three finite numbers.
    """
    try:
        dx, dy, dth = (float(v) for v in odometry)
    except (TypeError, ValueError):
        raise MapmatchError(f"odometry must be (dx, dy, dtheta_deg), got {odometry!r}") from None
    if not all(math.isfinite(v) for v in (dx, dy, dth)):
        raise MapmatchError(f"odometry must be finite, got {odometry!r}")
    return dx, dy, dth


def _reading(value: Any, problem: str) -> float | None:
    """``value`` as a number; None for None or a non-finite number (no reading this frame)."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MapmatchError(f"{problem}, got {value!r}") from None
    return v if math.isfinite(v) else None


def head_angles(value: Any, *, where: str = "head_deg") -> tuple[float, float]:
    """``(pitch_deg, yaw_deg)`` of a head's joints as two finite floats within ±180°.

    Raises
    ------
    MapmatchError
        When ``value`` is not two finite numbers of degrees within ±180.
    """
    try:
        pitch, yaw = (float(v) for v in value)
    except (TypeError, ValueError):
        raise MapmatchError(f"{where}: head angles must be (pitch_deg, yaw_deg), got {value!r}") from None
    if not (math.isfinite(pitch) and math.isfinite(yaw) and abs(pitch) <= 180 and abs(yaw) <= 180):
        raise MapmatchError(f"{where}: head angles must be two finite numbers of degrees within ±180, got {value!r}")
    return pitch, yaw


def head_reading(camera: Any, head_deg: Any) -> tuple[tuple[float, float], float]:
    """The camera's attitude and heading offset when the head's joints read ``head_deg``.

    ``camera`` is the mount (``camera.json`` as ``mapmatch calibrate --frame-data`` fits it:
    the camera when the head's joints read zero). The head turns it by its yaw about the
    vertical, then tilts it by its pitch about its horizontal axis: the camera then has the
    tilt ``tilt_deg + pitch``, the roll ``roll_deg`` and looks ``yaw`` degrees left of the
    body (exactly, in the conventions' rotation order; the few centimetres the camera sits
    off the joints' axes change its height by about a centimetre per 15° of pitch, which the
    polish's height correction takes up).

    Parameters
    ----------
    camera : Camera
        The mount.
    head_deg : (float, float)
        ``(pitch, yaw)`` in degrees: pitch positive looking down, yaw positive turning left
        (a NAO's HeadPitch and HeadYaw, in degrees).

    Returns
    -------
    (tilt_deg, roll_deg), yaw_deg

    Raises
    ------
    MapmatchError
        When ``head_deg`` is not two finite numbers of degrees within ±180.
    """
    pitch, yaw = head_angles(head_deg)
    tilt, roll = camera.attitude_deg
    return (tilt + pitch, roll), yaw
