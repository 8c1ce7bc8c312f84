"""ROS 2 bags: a bag written with rosbags → ``mapmatch locate --bag`` → the output bag read back."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags")

from mapmatch import MapmatchError  # noqa: E402
from mapmatch.cli import main  # noqa: E402
from mapmatch.io.conventions import pose_covariance_6x6  # noqa: E402
from mapmatch.io.poses import Extrinsics  # noqa: E402
from mapmatch.io.ros import BagFrames, camera_from_info, image_from_msg, read_pose_bag  # noqa: E402
from mapmatch.tracking import predict_pose  # noqa: E402
from mapmatch.testing import camera_file

soccer = pytest.importorskip("mapmatch_soccer_field.plugin")

T0 = 1_700_000_000 * 10**9  # image i at T0 + i · 100 ms
EXTRINSICS = "0.05,0,0.6,0,30,0"  # the camera 5 cm ahead of the base, 0.6 m up, 30° down
START, STEP, N = (-1.5, 0.8, -20.0), (0.15, 0.0, 3.0), 4


@pytest.fixture(scope="module")
def walk(tmp_path_factory, ros):
    """A bag of a robot walking: images (rendered by the soccer plugin), odometry at twice the
    image rate, one CameraInfo; and the same frames as PNG files."""
    d = tmp_path_factory.mktemp("bag")
    cam = soccer.default_camera()
    ext = Extrinsics.from_spec(EXTRINSICS)
    base, msgs, truth = np.array(START), [], []
    for i in range(N):
        ns = T0 + i * 100_000_000
        cpose = predict_pose(base, ext.planar())  # the camera = base ∘ E
        img = soccer.render(cam, x=cpose[0], y=cpose[1], heading_deg=cpose[2], rng=i)
        cv2.imwrite(str(d / f"f{i}.png"), img)
        msgs.append(("/cam/image", ns, ros.image(img, ns)))
        msgs.append(("/odom", ns, ros.odometry(base, ns)))
        nxt = predict_pose(base, STEP)
        half = predict_pose(base, (STEP[0] / 2, 0.0, STEP[2] / 2))  # a sample between the images
        msgs.append(("/odom", ns + 50_000_000, ros.odometry(half, ns + 50_000_000)))
        truth.append((base.copy(), cpose))
        base = nxt
    msgs.append(("/cam/info", T0 - 1, ros.camera_info(cam, T0 - 1)))
    ros.write(d / "walk", msgs)
    (d / "camera.json").write_text(json.dumps(cam.to_dict()))
    return d, truth


def _records(out: str) -> list[dict]:
    return [json.loads(ln) for ln in out.splitlines() if ln.strip()]


def test_bag_round_trip_matches_the_truth_and_the_json_path(walk, capsys):
    d, truth = walk
    argv = ["--camera", str(d / "camera.json"), "--extrinsics", EXTRINSICS, "--track", "--heading-deg",
            str(START[2] + 5.0), "--seed", "3"]
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--bag", str(d / "walk"), "--image-topic", "/cam/image", "--odom-topic", "/odom",
                 "--camera-info-topic", "/cam/info", "--out-bag", str(d / "out"), "--frame-id", "map", *argv]) == 0
    recs = _records(capsys.readouterr().out)
    poses = read_pose_bag(d / "out")
    assert len(poses) == len(recs) == N and [r["index"] for r in recs] == list(range(N))
    for i, (rec, msg) in enumerate(zip(recs, poses)):
        base, cpose = truth[i]
        assert msg["stamp_ns"] == rec["stamp_ns"] == T0 + i * 100_000_000 and msg["frame_id"] == "map"
        # the JSON line and the bag carry the same doubles
        assert msg["position_m"] == rec["pose6"]["position_m"]
        assert msg["orientation_xyzw"] == rec["pose6"]["orientation_xyzw"]
        assert msg["covariance_6x6"] == rec["pose6"]["covariance_6x6"]
        # the base (through the extrinsics) near the truth; the camera's fix near its truth
        assert math.hypot(msg["position_m"][0] - base[0], msg["position_m"][1] - base[1]) < 0.1, (i, msg, base)
        assert math.hypot(rec["x"] - cpose[0], rec["y"] - cpose[1]) < 0.1
        assert abs(msg["position_m"][2]) < 0.02 and rec["pose6"]["of"] == "base"
        yaw = math.degrees(2 * math.atan2(msg["orientation_xyzw"][2], msg["orientation_xyzw"][3]))
        assert abs((yaw - base[2] + 180) % 360 - 180) < 2.0
        # the covariance is the record's 3 × 3 moved to the base, in ROS's order and units
        C = np.array(msg["covariance_6x6"]).reshape(6, 6)
        J = Extrinsics.from_spec(EXTRINSICS).base_planar_jacobian(rec["heading_deg"])
        expect = pose_covariance_6x6(rec["covariance"])
        expect[np.ix_([0, 1, 5], [0, 1, 5])] = J @ expect[np.ix_([0, 1, 5], [0, 1, 5])] @ J.T
        assert np.allclose(C, expect, rtol=1e-12, atol=0) and np.allclose(C, C.T)
    assert recs[1]["mode"] == "track" and recs[0]["mode"] == "global"
    # the same frames from PNG files, their odometry and stamps in --frame-data: the same records
    frames = list(BagFrames(d / "walk", image_topic="/cam/image", odom_topic="/odom",
                            extrinsics=Extrinsics.from_spec(EXTRINSICS)))
    log = d / "log.jsonl"
    log.write_text("".join(json.dumps({k: v for k, v in {"odometry": f.readings.get("odometry"),
                                                         "timestamp": f.stamp}.items() if v is not None}) + "\n"
                           for f in frames))
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--images", str(d / "f*.png"), "--frame-data", str(log), *argv]) == 0
    again = _records(capsys.readouterr().out)
    for a, b in zip(recs, again):
        assert (a["x"], a["y"], a["heading_deg"], a["covariance"], a["pose6"]) == \
               (b["x"], b["y"], b["heading_deg"], b["covariance"], b["pose6"])


def test_odometry_between_frames_is_the_cameras_motion(walk):
    d, truth = walk
    frames = list(BagFrames(d / "walk", image_topic="/cam/image", odom_topic="/odom",
                            extrinsics=Extrinsics.from_spec(EXTRINSICS)))
    assert "odometry" not in frames[0].readings
    for i in range(1, N):
        moved = predict_pose(truth[i - 1][1], frames[i].readings["odometry"])
        assert np.allclose(moved, truth[i][1], atol=1e-9)  # the camera, not the base, moved by it


def test_image_encodings_and_camera_info(ros):
    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    assert np.array_equal(image_from_msg(ros.image(bgr, 0)), bgr)
    assert np.array_equal(image_from_msg(ros.image(bgr[:, :, ::-1], 0, "rgb8")), bgr)
    grey = bgr[:, :, 0].copy()
    assert np.array_equal(image_from_msg(ros.image(grey, 0, "mono8")), np.dstack([grey] * 3))
    uyvy = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_UYVY) if hasattr(cv2, "COLOR_BGR2YUV_UYVY") else None
    if uyvy is not None:
        assert image_from_msg(ros.image(uyvy, 0, "yuv422")).shape == (6, 8, 3)
    else:  # build UYVY by hand: U Y0 V Y1 per pixel pair
        yuv = np.zeros((6, 8, 2), np.uint8)
        yuv[:, :, 0], yuv[:, :, 1] = 128, 100
        out = image_from_msg(ros.image(yuv, 0, "yuv422"))
        assert out.shape == (6, 8, 3) and np.all(np.abs(out.astype(int) - 100) <= 2)
    padded = np.zeros((6, 8 * 3 + 4), np.uint8)  # rows padded to a larger step
    padded[:, :24] = bgr.reshape(6, 24)
    m = ros.image(bgr, 0)
    m.step, m.data = 28, padded.reshape(-1)
    assert np.array_equal(image_from_msg(m), bgr)
    ok, png = cv2.imencode(".png", bgr)
    comp = ros.types["sensor_msgs/msg/CompressedImage"](header=ros.header(0), format="png", data=png.reshape(-1))
    assert np.array_equal(image_from_msg(comp), bgr)
    with pytest.raises(MapmatchError, match="not supported"):
        image_from_msg(ros.image(bgr, 0, "32FC1"))
    cam = soccer.default_camera()
    info = ros.camera_info(cam, 0)
    got = camera_from_info(info, extrinsics=Extrinsics.from_spec(EXTRINSICS))
    assert (got.fx, got.cx, got.width, got.height_m) == (cam.fx, cam.cx, cam.width, 0.6)
    assert got.tilt_deg == pytest.approx(30.0)
    info.distortion_model = "equidistant"
    info.d = np.array([0.1, 0.0, 0.0, 0.0])
    with pytest.raises(MapmatchError, match="equidistant"):
        camera_from_info(info, extrinsics=Extrinsics())


def test_bag_errors_are_one_line(walk, capsys):
    d, _ = walk
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--bag", str(d / "walk"), "--image-topic", "/nope", "--heading-deg", "0"]) == 2
    err = capsys.readouterr().err
    assert "no topic /nope" in err and "/cam/image" in err and "Traceback" not in err
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--bag", str(d / "walk"), "--image-topic", "/odom", "--heading-deg", "0"]) == 2
    assert "expected sensor_msgs/msg/Image" in capsys.readouterr().err
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--bag", str(d / "missing"), "--image-topic", "/x", "--heading-deg", "0"]) == 2
    assert "cannot open bag" in capsys.readouterr().err
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--bag", str(d / "walk"), "--image-topic", "/cam/image", "--heading-deg", "0",
                 "--out-bag", str(d / "walk")]) == 2
    assert "exists already" in capsys.readouterr().err


def test_imu_orientation_is_the_cameras_tilt_and_roll(ros):
    """A base pitched 2° nose-down and rolled 1°, a camera 30° down on it: R_imu · R_base_camera
    has tilt 31.995° and roll 1.178° (camera.json's angles of the composed rotation)."""
    from mapmatch.io.poses import quaternion_from_matrix, rpy_matrix
    from mapmatch.io.ros import imu_attitude_deg

    q = quaternion_from_matrix(rpy_matrix(math.radians(1.0), math.radians(2.0), math.radians(50.0)))
    Q, V = ros.types["geometry_msgs/msg/Quaternion"], ros.types["geometry_msgs/msg/Vector3"]
    imu = ros.types["sensor_msgs/msg/Imu"](header=ros.header(0), orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3]),
                                           orientation_covariance=np.zeros(9), angular_velocity=V(x=0.0, y=0.0, z=0.0),
                                           angular_velocity_covariance=np.zeros(9),
                                           linear_acceleration=V(x=0.0, y=0.0, z=0.0),
                                           linear_acceleration_covariance=np.zeros(9))
    tilt, roll = imu_attitude_deg(imu, Extrinsics.from_spec(EXTRINSICS))
    assert tilt == pytest.approx(31.99486, abs=1e-4) and roll == pytest.approx(1.17842, abs=1e-4)
    assert imu_attitude_deg(imu) == pytest.approx((2.0, 1.0))  # no extrinsics: the IMU's own
    imu.orientation_covariance[0] = -1.0
    with pytest.raises(MapmatchError, match="no orientation"):
        imu_attitude_deg(imu)
