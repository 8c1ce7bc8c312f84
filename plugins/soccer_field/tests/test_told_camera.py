"""A camera.json that states its uncertainty (tilt_sigma_deg, roll_sigma_deg, height_sigma_m):
the polish takes it as its priors, the covariance carries it, the confidence pays for it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.geometry import Camera
from mapmatch.matcher import MatchSettings
from mapmatch.matcher.settings import with_told_sigmas
from mapmatch.uncertainty import within_probability
from mapmatch_soccer_field.plugin import default_camera, render
from mapmatch_soccer_field.sim.profiles import PROFILES


def test_the_told_sigmas_become_the_polish_priors_and_widen_its_ranges():
    cam = default_camera()  # 0.6 m high
    s = MatchSettings(refine=True)
    assert with_told_sigmas(s, cam) is s  # nothing stated: the settings as they are
    told = with_told_sigmas(s, replace(cam, tilt_sigma_deg=4.0, height_sigma_m=0.06))
    assert told.attitude_sigma == pytest.approx((4.0, s.attitude_sigma[1], 0.1))
    assert told.refine_tilt_deg == pytest.approx(12.0) and told.refine_roll_deg == s.refine_roll_deg
    assert told.refine_scale == pytest.approx(0.3)
    exact = with_told_sigmas(s, replace(cam, roll_sigma_deg=0.0))
    assert 0 < exact.attitude_sigma[1] <= 0.05  # 0 is exact: pinned, not refused
    wide = with_told_sigmas(s, replace(cam, tilt_sigma_deg=20.0, height_sigma_m=0.5))
    assert wide.refine_tilt_deg == 30.0 and wide.refine_scale == 0.9  # the polish's bounds


def test_a_fix_of_one_line_is_as_sure_across_it_as_the_told_camera():
    """Standing 1 m from the touch line, looking straight at it: a tilt error δ moves the
    line by (d² + h²)/h · δ and a height error s by d · s, so a camera told to 2° and 5 %
    gives a covariance across the line of √(((d² + h²)/h · 2°)² + (d · 5 %)²) = 9.3 cm;
    the same camera told exact holds it to a centimetre."""
    cam = default_camera()
    told = replace(cam, tilt_sigma_deg=2.0, roll_sigma_deg=2.0, height_sigma_m=0.05 * cam.height_m)
    pose = (2.0, 2.0, 90.0)  # the touch line at y = 3 m
    img = render(cam, x=pose[0], y=pose[1], heading_deg=pose[2], rng=1)
    held = Locator("soccer_field").matcher.polish(img, pose=pose)
    free = Locator("soccer_field", camera=told).matcher.polish(img, pose=pose)
    d, h = 1.0, cam.height_m
    expected = math.hypot((d * d + h * h) / h * math.radians(2.0), d * 0.05)
    assert math.sqrt(held.covariance[1, 1]) < 0.15 * expected
    assert math.sqrt(free.covariance[1, 1]) == pytest.approx(expected, rel=0.2)
    assert abs(free.y - pose[1]) < 0.05  # the pose is the same: only what it claims changes


def test_a_far_view_of_a_loosely_told_camera_is_not_confident():
    """A NAO's top camera (0.45 m, 5° down) seeing lines 2–5 m ahead, told to 2° of tilt:
    each degree moves a line 3 m ahead by 0.35 m, so the answer cannot be sure to 30 cm.
    Its confidence is at most the chance its covariance gives for 30 cm, and it is not
    confident, where the same camera told exact is (the same pose either way)."""
    cam = Camera.from_dict(PROFILES["nao-v6-top"].camera)
    pose = (-1.6, -0.4, -170.0)
    img = render(cam, x=pose[0], y=pose[1], heading_deg=pose[2], rng=3)
    exact = Locator("soccer_field", camera=cam).locate(img, heading_deg=pose[2], rng=0)
    loose = Locator("soccer_field", camera=replace(cam, tilt_sigma_deg=2.0)).locate(img, heading_deg=pose[2], rng=0)
    assert exact.confident and math.hypot(exact.x - pose[0], exact.y - pose[1]) < 0.1
    assert math.hypot(loose.x - pose[0], loose.y - pose[1]) < 0.1
    inside = within_probability(loose.covariance, 0.3)
    assert inside < 0.5 and loose.confidence <= inside + 1e-12
    assert not loose.confident
    sigma = [np.sqrt(np.linalg.eigvalsh(np.asarray(r.covariance)[:2, :2])).max() for r in (exact, loose)]
    assert sigma[1] > 5 * sigma[0]


def test_any_stated_sigma_gives_a_finite_answer_without_warnings():
    """σ's from 1e-300 to 1e300 (camera.json accepts any finite σ ≥ 0): the priors are
    bounded where they are flat or pinned, so nothing overflows."""
    import warnings

    cam = default_camera()
    img = render(cam, x=1.0, y=0.5, heading_deg=30.0, rng=1)
    for told in ({"tilt_sigma_deg": 1e300}, {"height_sigma_m": 1e300}, {"roll_sigma_deg": 1e-300, "tilt_sigma_deg": 0.0}):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            r = Locator("soccer_field", camera=replace(cam, **told)).locate(img, heading_deg=30.0, rng=0)
        assert r.found and math.hypot(r.x - 1.0, r.y - 0.5) < 0.1
        assert np.isfinite(r.covariance).all() and r.protection_radius_m is not None


def test_the_integrity_bench_tells_the_camera_it_is_asked_to():
    from mapmatch_soccer_field.bench.integrity import told_camera

    assert told_camera(None) == default_camera()
    cam = told_camera((2.0, 0.1))
    assert (cam.tilt_sigma_deg, cam.roll_sigma_deg) == (2.0, 2.0)
    assert cam.height_sigma_m == pytest.approx(0.1 * default_camera().height_m)
