"""MAVLink to PX4 / ArduPilot (``pymavlink``): a fix per frame, heartbeats between.

:class:`MavlinkSender` sends each located record as one of

* ``GPS_INPUT`` (232): latitude/longitude (degE7), altitude, horizontal accuracy and hdop
  from the covariance, velocity from consecutive fixes, true heading, fix type, GPS week
  and milliseconds — for an autopilot that takes mapmatch as a GPS (ArduPilot
  ``GPS1_TYPE = 14``, PX4 through its MAVLink GPS driver);
* ``ODOMETRY`` (331) or ``VISION_POSITION_ESTIMATE`` (102): the pose in a local NED frame
  around ``origin_m``, attitude as FRD, yaw in radians, the covariance's upper triangle —
  for external vision (PX4 ``EKF2_EV_CTRL``, ArduPilot ``VISO_TYPE``).

Every conversion is :mod:`mapmatch.io.conventions`'s. MAVLink 2 framing (ODOMETRY needs
it); a ``HEARTBEAT`` (onboard controller) before the first fix and every ``heartbeat_s``.
Needs the ``mavlink`` extra (``pip install 'mapmatch[mavlink]'``).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import MapmatchError
from .conventions import (UNOBSERVED_VARIANCE, covariance_enu_to_ned, enu_to_ned, gps_week_ms,
                          heading_to_aviation_deg, horizontal_accuracy_m, rotation_enu_flu_to_ned_frd,
                          true_north_in_grid_deg, upper_triangle)
from .extras import require_extra
from .poses import matrix_from_quaternion, matrix_rpy, quaternion_from_matrix

__all__ = ["MavlinkSender", "MESSAGES", "gps_input_fields", "local_ned_fields"]

MESSAGES = ("gps_input", "odometry", "vision_position_estimate")
_IGNORE = {"alt": 1, "hdop": 2, "vdop": 4, "vel_horiz": 8, "vel_vert": 16, "speed_accuracy": 32,
           "horizontal_accuracy": 64, "vertical_accuracy": 128}


def _unobserved(v: float) -> bool:
    return not math.isfinite(v) or v >= 0.5 * UNOBSERVED_VARIANCE


def gps_input_fields(record: Mapping[str, Any], *, time_s: float, ground_alt_m: float | None = None,
                     previous: Mapping[str, Any] | None = None, uere_m: float = 1.0,
                     satellites_visible: int = 10, true_north_deg: float = 0.0) -> dict[str, Any]:
    """The fields of ``GPS_INPUT`` for one located record (aerial: it has ``lat``/``lon``).

    Parameters
    ----------
    record : mapping
        A result record with ``lat``, ``lon``, ``pose6`` and ``covariance``.
    time_s : float, keyword-only
        Unix time of the fix (``time_usec``, GPS week and ms).
    ground_alt_m : float or None, keyword-only
        Ground elevation above mean sea level under the map, metres: ``alt`` is it plus
        the body's height above ground; None ignores the altitude (a 2-D fix).
    previous : mapping or None, keyword-only
        The last record sent: the velocity is the difference of the two positions over
        their stamps (0 < Δt ≤ 2 s), otherwise it is ignored.
    uere_m : float, keyword-only
        ``hdop = horiz_accuracy / uere_m`` (the user equivalent range error a dop stands for).
    satellites_visible : int, keyword-only
        What to report (none are used; autopilots' arming checks read it).
    true_north_deg : float, keyword-only
        Where true north points in the map, clockwise from grid north
        (:func:`~mapmatch.io.conventions.true_north_in_grid_deg`).

    Returns
    -------
    dict
        Keyword arguments of pymavlink's ``gps_input_send``.
    """
    if record.get("lat") is None or record.get("lon") is None:
        raise MapmatchError("GPS_INPUT needs lat/lon (a georeferenced map: the aerial plugin); "
                            "use --mavlink-message odometry or vision_position_estimate")
    ignore = _IGNORE["vdop"] | _IGNORE["vertical_accuracy"] | _IGNORE["vel_vert"]
    pose6 = record["pose6"]
    cov = record.get("covariance")
    hacc = horizontal_accuracy_m(cov) if cov is not None else float("nan")
    if not math.isfinite(hacc):
        ignore |= _IGNORE["horizontal_accuracy"] | _IGNORE["hdop"]
        hacc = 0.0
    alt = 0.0
    if ground_alt_m is None:
        ignore |= _IGNORE["alt"]
    else:
        alt = float(ground_alt_m) + float(pose6["position_m"][2])
    vn = ve = sacc = 0.0
    dt = None
    if previous is not None and previous.get("stamp") is not None and record.get("stamp") is not None:
        dt = float(record["stamp"]) - float(previous["stamp"])
    if dt is not None and 0.0 < dt <= 2.0:
        e = (float(record["x"]) - float(previous["x"])) / dt
        n = (float(record["y"]) - float(previous["y"])) / dt
        g = math.radians(true_north_deg)  # grid → true: rotate by the convergence
        vn, ve = n * math.cos(g) + e * math.sin(g), -n * math.sin(g) + e * math.cos(g)
        pc = previous.get("covariance")
        pacc = horizontal_accuracy_m(pc) if pc is not None else float("nan")
        sacc = math.hypot(hacc, pacc) / dt if math.isfinite(pacc) else 0.0
        if not sacc:
            ignore |= _IGNORE["speed_accuracy"]
    else:
        ignore |= _IGNORE["vel_horiz"] | _IGNORE["speed_accuracy"]
    yaw = (heading_to_aviation_deg(pose6["rpy_deg"][2]) - true_north_deg) % 360.0
    yaw_cd = int(round(yaw * 100.0)) % 36000 or 36000  # 0 means "no yaw"; north is 36000
    week, ms = gps_week_ms(time_s)
    confident = bool(record.get("confident"))
    fix = (3 if ground_alt_m is not None else 2) if confident else 1
    return {"time_usec": int(round(time_s * 1e6)), "gps_id": 0, "ignore_flags": ignore, "time_week_ms": ms,
            "time_week": week, "fix_type": fix, "lat": int(round(float(record["lat"]) * 1e7)),
            "lon": int(round(float(record["lon"]) * 1e7)), "alt": alt, "hdop": hacc / uere_m, "vdop": 0.0,
            "vn": vn, "ve": ve, "vd": 0.0, "speed_accuracy": sacc, "horiz_accuracy": hacc, "vert_accuracy": 0.0,
            "satellites_visible": int(satellites_visible), "yaw": yaw_cd}


def local_ned_fields(record: Mapping[str, Any], origin_m: Any) -> dict[str, Any]:
    """A record's pose in the local NED frame around ``origin_m`` (map ENU metres).

    Returns
    -------
    dict
        ``position_ned_m`` (3), ``q_wxyz`` (MAVLink's order: NED → FRD body), ``rpy_rad``
        (FRD roll, pitch, yaw; yaw clockwise from north), ``covariance21`` (the NED 6 × 6's
        upper triangle; NaN first when there is none).
    """
    pose6 = record["pose6"]
    p = enu_to_ned(np.asarray(pose6["position_m"], float) - np.asarray(origin_m, float))
    R = rotation_enu_flu_to_ned_frd(matrix_from_quaternion(pose6["orientation_xyzw"]))
    x, y, z, w = quaternion_from_matrix(R)
    cov = pose6.get("covariance_6x6")
    if cov is None:
        tri = [float("nan")] + [0.0] * 20
    else:
        tri = upper_triangle(covariance_enu_to_ned(np.asarray(cov, float).reshape(6, 6)))
    return {"position_ned_m": [float(v) for v in p], "q_wxyz": [w, x, y, z], "rpy_rad": list(matrix_rpy(R)),
            "covariance21": tri}


class MavlinkSender:
    """Send records to an autopilot over MAVLink.

    Parameters
    ----------
    url : str
        A pymavlink connection string: ``udpout:127.0.0.1:14550``, ``tcp:HOST:PORT``,
        ``/dev/ttyUSB0,921600``.
    message : {"gps_input", "odometry", "vision_position_estimate"}, keyword-only
    source_system, source_component : int, keyword-only
        This sender's MAVLink ids (default 1 and 197, ``MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY``).
    time_from : {"stamp", "wall"}, keyword-only
        ``stamp``: each fix is timed by its record's ``stamp`` (a ROS header's Unix time);
        ``wall``: by the clock when it is sent.
    ground_alt_m, uere_m, satellites_visible : keyword-only
        ``GPS_INPUT``'s, see :func:`gps_input_fields`.
    origin_m : (x, y, z) or None, keyword-only
        The local NED frame's origin in the map (ENU metres) for ``ODOMETRY`` and
        ``VISION_POSITION_ESTIMATE`` (their positions are float32); None: the first fix's
        position, rounded to whole metres, z = 0 (:attr:`origin_m` after the first fix).
    send_unconfident : bool, keyword-only
        Also send fixes that are not ``confident`` (``GPS_INPUT`` always sends them, as
        fix type 1, no fix).
    heartbeat_s : float, keyword-only
    clock : callable, keyword-only
        Unix time in seconds (for ``wall`` and the heartbeats); default :func:`time.time`.
    connection : object, keyword-only
        Anything with ``write(bytes)`` instead of ``url`` (tests, a serial port you own).
    """

    def __init__(self, url: str | None = None, *, message: str = "gps_input", source_system: int = 1,
                 source_component: int = 197, time_from: str = "wall", ground_alt_m: float | None = None,
                 uere_m: float = 1.0, satellites_visible: int = 10, origin_m: Any = None,
                 send_unconfident: bool = False, heartbeat_s: float = 1.0, clock: Callable[[], float] = time.time,
                 connection: Any = None) -> None:
        if message not in MESSAGES:
            raise MapmatchError(f"MAVLink message must be one of {', '.join(MESSAGES)}, got {message!r}")
        if time_from not in ("stamp", "wall"):
            raise MapmatchError(f"time_from must be 'stamp' or 'wall', got {time_from!r}")
        if not (math.isfinite(uere_m) and uere_m > 0):
            raise MapmatchError(f"uere_m must be positive, got {uere_m}")
        common = require_extra("pymavlink.dialects.v20.common", "mavlink", "--mavlink")
        self._common = common
        if connection is None:
            if not url:
                raise MapmatchError("--mavlink needs a connection, e.g. udpout:127.0.0.1:14550")
            mavutil = require_extra("pymavlink.mavutil", "mavlink", "--mavlink")
            try:
                connection = mavutil.mavlink_connection(url, source_system=source_system,
                                                        source_component=source_component)
            except Exception as exc:  # socket and serial errors
                raise MapmatchError(f"cannot open MAVLink connection {url!r}: {exc}") from None
        self.connection = connection
        self.mav = common.MAVLink(connection, srcSystem=int(source_system), srcComponent=int(source_component))
        self.message, self.time_from = message, time_from
        self.ground_alt_m, self.uere_m, self.satellites_visible = ground_alt_m, float(uere_m), int(satellites_visible)
        self.origin_m = None if origin_m is None else [float(v) for v in origin_m]
        self.send_unconfident, self.heartbeat_s, self.clock = bool(send_unconfident), float(heartbeat_s), clock
        self._last_beat: float | None = None
        self._previous: Mapping[str, Any] | None = None
        self.sent = 0

    def _beat(self, now: float) -> None:
        if self._last_beat is None or now - self._last_beat >= self.heartbeat_s:
            c = self._common
            self.mav.heartbeat_send(c.MAV_TYPE_ONBOARD_CONTROLLER, c.MAV_AUTOPILOT_INVALID, 0, 0, c.MAV_STATE_ACTIVE)
            self._last_beat = now

    def _time(self, record: Mapping[str, Any], now: float) -> float:
        if self.time_from == "stamp":
            if record.get("stamp") is None:
                raise MapmatchError(f"frame {record.get('index')} has no stamp to time its MAVLink message by")
            return float(record["stamp"])
        return now

    def _true_north(self, record: Mapping[str, Any]) -> float:
        crs = record.get("crs")
        if not crs or record.get("lat") is None:
            return 0.0
        return true_north_in_grid_deg(str(crs), float(record["lon"]), float(record["lat"]))

    def send(self, record: Mapping[str, Any]) -> str | None:
        """Send one record (heartbeat first when one is due); the message's name, or None
        when nothing was sent (an error record, an unconfident fix for local NED)."""
        now = float(self.clock())
        self._beat(now)
        if "error" in record or record.get("pose6") is None:
            return None
        t = self._time(record, now)
        if self.message == "gps_input":
            fields = gps_input_fields(record, time_s=t, ground_alt_m=self.ground_alt_m, previous=self._previous,
                                      uere_m=self.uere_m, satellites_visible=self.satellites_visible,
                                      true_north_deg=self._true_north(record))
            self.mav.gps_input_send(**fields)
            self._previous = record
            self.sent += 1
            return "GPS_INPUT"
        if not record.get("confident") and not self.send_unconfident:
            return None
        if self.origin_m is None:
            self.origin_m = [float(round(v)) for v in record["pose6"]["position_m"][:2]] + [0.0]
        f = local_ned_fields(record, self.origin_m)
        usec = int(round(t * 1e6))
        n, e, d = f["position_ned_m"]
        if self.message == "vision_position_estimate":
            self.mav.vision_position_estimate_send(usec, n, e, d, *f["rpy_rad"], covariance=f["covariance21"])
            name = "VISION_POSITION_ESTIMATE"
        else:
            c = self._common
            nan = float("nan")
            quality = max(1, min(100, int(round(100.0 * float(record.get("confidence") or 0.0)))))
            self.mav.odometry_send(usec, c.MAV_FRAME_LOCAL_NED, c.MAV_FRAME_BODY_FRD, n, e, d, f["q_wxyz"], nan, nan,
                                   nan, nan, nan, nan, f["covariance21"], [nan] + [0.0] * 20,
                                   estimator_type=c.MAV_ESTIMATOR_TYPE_VISION, quality=quality)
            name = "ODOMETRY"
        self.sent += 1
        return name

    def close(self) -> None:
        """Close the connection (when this sender opened it)."""
        close = getattr(self.connection, "close", None)
        if close is not None:
            close()
