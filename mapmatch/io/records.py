"""Output records: one JSON object per input frame, the same on every path.

``mapmatch locate --images/--bag``, ``mapmatch batch``, the ROS bag writer, the MAVLink
sender and the ROS 2 node all build their output from these records, so that a pose read
back from a bag equals the JSON line's bit for bit. The layout is
``docs/output.schema.json`` (:data:`mapmatch.io.schema.OUTPUT_SCHEMA`): floats at full
precision (``json`` writes the shortest text that reads back to the same double), units in
the names or the schema, and in every record the input's ``index`` and ``source``.
"""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np

from ..geometry import Camera
from ..result import LocateResult
from .conventions import UNOBSERVED_VARIANCE
from .poses import Extrinsics, body_rotation, matrix_rpy, quaternion_from_matrix

__all__ = ["SCHEMA_TAG", "result_record", "error_record", "pose6", "geojson_feature", "json_line",
           "geojson_sequence_item", "RECORD_SEPARATOR"]

SCHEMA_TAG = "mapmatch.record/1"
RECORD_SEPARATOR = "\x1e"  # RFC 8142: each GeoJSON text of a sequence starts with RS and ends with LF


def _head(index: int, source: str, stamp: float | None, stamp_ns: int | None, frame_id: str) -> dict[str, Any]:
    head: dict[str, Any] = {"schema": SCHEMA_TAG, "index": int(index), "source": str(source),
                            "stamp": None if stamp is None else float(stamp)}
    if stamp_ns is not None:
        head["stamp_ns"] = int(stamp_ns)
    head["frame_id"] = str(frame_id)
    return head


def result_record(result: LocateResult, *, index: int, source: str, stamp: float | None = None,
                  stamp_ns: int | None = None, frame_id: str = "map", camera: Camera | None = None,
                  extrinsics: Extrinsics | None = None, unobserved: float = UNOBSERVED_VARIANCE) -> dict[str, Any]:
    """The record of a located frame.

    Parameters
    ----------
    result : LocateResult or TrackResult
        The answer (its ``to_dict()`` fields, full precision; a tracker's step counter
        ``frame`` becomes ``track_step``).
    index : int, keyword-only
        The frame's position in its input, from 0 (failed frames count).
    source : str, keyword-only
        Where the frame came from (a file, ``video#i``, ``bag:topic#i``).
    stamp : float or None, keyword-only
        The frame's time, seconds (a container's or a message's clock; None: unknown).
    stamp_ns : int or None, keyword-only
        The same time in integer nanoseconds when it is exact (a ROS header).
    frame_id : str, keyword-only
        The name of the map frame the pose is in (ROS ``header.frame_id``).
    camera : Camera or None, keyword-only
        The locator's camera: adds the 6-DoF fields ``z_m``, ``roll_deg``, ``pitch_deg``
        and ``pose6``.
    extrinsics : Extrinsics or None, keyword-only
        The camera on the robot: ``pose6`` is then the base's pose.
    unobserved : float, keyword-only
        The variance ``pose6`` gives the axes one image does not estimate.

    Returns
    -------
    dict
        JSON-ready (strict JSON: NaN becomes null).
    """
    d = result.to_dict()
    if "frame" in d:  # the tracker's own step counter, not the input's index
        d["track_step"] = d.pop("frame")
    out = _head(index, source, stamp, stamp_ns, frame_id)
    out.update(d)
    if camera is not None:
        att = result.attitude
        z = camera.height_m * (att.height_scale if att is not None else 1.0)
        pitch = camera.tilt_deg + (att.tilt_deg if att is not None else 0.0)
        roll = camera.roll_deg + (att.roll_deg if att is not None else 0.0)
        out.update({"z_m": float(z), "roll_deg": float(roll), "pitch_deg": float(pitch)})
        out["pose6"] = pose6(result.x, result.y, float(z), result.heading_deg, float(pitch), float(roll),
                             result.covariance, extrinsics=extrinsics, unobserved=unobserved)
    return _strict(out)


def error_record(*, index: int, source: str, error: str, stamp: float | None = None, stamp_ns: int | None = None,
                 frame_id: str = "map") -> dict[str, Any]:
    """The record of a frame that could not be read or located: its place and the error."""
    return {**_head(index, source, stamp, stamp_ns, frame_id), "error": str(error)}


def pose6(x: float, y: float, z: float, heading_deg: float, pitch_deg: float, roll_deg: float,
          covariance: Any, *, extrinsics: Extrinsics | None = None,
          unobserved: float = UNOBSERVED_VARIANCE) -> dict[str, Any]:
    """A full pose as ROS carries it (``geometry_msgs/PoseWithCovariance``).

    Parameters
    ----------
    x, y, z : float
        The camera centre in the map, metres.
    heading_deg, pitch_deg, roll_deg : float
        The camera body's yaw (mapmatch's heading), pitch (tilt, positive down) and roll.
    covariance : array_like, shape (3, 3), or None
        mapmatch's ``(x m, y m, heading deg)`` covariance.
    extrinsics : Extrinsics or None, keyword-only
        When given, the pose and covariance are the base's (the heading's uncertainty
        moves the base through the lever arm, linearised on the ground plane).
    unobserved : float, keyword-only
        Variance of z (m²), rotation about x and y (rad²).

    Returns
    -------
    dict
        ``of`` (``"camera"`` or ``"base"``), ``position_m`` (3), ``orientation_xyzw`` (4),
        ``rpy_deg`` (3: roll, pitch, yaw of that body in the map) and ``covariance_6x6``
        (36, row-major over x, y, z, rot-x, rot-y, rot-z; m², m·rad, rad²; None without a
        covariance).
    """
    R = body_rotation(heading_deg, pitch_deg, roll_deg)
    p = np.array([x, y, z], float)
    of = "camera"
    J = np.diag([1.0, 1.0, math.pi / 180.0])
    if extrinsics is not None:
        R, p = extrinsics.base_pose(R, p)
        J = extrinsics.base_planar_jacobian(heading_deg) @ J
        of = "base"
    cov6 = None
    if covariance is not None:
        C = np.asarray(covariance, float)
        Cr = J @ C @ J.T
        full = np.zeros((6, 6))
        idx = [0, 1, 5]
        full[np.ix_(idx, idx)] = 0.5 * (Cr + Cr.T)
        for i in (2, 3, 4):
            full[i, i] = float(unobserved)
        cov6 = [float(v) for v in full.reshape(-1)]
    rpy = [math.degrees(a) for a in matrix_rpy(R)]
    return {"of": of, "position_m": [float(v) for v in p], "orientation_xyzw": list(quaternion_from_matrix(R)),
            "rpy_deg": rpy, "covariance_6x6": cov6}


def geojson_feature(record: Mapping[str, Any]) -> dict[str, Any]:
    """A record as an RFC 7946 Feature: a Point at ``lon``/``lat`` (geometry null for an
    error record or a record without them), every other field in ``properties``."""
    props = {k: v for k, v in record.items() if k not in ("lat", "lon")}
    geom = None
    if record.get("lat") is not None and record.get("lon") is not None:
        geom = {"type": "Point", "coordinates": [record["lon"], record["lat"]]}
    return {"type": "Feature", "geometry": geom, "properties": props}


def json_line(record: Mapping[str, Any]) -> str:
    """One record as one line of strict JSON (no NaN), full precision, without the newline."""
    return json.dumps(record, allow_nan=False, separators=(", ", ": "))


def geojson_sequence_item(record: Mapping[str, Any]) -> str:
    """One RFC 8142 GeoJSON text sequence item: RS, the Feature, LF."""
    return RECORD_SEPARATOR + json.dumps(geojson_feature(record), allow_nan=False) + "\n"


def _strict(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _strict(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_strict(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
