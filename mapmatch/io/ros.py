"""ROS 2 through recorded bags (``rosbags``: pure Python, no ROS install).

Read: ``sensor_msgs/Image`` and ``CompressedImage`` (the frames), ``nav_msgs/Odometry``
(the motion between frames), ``sensor_msgs/Imu`` (the camera's tilt and roll) and
``sensor_msgs/CameraInfo`` (``camera.json``). Write: ``geometry_msgs/PoseWithCovarianceStamped``
from the records' ``pose6``, stamped with each image's header time. The message helpers are
:mod:`mapmatch.io.rosmsg`'s (re-exported here); they take any object with the message's
fields, so a live ``rclpy`` node (``docs/examples/ros2_node.py``) uses them as they are.

Needs the ``ros`` extra (``pip install 'mapmatch[ros]'``) for bags only.
"""

from __future__ import annotations

import bisect
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ..errors import MapmatchError
from ..geometry import Camera
from .extras import require_extra
from .frames import FrameInput
from .poses import Extrinsics, relative_odometry
from .rosmsg import (IMAGE_ENCODINGS, camera_from_info, fill_pose_message, image_from_msg, imu_attitude_deg,
                     odometry_pose, stamp_ns_of)

__all__ = ["image_from_msg", "stamp_ns_of", "camera_from_info", "odometry_pose", "imu_attitude_deg",
           "fill_pose_message", "BagFrames", "PoseBagWriter", "read_pose_bag", "POSE_TYPE", "IMAGE_ENCODINGS"]

POSE_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"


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
