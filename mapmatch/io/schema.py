"""The JSON Schema of mapmatch's output records (``docs/output.schema.json``).

:data:`OUTPUT_SCHEMA` is the source; ``python -m mapmatch.io.schema > docs/output.schema.json``
writes the file and a test checks that it is current. Every number carries its unit in its
name (``_m``, ``_deg``, ``_ms``, ``_ns``) or in the schema (``"unit"``, an annotation
keyword that validators ignore). A record is either a located frame or an error record
(it has ``error``); both start with ``schema``, ``index``, ``source``, ``stamp`` and
``frame_id``. Plugins may add fields (``additionalProperties`` is allowed on located
frames); the aerial plugin's are listed.
"""

from __future__ import annotations

import json
import sys
from typing import Any

from .records import SCHEMA_TAG

__all__ = ["OUTPUT_SCHEMA", "schema_text"]


def _num(desc: str, unit: str | None = None, *, null: bool = False, **kw: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"type": ["number", "null"] if null else "number", "description": desc}
    if unit:
        out["unit"] = unit
    out.update(kw)
    return out


_HYP = {
    "type": "object",
    "description": "a pose hypothesis",
    "required": ["x", "y", "heading_deg", "score"],
    "properties": {
        "x": _num("ground point below the camera, map frame", "m"),
        "y": _num("ground point below the camera, map frame", "m"),
        "heading_deg": _num("heading, counter-clockwise from the map's +x", "deg"),
        "score": _num("equation (11), less any negative evidence", null=True),
    },
}

_HEAD = {
    "schema": {"const": SCHEMA_TAG, "description": "this layout's name and version"},
    "index": {"type": "integer", "minimum": 0,
              "description": "the frame's position in its input, from 0; failed frames count"},
    "source": {"type": "string", "description": "the input: a file, VIDEO#i or BAG:TOPIC#i"},
    "stamp": _num("the frame's time: a video container's, a ROS header's, --frame-data's timestamp",
                  "s", null=True),
    "stamp_ns": {"type": "integer", "description": "the same time exactly, when it is (ROS header)", "unit": "ns"},
    "frame_id": {"type": "string", "description": "the name of the frame the pose is in (ROS header.frame_id)"},
}

_COV3 = {
    "type": ["array", "null"], "minItems": 3, "maxItems": 3,
    "items": {"type": "array", "minItems": 3, "maxItems": 3, "items": {"type": "number"}},
    "description": "covariance of (x, y, heading_deg), row-major 3 × 3",
    "unit": "m², m·deg, deg²",
}

_POSE6 = {
    "type": "object",
    "description": "the full pose as geometry_msgs/PoseWithCovariance carries it (REP 103 axes)",
    "required": ["of", "position_m", "orientation_xyzw", "rpy_deg", "covariance_6x6"],
    "properties": {
        "of": {"enum": ["camera", "base"], "description": "camera: the camera body (FLU); base: the robot "
                                                          "(through --extrinsics)"},
        "position_m": {"type": "array", "minItems": 3, "maxItems": 3, "items": {"type": "number"},
                       "unit": "m", "description": "x, y, z in the map frame"},
        "orientation_xyzw": {"type": "array", "minItems": 4, "maxItems": 4, "items": {"type": "number"},
                             "description": "unit quaternion (x, y, z, w), w ≥ 0, of the body in the map"},
        "rpy_deg": {"type": "array", "minItems": 3, "maxItems": 3, "items": {"type": "number"}, "unit": "deg",
                    "description": "roll, pitch, yaw of the body (ROS RPY: R = Rz(yaw) Ry(pitch) Rx(roll))"},
        "covariance_6x6": {"type": ["array", "null"], "minItems": 36, "maxItems": 36, "items": {"type": "number"},
                           "unit": "m², m·rad, rad²",
                           "description": "row-major 6 × 6 over x, y, z, rotation about x, y, z (ROS's order); "
                                          "z and the rotations about x and y, not estimated, carry 1e6"},
    },
}

_RESULT = {
    "type": "object",
    "description": "a located frame",
    "required": ["schema", "index", "source", "stamp", "frame_id", "x", "y", "heading_deg", "score",
                 "evaluations", "confident", "covariance"],
    "not": {"required": ["error"]},
    "properties": {
        **_HEAD,
        "x": _num("ground point below the camera, map frame (null when found is false)", "m", null=True),
        "y": _num("ground point below the camera, map frame (null when found is false)", "m", null=True),
        "heading_deg": _num("optical axis on the ground, counter-clockwise from +x (null when found is false)",
                            "deg", null=True, exclusiveMinimum=-180, maximum=180),
        "found": {"type": "boolean", "description": "false: no answer (the view fits the map nowhere well enough); "
                                                     "x, y, heading_deg are null"},
        "protection_radius_m": _num("the radius the position error exceeds with probability at most 1 %",
                                    "m", null=True, minimum=0),
        "score": _num("equation (11) at the pose (null: a predicted frame)", null=True, minimum=-1, maximum=1),
        "evaluations": {"type": "integer", "minimum": 0, "description": "fitness evaluations spent"},
        "heading_source": {"type": "string", "description": "hough, prior, search or odometry"},
        "n_points": {"type": "integer", "minimum": 0, "description": "feature points in the fitness"},
        "optimiser": {"type": "string"},
        "timings_ms": {"type": "object", "additionalProperties": {"type": "number"}, "unit": "ms",
                       "description": "time per stage"},
        "second": {"oneOf": [_HYP, {"type": "null"}], "description": "best pose away from this one"},
        "confidence": _num("the probability that the pose is right (calibrated on the plugin's benches)", null=True,
                           minimum=0, maximum=1),
        "confident": {"type": ["boolean", "null"], "description": "false: do not trust this pose"},
        "covariance": _COV3,
        "tilt_correction_deg": _num("tilt the polish added to camera.json's", "deg"),
        "roll_correction_deg": _num("roll the polish added to camera.json's", "deg"),
        "height_scale": _num("factor the polish put on camera.json's height"),
        "z_m": _num("camera centre above the ground plane (camera.json height × height_scale)", "m"),
        "roll_deg": _num("camera roll about its optical axis (camera.json + correction)", "deg"),
        "pitch_deg": _num("camera tilt below the horizon, positive down (camera.json + correction)", "deg"),
        "pose6": _POSE6,
        "mode": {"enum": ["track", "global", "predict"], "description": "tracker: how this frame was found"},
        "reason": {"type": "string", "description": "tracker: why the global search ran"},
        "hypotheses": {"type": "array", "items": _HYP, "description": "tracker: every live hypothesis"},
        "predicted": {"oneOf": [_HYP, {"type": "null"}], "description": "tracker: the odometry's prediction"},
        "timestamp": _num("tracker: the timestamp it was given", "s", null=True),
        "track_step": {"type": "integer", "minimum": 0, "description": "tracker: its own step counter"},
        "lat": _num("aerial: latitude, WGS 84", "deg", minimum=-90, maximum=90),
        "lon": _num("aerial: longitude, WGS 84", "deg", minimum=-180, maximum=180),
        "easting": _num("aerial: x in the map's projected CRS", "m"),
        "northing": _num("aerial: y in the map's projected CRS", "m"),
        "aviation_heading_deg": _num("aerial: heading clockwise from the map's grid north", "deg",
                                     minimum=0, exclusiveMaximum=360),
        "crs": {"type": "string", "description": "aerial: the map's CRS"},
    },
    "additionalProperties": True,
}

_ERROR = {
    "type": "object",
    "description": "a frame that could not be read or located",
    "required": ["schema", "index", "source", "stamp", "frame_id", "error"],
    "properties": {**_HEAD, "error": {"type": "string", "description": "what went wrong, one line"}},
    "additionalProperties": False,
}

OUTPUT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://mapmatch.invalid/output.schema.json",
    "title": "mapmatch output record",
    "description": "One JSON object per input frame (JSON lines, a GeoJSON Feature's properties, a Parquet "
                   "row's record_json). Floats at full precision; NaN is null.",
    "oneOf": [_RESULT, _ERROR],
}


def schema_text() -> str:
    """The schema as the text of ``docs/output.schema.json``."""
    return json.dumps(OUTPUT_SCHEMA, indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(schema_text())
