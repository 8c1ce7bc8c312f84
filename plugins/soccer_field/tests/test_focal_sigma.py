"""A camera.json that states its focal length's σ (``focal_sigma_px``, as ``mapmatch
calibrate`` writes it): each answer's covariance carries what that σ moves the pose, and a
tracker reports it without fusing it away."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.tracking import Tracker, predict_pose
from mapmatch_soccer_field.plugin import default_camera, render

EPS = 0.04  # the told focal length is 4 % long


@pytest.fixture(scope="module")
def frames():
    """Twelve views of the default camera at random places, with their true poses."""
    cam = default_camera()
    gen = np.random.default_rng(5)
    out = []
    for k in range(12):
        pose = (gen.uniform(-4, 4), gen.uniform(-2.5, 2.5), gen.uniform(-180, 180))
        out.append((pose, render(cam, x=pose[0], y=pose[1], heading_deg=pose[2], rng=k)))
    return out


def _mahalanobis2(r, pose):
    d = np.array([r.x - pose[0], r.y - pose[1]])
    return float(d @ np.linalg.solve(np.asarray(r.covariance)[:2, :2], d))


def test_a_focal_length_known_to_its_sigma_widens_the_covariance_to_the_error(frames):
    """Located with fx 4 % off, a camera told exact claims a covariance the truth lies far
    outside of (median Mahalanobis² above 8); told ``focal_sigma_px`` = 4 % of fx, the
    same poses (the σ only changes what is claimed) hold the truth about as a 1-σ ellipse
    should (median below 2.3 · 1.5) and inside the protection radius."""
    cam = default_camera()
    told = replace(cam, fx=cam.fx * (1 + EPS), fy=cam.fy * (1 + EPS))
    exact = Locator("soccer_field", camera=told)
    known = Locator("soccer_field", camera=replace(told, focal_sigma_px=EPS * cam.fx))
    m_exact, m_known = [], []
    for pose, img in frames:
        a = exact.locate(img, heading_deg=pose[2], rng=0)
        b = known.locate(img, heading_deg=pose[2], rng=0)
        # the same poses (a map read from the cache and one just built differ in the last bits)
        assert (b.x, b.y, b.heading_deg) == pytest.approx((a.x, a.y, a.heading_deg), abs=1e-6)
        assert math.hypot(b.x - pose[0], b.y - pose[1]) <= b.protection_radius_m
        share = np.asarray(b.extra["focal_covariance"], float)
        assert np.all(np.linalg.eigvalsh(share) >= -1e-15)
        np.testing.assert_allclose(np.asarray(b.covariance) - share, np.asarray(a.covariance), rtol=1e-5, atol=1e-12)
        if b.confident:  # the share is bounded on its own (3.72 σ), the rest at protection_k σ, within the map
            rest = np.linalg.eigvalsh(np.asarray(a.covariance)[:2, :2]).max()
            k = known.matcher.calibration.protection_k
            bound = k * math.sqrt(rest) + 3.72 * math.sqrt(np.linalg.eigvalsh(share[:2, :2]).max())
            assert b.protection_radius_m == pytest.approx(min(bound, a.protection_radius_m if bound > 5 else bound),
                                                          rel=1e-4)
        m_exact.append(_mahalanobis2(a, pose))
        m_known.append(_mahalanobis2(b, pose))
    assert np.median(m_exact) > 8.0
    assert np.median(m_known) < 1.5 * 2.30


def test_a_tracker_fuses_the_same_and_reports_the_focal_share(frames):
    """The focal length's error is the same in every frame: the tracked poses are those of
    the camera told exact (fusing does not average it), and each tracked frame's reported
    covariance is larger by the fix's focal share."""
    cam = default_camera()
    told = replace(cam, fx=cam.fx * (1 + EPS), fy=cam.fy * (1 + EPS))
    poses = [np.array([-1.5, 0.8, -20.0])]
    for _ in range(7):
        poses.append(predict_pose(poses[-1], (0.15, 0.0, 3.0)))
    imgs = [render(cam, x=p[0], y=p[1], heading_deg=p[2], rng=200 + i) for i, p in enumerate(poses)]
    runs = []
    for c in (told, replace(told, focal_sigma_px=EPS * cam.fx)):
        tr = Tracker(Locator("soccer_field", camera=c), rng=0)
        runs.append([tr.step(img, heading_deg=p[2] if i == 0 else None, odometry=None if i == 0 else (0.15, 0.0, 3.0))
                     for i, (p, img) in enumerate(zip(poses, imgs))])
    tracked = 0
    for a, b in zip(*runs):
        assert b.mode == a.mode and (b.x, b.y, b.heading_deg) == pytest.approx((a.x, a.y, a.heading_deg), abs=1e-6)
        if b.mode == "track":
            tracked += 1
            extra = np.asarray(b.covariance) - np.asarray(a.covariance)
            share = np.asarray(b.extra["focal_covariance"], float)
            np.testing.assert_allclose(extra, share, rtol=1e-4, atol=1e-10)
            assert np.trace(share[:2, :2]) > 0
    assert tracked >= 5
