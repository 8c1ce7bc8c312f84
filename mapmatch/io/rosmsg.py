"""ROS 2 messages to and from mapmatch's values, on any object with the message's fields.

The helpers take a ``rosbags`` message or a live ``rclpy`` one alike (they read attributes
only): images (:func:`image_from_msg`), camera calibration (:func:`camera_from_info`),
odometry (:func:`odometry_pose`), IMU attitude (:func:`imu_attitude_deg`), and the pose
message mapmatch publishes (:func:`fill_pose_message`). They need no ROS package.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..errors import CameraError, ImageError, MapmatchError
from ..geometry import Camera, load_camera
from ..imageio import check_image
from .poses import Extrinsics, matrix_from_quaternion, matrix_rpy

__all__ = ["image_from_msg", "stamp_ns_of", "camera_from_info", "odometry_pose", "imu_attitude_deg",
           "fill_pose_message", "IMAGE_ENCODINGS"]

# ROS encoding → (channels, dtype, OpenCV conversion to BGR or None); Bayer names as cv_bridge maps them
IMAGE_ENCODINGS: dict[str, tuple[int, str, str | None]] = {
    "bgr8": (3, "u1", None), "rgb8": (3, "u1", "COLOR_RGB2BGR"), "bgra8": (4, "u1", "COLOR_BGRA2BGR"),
    "rgba8": (4, "u1", "COLOR_RGBA2BGR"), "mono8": (1, "u1", "COLOR_GRAY2BGR"), "8UC1": (1, "u1", "COLOR_GRAY2BGR"),
    "8UC3": (3, "u1", None), "mono16": (1, "u2", None), "16UC1": (1, "u2", None),
    "yuv422": (2, "u1", "COLOR_YUV2BGR_UYVY"), "uyvy": (2, "u1", "COLOR_YUV2BGR_UYVY"),
    "yuv422_yuy2": (2, "u1", "COLOR_YUV2BGR_YUY2"), "yuyv": (2, "u1", "COLOR_YUV2BGR_YUY2"),
    "bayer_rggb8": (1, "u1", "COLOR_BayerBG2BGR"), "bayer_bggr8": (1, "u1", "COLOR_BayerRG2BGR"),
    "bayer_gbrg8": (1, "u1", "COLOR_BayerGR2BGR"), "bayer_grbg8": (1, "u1", "COLOR_BayerGB2BGR"),
}


def stamp_ns_of(header: Any) -> int:
    """A ``std_msgs/Header``'s stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def image_from_msg(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/Image`` or ``CompressedImage`` as a BGR uint8 image, shape (height, width, 3).

    ``Image``: the encodings of :data:`IMAGE_ENCODINGS` (``bgr8``, ``rgb8``, ``mono8``,
    ``yuv422``, ``mono16``, Bayer, ...), rows ``step`` bytes apart, 16-bit data in either
    byte order. ``CompressedImage``: any format OpenCV decodes (jpeg, png).

    Raises
    ------
    ImageError
        For an unsupported encoding, or data shorter than the header says.
    """
    import cv2

    data = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data.tobytes(), np.uint8)
    if not hasattr(msg, "encoding"):  # CompressedImage
        img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if img is None:
            raise ImageError(f"cannot decode compressed image (format {getattr(msg, 'format', '?')!r})")
        return img
    enc = str(msg.encoding)
    if enc not in IMAGE_ENCODINGS:
        raise ImageError(f"image encoding {enc!r} is not supported (supported: {', '.join(IMAGE_ENCODINGS)})")
    ch, kind, conv = IMAGE_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    size = np.dtype(kind).itemsize
    if h < 1 or w < 1 or step < w * ch * size or data.size < h * step:
        raise ImageError(f"image message of {w}×{h} ({enc}, step {step}) holds only {data.size} bytes")
    rows = data[: h * step].reshape(h, step)[:, : w * ch * size]
    if size == 2:
        dt = np.dtype(">u2" if int(getattr(msg, "is_bigendian", 0)) else "<u2")
        img = np.ascontiguousarray(rows).view(dt).reshape(h, w).astype(np.uint16)
        return check_image(img)
    img = np.ascontiguousarray(rows).reshape(h, w, ch) if ch > 1 else np.ascontiguousarray(rows)
    if conv is not None:
        img = cv2.cvtColor(img, getattr(cv2, conv))
    return img


def camera_from_info(info: Any, *, extrinsics: Extrinsics | None = None, camera: Any = None) -> Camera:
    """``camera.json`` from a ``sensor_msgs/CameraInfo``.

    Intrinsics from ``k`` (fx, fy, cx, cy), size from ``width``/``height``, distortion
    ``d`` for ``plumb_bob`` (k1, k2, p1, p2, k3) or ``rational_polynomial`` (8); the
    camera's height, tilt and roll from ``extrinsics`` (a level base on the ground) or from
    ``camera`` (a ``camera.json`` whose intrinsics are replaced).

    Raises
    ------
    CameraError
        For another distortion model, binning or a region of interest, or neither
        ``extrinsics`` nor ``camera``.
    """
    model = str(getattr(info, "distortion_model", "") or "")
    d = [float(v) for v in getattr(info, "d", [])]
    if model in ("plumb_bob", "rational_polynomial"):
        dist = d if any(d) else None
    elif not any(d):
        dist = None
    else:
        raise CameraError(f"CameraInfo distortion model {model!r} is not supported (plumb_bob, rational_polynomial)")
    if int(getattr(info, "binning_x", 0)) > 1 or int(getattr(info, "binning_y", 0)) > 1:
        raise CameraError("CameraInfo with binning is not supported")
    roi = getattr(info, "roi", None)
    if roi is not None and int(getattr(roi, "width", 0)) not in (0, int(info.width)):
        raise CameraError("CameraInfo with a region of interest is not supported")
    k = [float(v) for v in info.k]
    base: dict[str, Any]
    if camera is not None:
        c = load_camera(camera)
        base = {"height_m": c.height_m, "tilt_deg": c.tilt_deg, "roll_deg": c.roll_deg}
    elif extrinsics is not None:
        base = extrinsics.camera_keys()
    else:
        raise CameraError("a camera from CameraInfo needs its height and tilt: give --extrinsics or --camera")
    d_out = {"width": int(info.width), "height": int(info.height), "fx": k[0], "fy": k[4], "cx": k[2], "cy": k[5],
             **base}
    if dist is not None:
        d_out["dist"] = dist
    return Camera.from_dict(d_out)


def odometry_pose(msg: Any) -> tuple[float, float, float]:
    """A ``nav_msgs/Odometry``'s planar pose ``(x, y, yaw_deg)`` in its ``header.frame_id``."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    R = matrix_from_quaternion((q.x, q.y, q.z, q.w))
    return float(p.x), float(p.y), math.degrees(math.atan2(R[1, 0], R[0, 0]))


def imu_attitude_deg(msg: Any, extrinsics: Extrinsics | None = None) -> tuple[float, float]:
    """The camera's ``(tilt_deg, roll_deg)`` (``camera.json``'s convention) from an IMU's orientation.

    The IMU's orientation is taken as the base's (REP 145: in the IMU's frame, here assumed
    aligned with the base); the camera's is that times the extrinsics' rotation.

    Raises
    ------
    MapmatchError
        When the message says it has no orientation (covariance[0] = −1).
    """
    cov = list(getattr(msg, "orientation_covariance", [0.0]))
    if cov and float(cov[0]) == -1.0:
        raise MapmatchError("this Imu message has no orientation (orientation_covariance[0] = -1)")
    q = msg.orientation
    R = matrix_from_quaternion((q.x, q.y, q.z, q.w))
    if extrinsics is not None:
        R = R @ extrinsics.rotation
    roll, pitch, _ = matrix_rpy(R)
    return math.degrees(pitch), math.degrees(roll)


def fill_pose_message(msg: Any, record: Mapping[str, Any]) -> Any:
    """Write a record's ``pose6`` and stamp into a ``PoseWithCovarianceStamped`` (in place).

    Works on a ``rosbags`` or an ``rclpy`` message. Returns ``msg``.

    Raises
    ------
    MapmatchError
        For an error record or one without ``pose6`` (no camera), or no stamp.
    """
    pose6 = record.get("pose6")
    if "error" in record or pose6 is None:
        raise MapmatchError("only a located frame's record with pose6 becomes a pose message")
    ns = record.get("stamp_ns")
    if ns is None:
        if record.get("stamp") is None:
            raise MapmatchError("a pose message needs the frame's stamp")
        ns = round(float(record["stamp"]) * 1e9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)
    msg.header.frame_id = str(record["frame_id"])
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = (float(v) for v in pose6["position_m"])
    q.x, q.y, q.z, q.w = (float(v) for v in pose6["orientation_xyzw"])
    cov = pose6["covariance_6x6"]
    values = np.asarray(cov if cov is not None else [0.0] * 36, float)
    if cov is None:
        values[::7] = -1.0  # no covariance: the diagonal says unknown
    msg.pose.covariance[:] = values
    return msg
