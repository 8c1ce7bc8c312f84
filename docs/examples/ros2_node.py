"""A ROS 2 node on top of mapmatch: images (and odometry) in, PoseWithCovarianceStamped out.

A thin example, not run in CI (it needs a ROS 2 install: rclpy and the message packages).
It calls the same function as ``mapmatch locate --bag`` (``StreamLocator.process``) and
fills the message with the same helper (``fill_pose_message``), so its poses equal a bag
run's. Run it with the ROS 2 environment sourced and mapmatch installed in that Python::

    python3 docs/examples/ros2_node.py --ros-args \\
        -p plugin:=soccer_field -p heading_deg:=40.0 -p track:=true \\
        -p extrinsics:="0.05,0,0.6,0,30,0" \\
        -r image:=/camera/image_raw -r odom:=/odom -r camera_info:=/camera/camera_info

It subscribes to ``image`` (sensor_msgs/Image), ``odom`` (nav_msgs/Odometry, optional) and
``camera_info`` (sensor_msgs/CameraInfo, when ``use_camera_info`` is true: the locator is
built on the first one), and publishes ``pose`` (geometry_msgs/PoseWithCovarianceStamped)
in ``frame_id`` (default ``map``), of the base when ``extrinsics`` is set. Unlike a bag run,
the odometry of a frame is the latest message at the image's arrival, not interpolated at
its stamp. See docs/integration.md for a robot_localization configuration.
"""

from __future__ import annotations

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from mapmatch import Locator, MapmatchError
from mapmatch.io import Extrinsics, FrameInput, StreamLocator
from mapmatch.io.poses import relative_odometry
from mapmatch.io.ros import camera_from_info, fill_pose_message, image_from_msg, odometry_pose, stamp_ns_of


class MapmatchNode(Node):
    """Locate (or track) every image; publish the pose of each located frame."""

    def __init__(self) -> None:
        super().__init__("mapmatch")
        p = {name: self.declare_parameter(name, default).value for name, default in (
            ("plugin", "soccer_field"), ("camera", ""), ("map", ""), ("heading_deg", 0.0), ("track", True),
            ("frame_id", "map"), ("extrinsics", ""), ("use_camera_info", False), ("seed", 0))}
        self.params = p
        self.extrinsics = Extrinsics.from_spec(p["extrinsics"]) if p["extrinsics"] else None
        self.engine: StreamLocator | None = None
        self.index = 0
        self.last_odom = self.prev_odom = None
        self.pub = self.create_publisher(PoseWithCovarianceStamped, "pose", 10)
        self.create_subscription(Image, "image", self.on_image, 5)
        self.create_subscription(Odometry, "odom", self.on_odom, 50)
        if p["use_camera_info"]:
            self.create_subscription(CameraInfo, "camera_info", self.on_camera_info, 1)
        else:
            self.build(p["camera"] or None)

    def build(self, camera) -> None:
        p = self.params
        options = {"map": p["map"]} if p["map"] else {}
        loc = Locator(p["plugin"], camera=camera, **options)
        self.engine = StreamLocator(loc, track=p["track"], heading_deg=p["heading_deg"], seed=p["seed"],
                                    frame_id=p["frame_id"], extrinsics=self.extrinsics)
        self.get_logger().info(f"mapmatch ready: {p['plugin']}, camera {loc.camera}")

    def on_camera_info(self, msg: CameraInfo) -> None:
        if self.engine is None:
            self.build(camera_from_info(msg, extrinsics=self.extrinsics, camera=self.params["camera"] or None))

    def on_odom(self, msg: Odometry) -> None:
        self.last_odom = odometry_pose(msg)

    def on_image(self, msg: Image) -> None:
        if self.engine is None:
            return  # waiting for the CameraInfo
        readings = {}
        if self.last_odom is not None and self.prev_odom is not None:
            rel = relative_odometry(self.prev_odom, self.last_odom)
            readings["odometry"] = self.extrinsics.camera_odometry(rel) if self.extrinsics is not None else rel
        self.prev_odom = self.last_odom
        ns = stamp_ns_of(msg.header)
        frame = FrameInput(self.index, f"image#{self.index}", lambda: image_from_msg(msg), stamp=ns / 1e9,
                           stamp_ns=ns, readings=readings)
        self.index += 1
        record = self.engine.process(frame)
        if "error" in record:
            self.get_logger().warning(f"frame {record['index']}: {record['error']}")
            return
        try:
            self.pub.publish(fill_pose_message(PoseWithCovarianceStamped(), record))
        except MapmatchError as exc:
            self.get_logger().warning(str(exc))


def main() -> None:
    rclpy.init()
    node = MapmatchNode()
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
