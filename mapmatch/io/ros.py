"""ROS 2 through recorded bags (``rosbags``: pure Python, no ROS install).

Read: ``sensor_msgs/Image`` and ``CompressedImage`` (the frames), ``nav_msgs/Odometry``
(the motion between frames), ``sensor_msgs/Imu`` (the camera's tilt and roll) and
``sensor_msgs/CameraInfo`` (``camera.json``). Write: ``geometry_msgs/PoseWithCovarianceStamped``
from the records' ``pose6``, stamped with each image's header time. The message helpers
(:func:`image_from_msg`, :func:`camera_from_info`, :func:`odometry_pose`,
:func:`imu_attitude_deg`, :func:`fill_pose_message`) take any object with the message's
fields, so a live ``rclpy`` node (``docs/examples/ros2_node.py``) uses them as they are.

Needs the ``ros`` extra (``pip install 'mapmatch[ros]'``) for bags only.
"""

from __future__ import annotations

import bisect
import math
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ..errors import CameraError, ImageError, MapmatchError
from ..geometry import Camera, load_camera
from ..imageio import check_image
from .extras import require_extra
from .frames import FrameInput
from .poses import Extrinsics, matrix_from_quaternion, matrix_rpy, relative_odometry

__all__ = ["image_from_msg", "stamp_ns_of", "camera_from_info", "odometry_pose", "imu_attitude_deg",
           "fill_pose_message", "BagFrames", "PoseBagWriter", "read_pose_bag", "POSE_TYPE", "IMAGE_ENCODINGS"]

POSE_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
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


# ------------------------------------------------------------------ messages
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


# --------------------------------------------------------------------- bags
def _rosbags() -> tuple[Any, Any]:
    highlevel = require_extra("rosbags.highlevel", "ros", "reading a ROS bag")
    typesys = require_extra("rosbags.typesys", "ros", "reading a ROS bag")
    return highlevel, typesys


class _Series:
    """Time-stamped samples, in order, looked up at image stamps."""

    def __init__(self, items: list[tuple[int, Any]]) -> None:
        items.sort(key=lambda it: it[0])
        self.t = [t for t, _ in items]
        self.v = [v for _, v in items]

    def nearest(self, t: int, tolerance_ns: int) -> Any:
        i = bisect.bisect_left(self.t, t)
        best = min((j for j in (i - 1, i) if 0 <= j < len(self.t)), key=lambda j: abs(self.t[j] - t), default=None)
        return None if best is None or abs(self.t[best] - t) > tolerance_ns else self.v[best]

    def planar_at(self, t: int) -> tuple[float, float, float] | None:
        """Linear interpolation of ``(x, y, yaw_deg)`` poses (yaw the short way); None outside."""
        if not self.t or t < self.t[0] or t > self.t[-1]:
            return None
        i = bisect.bisect_left(self.t, t)
        if self.t[i] == t:
            return self.v[i]
        (t0, a), (t1, b) = (self.t[i - 1], self.v[i - 1]), (self.t[i], self.v[i])
        f = (t - t0) / (t1 - t0)
        dyaw = (b[2] - a[2] + 180.0) % 360.0 - 180.0
        return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dyaw


class BagFrames:
    """The frames of a ROS 2 bag (a rosbag2 directory, ``.mcap`` or ``.db3``), in stamp order.

    Odometry, IMU and CameraInfo messages are read first (small); images are read one at a
    time as the frames are iterated.

    Parameters
    ----------
    path : path
        The bag.
    image_topic : str, keyword-only
        ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``.
    odom_topic, imu_topic, camera_info_topic : str or None, keyword-only
        ``nav_msgs/Odometry``: frame i's ``odometry`` is the motion of the odometry's pose
        (interpolated at the image stamps) from frame i − 1 to frame i, in frame i − 1's
        robot frame, moved to the camera's ground point through ``extrinsics``.
        ``sensor_msgs/Imu``: ``attitude_deg`` (tilt, roll) from the sample nearest each
        image (within ``imu_tolerance_s``). ``sensor_msgs/CameraInfo``: :attr:`camera_info`.
    extrinsics : Extrinsics or None, keyword-only
        The camera on the robot (the odometry and IMU are the base's).
    imu_tolerance_s : float, keyword-only

    Raises
    ------
    MapmatchError
        For a bag that cannot be opened, a missing topic or a topic of the wrong type.
    """

    IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")

    def __init__(self, path: str | Path, *, image_topic: str, odom_topic: str | None = None,
                 imu_topic: str | None = None, camera_info_topic: str | None = None,
                 extrinsics: Extrinsics | None = None, imu_tolerance_s: float = 0.05) -> None:
        self._highlevel, typesys = _rosbags()
        self.path = Path(path)
        self.typestore = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
        self.image_topic = image_topic
        self.extrinsics = extrinsics
        self._tol = int(imu_tolerance_s * 1e9)
        self.camera_info: Any = None
        odom, imu = [], []
        reader = self._open()
        try:
            self._connection(reader, image_topic, self.IMAGE_TYPES)
            wanted = {}
            for topic, types in ((odom_topic, ("nav_msgs/msg/Odometry",)), (imu_topic, ("sensor_msgs/msg/Imu",)),
                                 (camera_info_topic, ("sensor_msgs/msg/CameraInfo",))):
                if topic is not None:
                    wanted[topic] = self._connection(reader, topic, types)
            cons = list(wanted.values())
            for con, t, raw in (reader.messages(connections=cons) if cons else ()):
                msg = reader.deserialize(raw, con.msgtype)
                stamp = stamp_ns_of(msg.header) or t
                if con.topic == odom_topic:
                    odom.append((stamp, odometry_pose(msg)))
                elif con.topic == imu_topic:
                    imu.append((stamp, msg))
                elif self.camera_info is None:
                    self.camera_info = msg
        finally:
            reader.close()
        if camera_info_topic is not None and self.camera_info is None:
            raise MapmatchError(f"bag {self.path} has no message on {camera_info_topic}")
        self._odom = _Series(odom) if odom_topic is not None else None
        self._imu = _Series(imu) if imu_topic is not None else None

    def _open(self) -> Any:
        try:
            reader = self._highlevel.AnyReader([self.path], default_typestore=self.typestore)
            reader.open()
        except Exception as exc:  # rosbags' own errors, a missing path
            raise MapmatchError(f"cannot open bag {self.path}: {exc}") from None
        return reader

    def _connection(self, reader: Any, topic: str, types: Sequence[str]) -> Any:
        cons = [c for c in reader.connections if c.topic == topic]
        if not cons:
            have = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
            raise MapmatchError(f"bag {self.path} has no topic {topic} (topics: {have})")
        if cons[0].msgtype not in types:
            raise MapmatchError(f"bag topic {topic} is {cons[0].msgtype}, expected {' or '.join(types)}")
        return cons[0]

    def camera(self, *, camera: Any = None) -> Camera:
        """``camera.json`` of the bag's CameraInfo (placed by the extrinsics or ``camera``)."""
        if self.camera_info is None:
            raise MapmatchError("no --camera-info-topic was read")
        return camera_from_info(self.camera_info, extrinsics=self.extrinsics, camera=camera)

    def __iter__(self) -> Iterator[FrameInput]:
        reader = self._open()
        try:
            con = self._connection(reader, self.image_topic, self.IMAGE_TYPES)
            previous = None
            for i, (c, t, raw) in enumerate(reader.messages(connections=[con])):
                source = f"{self.path}:{self.image_topic}#{i}"
                try:
                    msg = reader.deserialize(raw, c.msgtype)
                except Exception as exc:  # a truncated or corrupt message: its odometry still counts
                    readings, previous = self._readings(t, previous)
                    yield FrameInput(i, source, error=f"cannot deserialize image message {i}: {exc}",
                                     stamp=t / 1e9, stamp_ns=t, readings=readings)
                    continue
                ns = stamp_ns_of(msg.header) or t
                readings, pose = self._readings(ns, previous)
                previous = pose
                yield FrameInput(i, source, (lambda msg=msg: image_from_msg(msg)), stamp=ns / 1e9, stamp_ns=ns,
                                 readings=readings)
        finally:
            reader.close()

    def _readings(self, ns: int, previous: Any) -> tuple[dict[str, Any], Any]:
        out: dict[str, Any] = {}
        pose = None
        if self._odom is not None:
            pose = self._odom.planar_at(ns)
            if pose is not None and previous is not None:
                rel = relative_odometry(previous, pose)
                out["odometry"] = self.extrinsics.camera_odometry(rel) if self.extrinsics is not None else rel
        if self._imu is not None:
            msg = self._imu.nearest(ns, self._tol)
            if msg is not None:
                out["attitude_deg"] = imu_attitude_deg(msg, self.extrinsics)
        return out, pose


class PoseBagWriter:
    """Write records as ``geometry_msgs/PoseWithCovarianceStamped`` into a new rosbag2.

    Parameters
    ----------
    path : path
        A rosbag2 directory that must not exist yet.
    topic : str, keyword-only
    storage : {"mcap", "sqlite3"}, keyword-only

    Records without ``pose6`` (error records) are skipped; :attr:`written` counts the rest.
    """

    def __init__(self, path: str | Path, *, topic: str = "/mapmatch/pose", storage: str = "mcap") -> None:
        rosbag2 = require_extra("rosbags.rosbag2", "ros", "writing a ROS bag")
        typesys = require_extra("rosbags.typesys", "ros", "writing a ROS bag")
        self.typestore = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
        plugins = {"mcap": rosbag2.StoragePlugin.MCAP, "sqlite3": rosbag2.StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise MapmatchError(f"bag storage must be mcap or sqlite3, got {storage!r}")
        self.path = Path(path)
        if self.path.exists():
            raise MapmatchError(f"--out-bag {self.path} exists already (a new bag is written)")
        kw = {"version": rosbag2.Writer.VERSION_LATEST} if hasattr(rosbag2.Writer, "VERSION_LATEST") else {}
        try:
            self._writer = rosbag2.Writer(self.path, storage_plugin=plugins[storage], **kw)
            self._writer.open()
        except Exception as exc:
            raise MapmatchError(f"cannot write bag {self.path}: {exc}") from None
        self._con = self._writer.add_connection(topic, POSE_TYPE, typestore=self.typestore)
        self.written = 0

    def _message(self) -> Any:
        T = self.typestore.types
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                           orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        return T[POSE_TYPE](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)))

    def write(self, record: Mapping[str, Any]) -> bool:
        """Write one record's pose; False (nothing written) for a record without ``pose6``."""
        if "error" in record or record.get("pose6") is None:
            return False
        msg = fill_pose_message(self._message(), record)
        t = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        self._writer.write(self._con, t, self.typestore.serialize_cdr(msg, POSE_TYPE))
        self.written += 1
        return True

    def close(self) -> None:
        """Finish the bag (its metadata is written here)."""
        self._writer.close()

    def __enter__(self) -> PoseBagWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def read_pose_bag(path: str | Path, *, topic: str = "/mapmatch/pose") -> list[dict[str, Any]]:
    """The pose messages of a bag as dicts: ``stamp_ns``, ``frame_id``, ``position_m``,
    ``orientation_xyzw``, ``covariance_6x6`` (what :class:`PoseBagWriter` wrote)."""
    highlevel, typesys = _rosbags()
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    out = []
    with highlevel.AnyReader([Path(path)], default_typestore=store) as reader:
        cons = [c for c in reader.connections if c.topic == topic]
        for con, _t, raw in reader.messages(connections=cons):
            m = reader.deserialize(raw, con.msgtype)
            p, q = m.pose.pose.position, m.pose.pose.orientation
            out.append({"stamp_ns": stamp_ns_of(m.header), "frame_id": m.header.frame_id,
                        "position_m": [p.x, p.y, p.z], "orientation_xyzw": [q.x, q.y, q.z, q.w],
                        "covariance_6x6": [float(v) for v in m.pose.covariance]})
    return out
