"""Levelling: the camera tilt and roll that square up the top view's lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.polish import camera_rays
from mapmatch.contracts import TopView
from mapmatch.levelling import LineLevelling
from mapmatch_soccer_field.plugin import default_camera, render


def _painted(segments, width=0.05, step=0.01):
    """Ground points filling painted lines ``(x0, y0, x1, y1)`` of ``width``, metres, (n, 2)."""
    out = []
    for x0, y0, x1, y1 in segments:
        d = np.array([x1 - x0, y1 - y0])
        L = np.hypot(*d)
        d /= L
        n = np.array([-d[1], d[0]])
        for a in np.arange(0.0, L, step):
            for b in np.arange(-width / 2, width / 2 + 1e-9, step):
                out.append(np.array([x0, y0]) + a * d + b * n)
    return np.array(out)


# two lines along the view and two across it: a goal area seen from behind its centre
LINES = [(1.0, -0.9, 3.8, -0.9), (1.0, 0.9, 3.8, 0.9), (1.6, -1.4, 1.6, 1.4), (3.4, -1.4, 3.4, 1.4)]


def _top_view(actual, nominal):
    """The top view the nominal camera makes of ``LINES`` seen by the actual camera."""
    uv, front = actual.project(_painted(LINES))
    uv = np.unique(np.rint(uv[front & np.isfinite(uv).all(axis=1)]), axis=0)  # whole pixels, once each
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < nominal.width) & (uv[:, 1] >= 0) & (uv[:, 1] < nominal.height)
    uv = uv[inside]
    ground, valid = nominal.pixels_to_ground(uv, max_range_m=4.5)
    return TopView(ground[valid], uv=uv[valid])


@pytest.mark.parametrize("theta", [0.5, 1.0])  # the Hough step: the default's, the default preset's
@pytest.mark.parametrize("dtilt, droll", [(2.0, -1.5), (-1.5, 1.0), (0.0, 0.0), (2.5, 0.0)])
def test_recovers_an_unannounced_tilt_and_roll(dtilt, droll, theta):
    cam = default_camera()
    actual = cam.with_(tilt_deg=cam.tilt_deg + dtilt, roll_deg=cam.roll_deg + droll)
    got = LineLevelling(prior_weight=0.0, hough_theta_deg=theta).estimate(_top_view(actual, cam), cam)
    assert got[0] == pytest.approx(dtilt, abs=0.3) and got[1] == pytest.approx(droll, abs=0.3), got
    # the prior only shrinks a correction towards the nominal attitude
    shrunk = LineLevelling().estimate(_top_view(actual, cam), cam)
    assert abs(shrunk[0]) <= abs(dtilt) + 0.26 and abs(shrunk[1]) <= abs(droll) + 0.26


def test_the_true_correction_costs_least():
    cam = default_camera()
    actual = cam.with_(tilt_deg=cam.tilt_deg + 2.0, roll_deg=cam.roll_deg - 1.5)
    lev = LineLevelling(prior_weight=0.0)
    top = _top_view(actual, cam)
    ends = lev.pixel_segments(top)
    assert len(ends) >= 3
    c = lev.costs(np.array([[2.0, -1.5], [0.0, 0.0], [-2.0, 1.5], [2.0, 1.5]]), camera_rays(cam, ends.reshape(-1, 2)), cam)
    assert np.argmin(c) == 0 and c[0] < 0.2 * c[1]
    # at the right attitude the painted lines are square: the loss is nearly 0
    assert c[0] < 0.01


def test_a_thick_line_is_one_segment():
    """Hough finds both edges of a near 5 cm line; the refined segments coincide and count once."""
    cam = default_camera()
    uv, front = cam.project(_painted([(0.8, -0.3, 2.5, -0.3)], width=0.05))
    uv = np.unique(np.rint(uv[front]), axis=0)
    ground, valid = cam.pixels_to_ground(uv, max_range_m=4.5)
    top = TopView(ground[valid], uv=uv[valid])
    lev = LineLevelling()
    assert len(lev._hough(top.points)) >= 2  # the raw Hough repeats it
    assert len(lev.pixel_segments(top)) == 1


def test_one_line_or_no_pixels_gives_no_correction():
    cam = default_camera()
    one = TopView(_painted([(1.0, -0.5, 3.5, -0.5)]))
    assert LineLevelling().estimate(one, cam) == (0.0, 0.0)  # no uv: nothing to re-project
    actual = cam.with_(tilt_deg=cam.tilt_deg + 2.0)
    uv, front = actual.project(_painted([(1.0, -0.5, 3.5, -0.5)]))
    uv = np.unique(np.rint(uv[front]), axis=0)
    ground, valid = cam.pixels_to_ground(uv, max_range_m=4.5)
    assert LineLevelling().estimate(TopView(ground[valid], uv=uv[valid]), cam) == (0.0, 0.0)


def test_matcher_rectifies_with_the_levelled_camera():
    """A frame rendered 2° more tilted and 1.5° rolled than the camera says: the observation
    reports the correction, its top view is the levelled camera's, and the locate is right."""
    loc = Locator("soccer_field")
    cam = loc.camera
    actual = cam.with_(tilt_deg=cam.tilt_deg + 2.0, roll_deg=cam.roll_deg - 1.5)
    x, y, h = -2.0, 1.0, 150.0  # the touch line and the penalty area: lines both ways
    img = render(actual, x=x, y=y, heading_deg=h, rng=3)
    m = loc.matcher
    obs = m.observe(img)
    assert obs.attitude[0] == pytest.approx(2.0, abs=0.7) and obs.attitude[1] == pytest.approx(-1.5, abs=0.7)
    levelled = cam.with_(tilt_deg=cam.tilt_deg + obs.attitude[0], roll_deg=cam.roll_deg + obs.attitude[1])
    np.testing.assert_allclose(obs.top.points, m._top_view(obs.features, levelled).points)
    r = loc.locate(img, heading_deg=h + 10.0, rng=0)
    assert math.hypot(r.x - x, r.y - y) < 0.1
    assert r.attitude.tilt_deg == pytest.approx(2.0, abs=0.5)


def test_dead_band_keeps_a_level_camera_level():
    cam = default_camera()
    top = _top_view(cam, cam)
    assert LineLevelling().estimate(top, cam) == (0.0, 0.0)
    small = cam.with_(tilt_deg=cam.tilt_deg + 0.5)  # inside the 0.75° dead band: not applied
    assert LineLevelling().estimate(_top_view(small, cam), cam) == (0.0, 0.0)
    got = LineLevelling(min_correction_deg=0.0, prior_weight=0.0).estimate(_top_view(small, cam), cam)
    assert got[0] == pytest.approx(0.5, abs=0.3)
