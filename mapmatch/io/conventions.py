"""The one place where mapmatch's frames and units meet ROS's and MAVLink's.

mapmatch (``conventions.md``): map frame +x east, +y north, +z up (ENU; on a soccer field
+x towards a goal, +y left); ``heading_deg`` counter-clockwise from +x; the pose covariance
is 3 × 3 over ``(x m, y m, heading deg)``.

* ROS (REP 103): ENU world, FLU bodies, radians; ``PoseWithCovariance.covariance`` is 6 × 6
  row-major over ``(x, y, z, rotation about x, about y, about z)`` in m², m·rad, rad².
* MAVLink / PX4 / ArduPilot: NED world (+x north, +y east, +z down), FRD bodies, yaw
  clockwise from north in radians (aviation heading); pose covariances as the 21 numbers of
  the upper triangle of a 6 × 6 over ``(x, y, z, roll, pitch, yaw)``, row by row.

Worked values (the tests pin them):

==================================  =====================================
mapmatch                            converted
==================================  =====================================
heading 0° (facing +x, east)        aviation 90°, NED yaw +π/2
heading 90° (north)                 aviation 0° (360° in GPS_INPUT), yaw 0
heading −135° (south-west)          aviation 225°, NED yaw −3π/4
ENU (x=10, y=20, z=3)               NED (n=20, e=10, d=−3)
tilt 30° down, roll 5° (FLU)        FRD pitch −30°, roll 5°
Unix 1704067200 (2024-01-01 UTC)    GPS week 2295, 86 418 000 ms
==================================  =====================================
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..errors import MapmatchError
from ..geometry import wrap_deg

__all__ = ["heading_to_aviation_deg", "aviation_to_heading_deg", "heading_to_ned_yaw_rad", "enu_to_ned",
           "ned_to_enu", "NED_FROM_ENU", "FLU_FROM_FRD", "rotation_enu_flu_to_ned_frd", "pose_covariance_6x6",
           "covariance_enu_to_ned", "upper_triangle", "horizontal_accuracy_m", "gps_week_ms", "GPS_LEAP_SECONDS",
           "UNOBSERVED_VARIANCE", "true_north_in_grid_deg"]

# the variance given to an axis mapmatch does not estimate (z, roll, pitch): "no information"
UNOBSERVED_VARIANCE = 1.0e6
# GPS − UTC since 2017-01-01 (IERS Bulletin C: no leap second announced since)
GPS_LEAP_SECONDS = 18
_GPS_EPOCH_UNIX = 315_964_800  # 1980-01-06T00:00:00Z
_WEEK_S = 604_800

NED_FROM_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # its own inverse
FLU_FROM_FRD = np.diag([1.0, -1.0, -1.0])  # its own inverse


def heading_to_aviation_deg(heading_deg: float) -> float:
    """mapmatch's heading (CCW from +x/east) → aviation heading (clockwise from north) in [0, 360)."""
    return float((90.0 - float(heading_deg)) % 360.0)


def aviation_to_heading_deg(aviation_deg: float) -> float:
    """Aviation heading (clockwise from north) → mapmatch's heading in (−180, 180]."""
    return float(wrap_deg(90.0 - float(aviation_deg)))


def heading_to_ned_yaw_rad(heading_deg: float) -> float:
    """mapmatch's heading → NED yaw (clockwise from north), radians in (−π, π]."""
    return math.radians(float(wrap_deg(90.0 - float(heading_deg))))


def enu_to_ned(v: Sequence[float]) -> np.ndarray:
    """A vector ``(east, north, up)`` → ``(north, east, down)``, shape (3,)."""
    return NED_FROM_ENU @ np.asarray(v, float)


def ned_to_enu(v: Sequence[float]) -> np.ndarray:
    """A vector ``(north, east, down)`` → ``(east, north, up)``, shape (3,)."""
    return NED_FROM_ENU @ np.asarray(v, float)


def rotation_enu_flu_to_ned_frd(R_enu_flu: np.ndarray) -> np.ndarray:
    """A body's rotation in ENU (FLU body axes) → the same attitude in NED (FRD axes), shape (3, 3)."""
    return NED_FROM_ENU @ np.asarray(R_enu_flu, float) @ FLU_FROM_FRD


def pose_covariance_6x6(covariance: Any, *, unobserved: float = UNOBSERVED_VARIANCE) -> np.ndarray:
    """mapmatch's 3 × 3 ``(x m, y m, heading deg)`` covariance → ROS's 6 × 6.

    Parameters
    ----------
    covariance : array_like, shape (3, 3)
        m², m·deg, deg².
    unobserved : float, keyword-only
        Variance of z (m²), rotation about x and about y (rad²), which one image does not
        estimate; their correlations are 0.

    Returns
    -------
    ndarray, shape (6, 6)
        Over ``(x, y, z, rot-x, rot-y, rot-z)``: m², m·rad, rad² (rot-z is the heading).

    Raises
    ------
    MapmatchError
        For a covariance that is not a finite 3 × 3.
    """
    C = np.asarray(covariance, float)
    if C.shape != (3, 3) or not np.isfinite(C).all():
        raise MapmatchError(f"covariance must be a finite 3 × 3, got shape {C.shape}")
    r = math.pi / 180.0
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, r]])
    Cr = J @ C @ J.T
    out = np.zeros((6, 6))
    idx = [0, 1, 5]
    out[np.ix_(idx, idx)] = Cr
    for i in (2, 3, 4):
        out[i, i] = float(unobserved)
    return out


def covariance_enu_to_ned(C6: Any) -> np.ndarray:
    """A 6 × 6 pose covariance over ENU/FLU ``(x, y, z, roll, pitch, yaw)`` → NED/FRD.

    North = y, east = x, down = −z; roll stays, pitch and yaw change sign (yaw_NED = π/2 −
    yaw_ENU). Exact for the angles as Euler angles; for ROS's fixed-axis rotations it holds
    for a level body (small roll and pitch).
    """
    C = np.asarray(C6, float)
    if C.shape != (6, 6):
        raise MapmatchError(f"a pose covariance must be 6 × 6, got shape {C.shape}")
    J = np.zeros((6, 6))
    J[:3, :3] = NED_FROM_ENU
    J[3:, 3:] = np.diag([1.0, -1.0, -1.0])
    return J @ C @ J.T


def upper_triangle(C6: Any) -> list[float]:
    """The 21 numbers of a 6 × 6's upper triangle, row by row (MAVLink's ``covariance``)."""
    C = np.asarray(C6, float)
    return [float(C[i, j]) for i in range(6) for j in range(i, 6)]


def horizontal_accuracy_m(covariance: Any) -> float:
    """1-σ horizontal accuracy of a position covariance: the root of its largest eigenvalue
    (the worst axis), metres; ``covariance``'s first 2 × 2 block is used (m²)."""
    C = np.asarray(covariance, float)[:2, :2]
    C = 0.5 * (C + C.T)
    return float(math.sqrt(max(0.0, float(np.linalg.eigvalsh(C)[-1]))))


def gps_week_ms(unix_s: float, *, leap_seconds: int = GPS_LEAP_SECONDS) -> tuple[int, int]:
    """GPS week and milliseconds into the week of a Unix time (UTC seconds).

    Examples
    --------
    >>> gps_week_ms(1704067200.0)
    (2295, 86418000)
    """
    gps_ms = round((float(unix_s) - _GPS_EPOCH_UNIX + leap_seconds) * 1000.0)
    if gps_ms < 0:
        raise MapmatchError(f"time {unix_s} s is before the GPS epoch (1980-01-06)")
    week, ms = divmod(int(gps_ms), _WEEK_S * 1000)
    return week, ms


def true_north_in_grid_deg(crs: str, lon: float, lat: float) -> float:
    """Where true north points in a projected map, degrees clockwise from the grid's +y.

    A heading measured from grid north (the map's +y) becomes one from true north by
    subtracting this (the meridian convergence; 0 on a UTM zone's central meridian).
    Needs ``pyproj`` (installed with the aerial plugin).

    Raises
    ------
    MapmatchError
        Without pyproj, or for a CRS pyproj cannot read.
    """
    try:
        from pyproj import Transformer
    except ImportError:  # pragma: no cover - pyproj comes with the aerial plugin
        raise MapmatchError("true north of a map needs pyproj (pip install pyproj, or the aerial plugin)") from None
    try:
        t = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    except Exception as exc:  # pyproj.exceptions.CRSError and friends
        raise MapmatchError(f"cannot read the map's CRS {crs!r}: {exc}") from None
    d = 1e-4  # degrees of latitude: ~11 m
    x0, y0 = t.transform(lon, lat - d)
    x1, y1 = t.transform(lon, lat + d)
    return math.degrees(math.atan2(x1 - x0, y1 - y0))
