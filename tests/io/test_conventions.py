"""Frames and units where mapmatch meets ROS and MAVLink: worked values, pinned."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch import MapmatchError
from mapmatch.geometry import rotation_matrix
from mapmatch.io.conventions import (aviation_to_heading_deg, covariance_enu_to_ned, enu_to_ned, gps_week_ms,
                                     heading_to_aviation_deg, heading_to_ned_yaw_rad, horizontal_accuracy_m,
                                     ned_to_enu, pose_covariance_6x6, rotation_enu_flu_to_ned_frd,
                                     true_north_in_grid_deg, upper_triangle)
from mapmatch.io.poses import (OPTICAL_FROM_BODY, Extrinsics, body_rotation, compose_odometry, matrix_from_quaternion,
                               matrix_rpy, quaternion_from_matrix, relative_odometry, rpy_matrix)
from mapmatch.tracking import predict_pose


@pytest.mark.parametrize("heading, aviation, yaw", [(0.0, 90.0, math.pi / 2), (90.0, 0.0, 0.0),
                                                    (-135.0, 225.0, -3 * math.pi / 4), (180.0, 270.0, -math.pi / 2),
                                                    (45.0, 45.0, math.pi / 4)])
def test_heading_aviation_and_ned_yaw(heading, aviation, yaw):
    assert heading_to_aviation_deg(heading) == pytest.approx(aviation)
    assert aviation_to_heading_deg(aviation) == pytest.approx(heading if heading != -180 else 180)
    assert heading_to_ned_yaw_rad(heading) == pytest.approx(yaw)


def test_enu_ned_positions():
    assert enu_to_ned([10.0, 20.0, 3.0]).tolist() == [20.0, 10.0, -3.0]
    assert ned_to_enu([20.0, 10.0, -3.0]).tolist() == [10.0, 20.0, 3.0]


def test_camera_body_rotation_is_the_projection_formulas():
    for h, t, r in [(0, 30, 0), (-60, 30, 5), (137, 89.5, -3)]:
        assert np.allclose(body_rotation(h, t, r) @ OPTICAL_FROM_BODY, rotation_matrix(h, t, r))


@pytest.mark.parametrize("heading, ned_yaw_deg", [(90.0, 0.0), (0.0, 90.0), (-90.0, 180.0)])
def test_attitude_in_ned_frd(heading, ned_yaw_deg):
    """Tilt 30° down (FLU pitch +30) is FRD pitch −30 (nose down); roll keeps its sign."""
    roll, pitch, yaw = matrix_rpy(rotation_enu_flu_to_ned_frd(body_rotation(heading, 30.0, 5.0)))
    assert math.degrees(roll) == pytest.approx(5.0)
    assert math.degrees(pitch) == pytest.approx(-30.0)
    assert abs(math.degrees(yaw) - ned_yaw_deg) % 360 == pytest.approx(0.0, abs=1e-9)


def test_quaternions_round_trip_with_w_positive():
    R = rpy_matrix(0.1, -0.4, 2.9)
    q = quaternion_from_matrix(R)
    assert q[3] >= 0 and math.isclose(sum(c * c for c in q), 1.0)
    assert np.allclose(matrix_from_quaternion(q), R)
    assert quaternion_from_matrix(np.eye(3)) == (0.0, 0.0, 0.0, 1.0)
    assert np.allclose(quaternion_from_matrix(rpy_matrix(0, 0, math.pi / 2)), [0, 0, math.sqrt(0.5), math.sqrt(0.5)])
    with pytest.raises(MapmatchError):
        matrix_from_quaternion([0, 0, 0, 0])


def test_odometry_composition_and_relative_motion():
    assert compose_odometry((1.0, 0.0, 90.0), (1.0, 0.0, 0.0)) == pytest.approx((1.0, 1.0, 90.0))
    p0 = np.array([1.0, 2.0, 30.0])
    a, b = (0.3, -0.1, 12.0), (0.2, 0.05, -4.0)
    p2 = predict_pose(predict_pose(p0, a), b)
    assert np.allclose(predict_pose(p0, compose_odometry(a, b)), p2)  # two steps = their composition
    assert np.allclose(relative_odometry(p0, p2), compose_odometry(a, b))


def test_extrinsics_move_poses_and_odometry_to_the_base():
    e = Extrinsics.from_xyz_rpy([0.1, 0.0, 0.6], [0.0, 30.0, 0.0])
    keys = e.camera_keys()
    assert keys["height_m"] == 0.6 and keys["tilt_deg"] == pytest.approx(30.0) and keys["roll_deg"] == 0.0
    assert e.base_planar(1.0, 2.0, 90.0) == pytest.approx((1.0, 1.9, 90.0))
    # the base turns 90° on the spot: the camera, 0.1 m ahead, swings to its left
    assert e.camera_odometry((0.0, 0.0, 90.0)) == pytest.approx((-0.1, 0.1, 90.0))
    R, p = e.base_pose(body_rotation(90.0, 30.0, 0.0), np.array([1.0, 2.0, 0.6]))
    assert np.allclose(p, [1.0, 1.9, 0.0]) and np.allclose(R, rpy_matrix(0, 0, math.pi / 2))
    # the same camera given as ROS's optical frame
    opt = Extrinsics.from_xyz_rpy([0.1, 0.0, 0.6], [-120.0, 0.0, -90.0], optical=True)
    assert np.allclose(opt.rotation, e.rotation)
    assert Extrinsics.from_spec("0.1,0,0.6,0,30,0").camera_keys() == pytest.approx(keys)
    assert np.allclose(Extrinsics.from_spec({"xyz_m": [0, 0, 1], "quaternion_xyzw": [0, 0, 0, 1]}).rotation, np.eye(3))
    for bad in ("1,2,3", {"xyz_m": [0, 0]}, {"xyz_m": [0, 0, 1], "rpy_deg": [0, 0, 0], "scale": 2}):
        with pytest.raises(MapmatchError):
            Extrinsics.from_spec(bad)


def test_covariances_in_ros_and_ned_order():
    C = np.array([[0.01, 0.002, 0.03], [0.002, 0.04, -0.05], [0.03, -0.05, 4.0]])  # m², m·deg, deg²
    C6 = pose_covariance_6x6(C)
    r = math.pi / 180
    assert C6[0, 0] == 0.01 and C6[1, 1] == 0.04 and C6[0, 1] == 0.002
    assert C6[5, 5] == pytest.approx(4.0 * r * r) and C6[0, 5] == pytest.approx(0.03 * r)
    assert C6[2, 2] == C6[3, 3] == C6[4, 4] == 1e6 and C6[2, 5] == 0.0
    N = covariance_enu_to_ned(C6)
    assert N[0, 0] == 0.04 and N[1, 1] == 0.01 and N[0, 1] == 0.002  # north = y, east = x
    assert N[1, 5] == pytest.approx(-0.03 * r)  # yaw turns the other way
    tri = upper_triangle(np.arange(36.0).reshape(6, 6))
    assert len(tri) == 21 and tri[:7] == [0, 1, 2, 3, 4, 5, 7] and tri[-1] == 35
    assert horizontal_accuracy_m(np.diag([4.0, 1.0, 9.0])) == 2.0


def test_gps_time_and_true_north():
    assert gps_week_ms(1704067200.0) == (2295, 86_418_000)  # 2024-01-01T00:00:00Z, a Monday
    assert gps_week_ms(315964800.0 - 18) == (0, 0)
    assert true_north_in_grid_deg("EPSG:32633", 15.0, 45.0) == pytest.approx(0.0, abs=1e-6)  # central meridian
    # 3° west of it at 45° N: true north is 3·sin 45° = 2.12° clockwise from grid north
    assert true_north_in_grid_deg("EPSG:32633", 12.0, 45.0) == pytest.approx(2.1223, abs=1e-3)
