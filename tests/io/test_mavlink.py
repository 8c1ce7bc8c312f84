"""MAVLink: a pymavlink listener on 127.0.0.1 decodes what ``mapmatch locate --mavlink`` sends."""

from __future__ import annotations

import json
import math
import socket

import cv2
import numpy as np
import pytest

pytest.importorskip("pymavlink")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from mapmatch.cli import main  # noqa: E402
from mapmatch.io.conventions import horizontal_accuracy_m, true_north_in_grid_deg  # noqa: E402
from mapmatch.io.mavlink import MavlinkSender, gps_input_fields, local_ned_fields  # noqa: E402
from mapmatch.io.poses import body_rotation, quaternion_from_matrix  # noqa: E402
from mapmatch.testing import camera_file

T0 = 1704067200.0  # as the flight fixture (conftest): 2024-01-01T00:00:00Z, GPS week 2295


class Listener:
    """A UDP socket on 127.0.0.1 and a MAVLink 2 parser: what an autopilot would hear."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.5)
        self.url = f"udpout:127.0.0.1:{self.sock.getsockname()[1]}"
        self.parser = mavlink.MAVLink(None)

    def messages(self) -> list:
        out = []
        while True:
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                return out
            out += self.parser.parse_buffer(data) or []

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def listener():
    lst = Listener()
    yield lst
    lst.close()


def _records(out: str) -> list[dict]:
    return [json.loads(ln) for ln in out.splitlines() if ln.strip()]


def test_gps_input_carries_the_json_answer(flight, listener, capsys):
    d = flight
    assert main(["locate", "--camera", camera_file(d, "aerial"), "--map", "demo", "--plugin", "aerial", "--images", str(d / "v*.png"), "--frame-data", str(d / "log.jsonl"),
                 "--mavlink", listener.url, "--mavlink-time", "stamp", "--ground-alt-m", "400"]) == 0
    recs = _records(capsys.readouterr().out)
    msgs = listener.messages()
    assert msgs and msgs[0].get_type() == "HEARTBEAT" and msgs[0].type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    gps = [m for m in msgs if m.get_type() == "GPS_INPUT"]
    assert len(gps) == len(recs) == 3
    for i, (m, r) in enumerate(zip(gps, recs)):
        assert abs(m.lat / 1e7 - r["lat"]) <= 1e-7 and abs(m.lon / 1e7 - r["lon"]) <= 1e-7
        assert (m.time_week, m.time_week_ms) == (2295, 86_418_000 + 500 * i)
        assert m.time_usec == round((T0 + 0.5 * i) * 1e6)
        assert m.fix_type == 3 and m.alt == pytest.approx(400.0 + r["pose6"]["position_m"][2], abs=1e-3)
        assert m.horiz_accuracy == pytest.approx(horizontal_accuracy_m(r["covariance"]), rel=1e-6)
        assert m.hdop == pytest.approx(m.horiz_accuracy, rel=1e-6)  # uere 1 m
        north = true_north_in_grid_deg(r["crs"], r["lon"], r["lat"])
        assert m.yaw == round(((90.0 - r["heading_deg"]) - north) % 360 * 100) % 36000
        assert m.ignore_flags & mavlink.GPS_INPUT_IGNORE_FLAG_ALT == 0
        assert m.ignore_flags & mavlink.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY
        moving = bool(m.ignore_flags & mavlink.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ) is False
        assert moving == (i > 0)  # the first fix has no velocity
        if i:
            assert math.hypot(m.vn, m.ve) == pytest.approx(40.0, abs=6.0)
            course = math.degrees(math.atan2(m.ve, m.vn)) % 360  # true course, clockwise from north
            assert abs((course - (20.0 - north) + 180) % 360 - 180) < 10  # grid course 20° (heading 70°)


def test_local_ned_messages_and_their_conventions(flight, listener, capsys):
    d = flight
    assert main(["locate", "--camera", camera_file(d, "aerial"), "--map", "demo", "--plugin", "aerial", "--images", str(d / "v0.png"), "--heading-deg", "72",
                 "--mavlink", listener.url, "--mavlink-message", "odometry", "--mavlink-origin", "0,0"]) == 0
    r = _records(capsys.readouterr().out)[0]
    odo = [m for m in listener.messages() if m.get_type() == "ODOMETRY"]
    assert len(odo) == 1
    m, p = odo[0], r["pose6"]["position_m"]
    assert (m.x, m.y, m.z) == pytest.approx((p[1], p[0], -p[2]), rel=1e-7)  # float32: north = y, east = x
    assert m.frame_id == mavlink.MAV_FRAME_LOCAL_NED and m.child_frame_id == mavlink.MAV_FRAME_BODY_FRD
    w, x, y, z = m.q
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert math.degrees(yaw) == pytest.approx(90.0 - r["heading_deg"], abs=1e-4)  # clockwise from north
    C = np.array(r["pose6"]["covariance_6x6"]).reshape(6, 6)
    assert m.pose_covariance[0] == pytest.approx(C[1, 1], rel=1e-6) and m.pose_covariance[6] == pytest.approx(C[0, 0])
    assert m.pose_covariance[5] == pytest.approx(-C[1, 5], rel=1e-6)  # cov(north, yaw) = −cov(y, yaw_ENU)
    assert m.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_VISION and 1 <= m.quality <= 100
    assert math.isnan(m.vx) and math.isnan(m.velocity_covariance[0])
    sender = MavlinkSender(listener.url, message="vision_position_estimate")  # the CLI's sink, on that record
    assert sender.send(r) == "VISION_POSITION_ESTIMATE"
    sender.close()
    v = [m for m in listener.messages() if m.get_type() == "VISION_POSITION_ESTIMATE"][0]
    origin = [round(c) for c in r["pose6"]["position_m"][:2]]  # the first fix, rounded
    assert (v.x, v.y) == pytest.approx((r["pose6"]["position_m"][1] - origin[1],
                                        r["pose6"]["position_m"][0] - origin[0]), abs=1e-3)
    assert v.yaw == pytest.approx(math.radians(90.0 - r["heading_deg"]), abs=1e-6)
    assert v.pitch == pytest.approx(-math.radians(r["pitch_deg"]), abs=1e-6)  # 75° down is FRD pitch −75°


def test_worked_values_of_the_fields():
    """A pinned record: camera at ENU (10, 20, 3) facing east, level → NED (20, 10, −3), yaw +π/2."""
    R = body_rotation(0.0, 0.0, 0.0)
    rec = {"index": 0, "stamp": T0, "x": 10.0, "y": 20.0, "heading_deg": 0.0, "confident": True, "lat": 47.0,
           "lon": -99.5, "covariance": [[4.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
           "pose6": {"position_m": [10.0, 20.0, 3.0], "orientation_xyzw": list(quaternion_from_matrix(R)),
                     "rpy_deg": [0.0, 0.0, 0.0], "covariance_6x6": None}}
    f = local_ned_fields(rec, [0.0, 0.0, 0.0])
    assert f["position_ned_m"] == [20.0, 10.0, -3.0]
    assert f["rpy_rad"] == pytest.approx([0.0, 0.0, math.pi / 2])
    assert math.isnan(f["covariance21"][0])
    g = gps_input_fields(rec, time_s=T0)
    assert (g["lat"], g["lon"], g["time_week"], g["time_week_ms"]) == (470000000, -995000000, 2295, 86_418_000)
    assert g["yaw"] == 9000 and g["horiz_accuracy"] == 2.0 and g["fix_type"] == 2  # no ground altitude: 2-D
    rec["pose6"]["rpy_deg"] = [0.0, 0.0, 90.0]  # facing north: 36000, never 0 ("no yaw")
    assert gps_input_fields(rec, time_s=T0)["yaw"] == 36000
    rec["confident"] = False
    assert gps_input_fields(rec, time_s=T0)["fix_type"] == 1


def test_mavlink_errors_are_one_line(tmp_path, capsys):
    from mapmatch_soccer_field.plugin import default_camera, render

    cv2.imwrite(str(tmp_path / "f.png"), render(default_camera(), x=0.5, y=0.5, heading_deg=10.0, rng=0))
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(tmp_path / "f.png"), "--heading-deg", "10", "--mavlink",
                 "udpout:127.0.0.1:9"]) == 2  # GPS_INPUT on a map without lat/lon
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "GPS_INPUT needs lat/lon" in err
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(tmp_path / "f.png"), "--heading-deg", "10", "--mavlink",
                 "udpout:127.0.0.1:9", "--mavlink-message", "odometry", "--mavlink-origin", "1,x"]) == 2
    assert "--mavlink-origin needs X,Y" in capsys.readouterr().err
