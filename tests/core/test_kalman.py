"""The tracker's motion model as pure functions: predict, process noise, update."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.errors import MapmatchError
from mapmatch.tracking import kalman


def test_odometry_moves_the_pose_in_the_robot_frame():
    np.testing.assert_allclose(kalman.predict_pose(np.array([1.0, 2.0, 90.0]), (0.5, 0.2, 10.0)),
                               [0.8, 2.5, 100.0], atol=1e-12)
    np.testing.assert_allclose(kalman.predict_pose(np.array([0.0, 0.0, 175.0]), (0.0, 0.0, 10.0)),
                               [0.0, 0.0, -175.0], atol=1e-12)
    p = np.array([1.0, 1.0, 0.0])
    assert kalman.predict_pose(p, None) is not p and np.array_equal(kalman.predict_pose(p, None), p)
    for bad in ((1.0, 2.0), (1.0, math.nan, 0.0), "abc"):
        with pytest.raises(MapmatchError, match="odometry"):
            kalman.predict_pose(p, bad)


def test_prediction_adds_the_process_noise():
    P = np.diag([1e-4, 1e-4, 1.0])
    Q = kalman.motion_noise((0.06, 0.08, -10.0), (0.005, 0.15, 0.5, 0.1))  # 10 cm, 10° turned
    assert np.allclose(np.diag(Q), [0.02 ** 2, 0.02 ** 2, 1.5 ** 2]) and np.count_nonzero(Q - np.diag(np.diag(Q))) == 0
    assert np.allclose(np.diag(kalman.motion_noise(None, (0.005, 0.15, 0.5, 0.1))), [0.005 ** 2, 0.005 ** 2, 0.25])
    x, P1 = kalman.predict(np.zeros(3), P, (0.1, 0.0, 0.0), Q)
    np.testing.assert_allclose(x, [0.1, 0.0, 0.0]) and np.testing.assert_allclose(P1, P + Q)
    assert kalman.predict(np.zeros(3), None, None, Q)[1] is None  # no estimate yet
    assert kalman.predict(np.zeros(3), P, None, None)[1] is P  # no noise model: unchanged


def test_update_is_the_kalman_update_and_the_prior_holds_the_flat_direction():
    """Prior (0, 0, 10°) with σ = (1 cm, 1 cm, 1°); the fix (2 cm, 50 cm, 12°) is sure in x
    (1 cm), says nothing in y (1 m: a line along y) and has σ 1° in heading."""
    x, P = kalman.update(np.array([0.0, 0.0, 10.0]), np.diag([1e-4, 1e-4, 1.0]), np.array([0.02, 0.5, 12.0]),
                         np.diag([1e-4, 1.0, 1.0]))
    assert x[0] == pytest.approx(0.01)                    # equal weights: half-way
    assert x[1] == pytest.approx(0.5 * 1e-4 / 1.0001)     # the prior holds y
    assert x[2] == pytest.approx(11.0)
    assert np.allclose(np.diag(P), [5e-5, 1e-4 / 1.0001, 0.5]) and np.allclose(P, P.T)
    # headings across ±180° fuse the short way round
    x, _ = kalman.update(np.array([0.0, 0.0, 179.0]), np.diag([1e-4, 1e-4, 1.0]), np.array([0.0, 0.0, -179.0]),
                         np.diag([1e-4, 1e-4, 1.0]))
    assert abs(abs(x[2]) - 180.0) < 1e-9
    # no prior covariance, or none for the fix: the fix as it is
    R = np.diag([1e-4, 1e-4, 1.0])
    x, P = kalman.update(np.zeros(3), None, np.array([0.3, 0.2, 5.0]), R)
    assert np.allclose(x, [0.3, 0.2, 5.0]) and np.array_equal(P, R) and P is not R
    x, P = kalman.update(np.zeros(3), R, np.array([0.3, 0.2, 5.0]), None)
    assert np.allclose(x, [0.3, 0.2, 5.0]) and P is None


def test_update_takes_the_fix_when_it_would_overshoot_it():
    """A prior whose y is sure to 1 cm and correlated with x (a view along a line); the fix
    lies 15 cm along y. The plain update would move x by 1.4 m, ten times as far as the fix
    is: an extrapolation of a correlation. The fix is taken instead."""
    P = np.array([[0.0979, 0.0023, -0.0454], [0.0023, 1e-4, -0.0009], [-0.0454, -0.0009, 0.3666]])
    R = np.diag([7.0, 1e-4, 0.2591])
    z, x0 = np.array([-1.913, 1.558, 93.37]), np.array([-1.912, 1.412, 94.296])
    K = np.linalg.solve(P + R, P).T
    assert math.hypot(*(K @ (z - x0))[:2]) > 1.0  # the plain update's step
    x, Pn = kalman.update(x0, P.copy(), z, R)
    assert np.allclose(x, z) and np.allclose(Pn, R)
    # without the correlation the update stays short of the fix, and is kept
    x, _ = kalman.update(x0, np.diag(np.diag(P)), z, R)
    assert x[1] == pytest.approx(1.412 + 0.146 * 0.5, abs=1e-3) and x[0] == pytest.approx(-1.912, abs=1e-3)


def test_relative_motion_is_the_inverse_of_predict_pose():
    gen = np.random.default_rng(4)
    for _ in range(50):
        start = np.array([*gen.uniform(-5, 5, 2), gen.uniform(-180, 180)])
        odo = (float(gen.uniform(-1, 1)), float(gen.uniform(-1, 1)), float(gen.uniform(-179, 179)))
        back = kalman.relative_motion(start, kalman.predict_pose(start, odo))
        np.testing.assert_allclose(back, odo, atol=1e-9)
    # 1 m north of a robot facing north is 1 m ahead of it
    np.testing.assert_allclose(kalman.relative_motion(np.array([2.0, 0.0, 90.0]), np.array([2.0, 1.0, 80.0])),
                               [1.0, 0.0, -10.0], atol=1e-12)


def test_the_filter_learns_the_odometrys_scale_from_fixes_and_corrects_the_odometry_with_it():
    """A vehicle moves 10 m a frame along x; its odometry says 10.5 m (5 % too long). Fixes of the
    true position (σ 2 m) pull the scale state b (true = (1 + b) × reported) to 1/1.05 − 1."""
    x, b = np.zeros(3), 0.0
    P = np.diag([4.0, 4.0, 1.0, 0.05 ** 2])
    Q = np.diag([0.25, 0.25, 0.01])
    R = np.diag([4.0, 4.0, 1.0])
    for k in range(1, 41):
        x, P = kalman.predict_scaled(x, b, P, (10.5, 0.0, 0.0), Q)
        x, b, P = kalman.update_scaled(x, b, P, np.array([10.0 * k, 0.0, 0.0]), R)
    assert b == pytest.approx(1 / 1.05 - 1, abs=2e-3)
    assert math.sqrt(P[3, 3]) < 0.01  # its σ: from the prior's 5 % to under 1 %
    # dead reckoning 20 frames on: the corrected odometry stays within a few metres; uncorrected, 5 % off
    xp = x.copy()
    for _ in range(20):
        xp, P = kalman.predict_scaled(xp, b, P, (10.5, 0.0, 0.0), Q)
    assert abs(xp[0] - 600.0) < 5.0 < abs(kalman.predict_pose(x, (210.0, 0.0, 0.0))[0] - 600.0)
    # the scale's column of F: ∂(x, y)/∂b is the odometry turned into the map, so a heading of 90°
    # moves the uncertainty to y
    _, P90 = kalman.predict_scaled(np.array([0.0, 0.0, 90.0]), 0.0, np.diag([0.0, 0.0, 0.0, 0.01]),
                                   (10.0, 0.0, 0.0), None)
    assert P90[1, 1] == pytest.approx(1.0) and P90[0, 0] == pytest.approx(0.0, abs=1e-12)
    # a fix taken as it is (no prior covariance): the pose is the fix, b stays, its variance unknown
    z = np.array([1.0, 2.0, 3.0])
    xs, bs, Ps = kalman.update_scaled(np.zeros(3), 0.01, None, z, R)
    assert np.array_equal(xs, z) and bs == 0.01 and math.isnan(Ps[3, 3])


def test_a_compass_reading_updates_the_heading_and_what_is_correlated_with_it():
    # heading σ 2°, compass σ 2°: half-way; a position correlated with the heading moves too
    P = np.array([[4.0, 0.0, 2.0], [0.0, 4.0, 0.0], [2.0, 0.0, 4.0]])
    x, Pn = kalman.update_heading(np.array([0.0, 0.0, 178.0]), P, -178.0, 4.0)  # 4° across ±180°
    assert x[2] == pytest.approx(-180.0 + 0.0, abs=1e-9) or x[2] == pytest.approx(180.0, abs=1e-9)
    assert x[0] == pytest.approx(1.0) and x[1] == 0.0  # K_x = 2/8, ν = 4°
    assert Pn[2, 2] == pytest.approx(2.0) and Pn[0, 0] == pytest.approx(4.0 - 2.0 * 2.0 / 8.0)


def test_the_extended_prediction_spreads_the_heading_across_the_motion_as_sampled_poses_do():
    """``heading_jacobian``: F P Fᵀ + Q against the covariance of poses drawn from N(x, P) and
    moved by predict_pose (the nonlinear truth; a 90 m step, heading σ 2°)."""
    x = np.array([100.0, -50.0, 30.0])
    P = np.array([[4.0, 1.0, 0.5], [1.0, 9.0, -0.3], [0.5, -0.3, 4.0]])
    Q = np.diag([1.0, 1.0, 0.25])
    odo = (90.0, 5.0, 3.0)
    _, Pj = kalman.predict(x, P, odo, Q, heading_jacobian=True)
    gen = np.random.default_rng(0)
    draws = gen.multivariate_normal(x, P, 20_000)
    moved = np.array([kalman.predict_pose(d, odo) for d in draws])
    sample = np.cov(moved.T) + Q
    np.testing.assert_allclose(Pj, sample, rtol=0.05, atol=0.3)
    # 2° of heading over 90 m: ~3.1 m across the motion (~10 m² less its correlations), which P + Q leaves out
    assert np.trace(Pj[:2, :2]) - np.trace((P + Q)[:2, :2]) > 5.0
    assert np.array_equal(kalman.predict(x, P, odo, Q)[1], P + Q)
    np.testing.assert_allclose(kalman.heading_jacobian_of(x, odo),
                               (kalman.predict_pose(x + [0, 0, 1e-4], odo)[:2]
                                - kalman.predict_pose(x - [0, 0, 1e-4], odo)[:2]) / 2e-4, rtol=1e-6)
    # with the scale state: the same heading column, of the corrected translation
    P4 = np.zeros((4, 4))
    P4[:3, :3], P4[3, 3] = P, 0.02 ** 2
    _, P4j = kalman.predict_scaled(x, 0.01, P4, odo, Q, heading_jacobian=True)
    draws4 = np.column_stack([draws, gen.normal(0.01, 0.02, 20_000)])
    moved4 = np.array([kalman.predict_pose(d[:3], ((1 + d[3]) * odo[0], (1 + d[3]) * odo[1], odo[2]))
                       for d in draws4])
    np.testing.assert_allclose(P4j[:3, :3], np.cov(moved4.T) + Q, rtol=0.05, atol=0.3)


def test_position_fixes_correct_a_heading_the_extended_prediction_couples_to_them():
    """A vehicle flies 90 m a frame along +x; the filter starts believing 2° to the left (σ 2°)
    and gets fixes of its position only (σ 3 m, the heading unobserved): through F the fixes'
    drift across the motion says the heading is off. Without it the heading never learns."""
    Q = np.diag([1.0, 1.0, 0.01])
    R = np.diag([9.0, 9.0, 1e8])
    out = {}
    for jac in (True, False):
        x, P = np.array([0.0, 0.0, 2.0]), np.diag([1.0, 1.0, 4.0])
        worst = 0.0
        for k in range(1, 16):
            x, P = kalman.predict(x, P, (90.0, 0.0, 0.0), Q, heading_jacobian=jac)
            x, P = kalman.update(x, P, np.array([90.0 * k, 0.0, 0.0]), R)
            worst = max(worst, abs(x[1]))
        out[jac] = (abs(x[2]), worst)
    assert out[True][0] < 0.5 and out[False][0] > 1.9  # the heading learnt from the positions
    assert out[True][1] < out[False][1]  # and the track stays nearer its line


def test_a_tracker_fuses_a_global_answer_without_its_held_scale():
    from mapmatch.result import LocateResult
    from mapmatch.tracking import Tracker

    cov = np.diag([4e-4, 9e-4, 1.0])
    r = LocateResult(x=0.0, y=0.0, heading_deg=0.0, score=0.9, evaluations=1, heading_source="compass",
                     n_points=10, covariance=cov, extra={"held_factor": 2.0})
    assert np.allclose(Tracker._fix_noise(r, 3.0), 1.5 * cov)
    plain = LocateResult(x=0.0, y=0.0, heading_deg=0.0, score=0.9, evaluations=1, heading_source="compass",
                         n_points=10, covariance=cov)
    assert np.allclose(Tracker._fix_noise(plain, 3.0), 3.0 * cov)
