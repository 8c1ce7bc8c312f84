"""Fixtures of the navigation-stack tests: small streams of rendered frames."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from mapmatch.tracking import predict_pose

T0 = 1704067200.0  # 2024-01-01T00:00:00Z: GPS week 2295, 86 418 000 ms


@pytest.fixture(scope="session")
def flight(tmp_path_factory):
    """Three views of a flight over the aerial demo map, half a second apart, with a log
    giving each its compass and Unix time."""
    aerial = pytest.importorskip("mapmatch_aerial.plugin")
    from mapmatch_aerial.sim import demo_map, render_view

    d = tmp_path_factory.mktemp("flight")
    m, cam = demo_map(season=0), aerial.default_camera()
    pose, lines = np.array([m.bounds[0].mean(), m.bounds[1].mean() - 300.0, 70.0]), []
    for i in range(3):
        cv2.imwrite(str(d / f"v{i}.png"), render_view(m, cam, x=pose[0], y=pose[1], heading_deg=pose[2]))
        lines.append({"heading_deg": float(pose[2]) + 2.0, "timestamp": T0 + 0.5 * i})
        pose = predict_pose(pose, (20.0, 0.0, 0.0))  # 40 m/s along the heading
    (d / "log.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    return d


@pytest.fixture(scope="session")
def loc():
    """The soccer field's default Locator, built once: it keeps no state between calls."""
    from mapmatch import Locator

    return Locator("soccer_field")


@pytest.fixture(scope="session")
def ros():
    """Helpers that build ROS 2 messages and bags with rosbags (the test side of a bag)."""
    pytest.importorskip("rosbags")
    import math
    from types import SimpleNamespace

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from mapmatch.io.poses import quaternion_from_matrix, rpy_matrix

    TS = get_typestore(Stores.ROS2_HUMBLE)
    T = TS.types

    def _header(ns: int, frame: str = "") -> object:
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id=frame)

    def _image(img: np.ndarray, ns: int, encoding: str = "bgr8") -> object:
        h, w = img.shape[:2]
        data = np.ascontiguousarray(img).reshape(-1).view(np.uint8)
        return T["sensor_msgs/msg/Image"](header=_header(ns, "camera_optical"), height=h, width=w, encoding=encoding,
                                          is_bigendian=0, step=data.size // h, data=data)

    def _odometry(pose, ns: int) -> object:
        x, y, h = pose
        q = quaternion_from_matrix(rpy_matrix(0.0, 0.0, math.radians(h)))
        P, Q = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
        pw = T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
            position=P(x=float(x), y=float(y), z=0.0), orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3])),
            covariance=np.zeros(36))
        V = T["geometry_msgs/msg/Vector3"]
        tw = T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
            linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)), covariance=np.zeros(36))
        return T["nav_msgs/msg/Odometry"](header=_header(ns, "odom"), child_frame_id="base_link", pose=pw, twist=tw)

    def _camera_info(cam, ns: int) -> object:
        k = np.array([cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1], float)
        roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return T["sensor_msgs/msg/CameraInfo"](header=_header(ns, "camera_optical"), height=cam.height, width=cam.width,
                                               distortion_model="plumb_bob", d=np.zeros(5), k=k,
                                               r=np.eye(3).reshape(-1),
                                               p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)

    def _write(path, topic_msgs):
        with Writer(path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP) as w:
            cons = {}
            for topic, ns, msg in sorted(topic_msgs, key=lambda m: m[1]):
                if topic not in cons:
                    cons[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
                w.write(cons[topic], ns, TS.serialize_cdr(msg, msg.__msgtype__))

    return SimpleNamespace(types=T, store=TS, header=_header, image=_image, odometry=_odometry,
                           camera_info=_camera_info, write=_write)
