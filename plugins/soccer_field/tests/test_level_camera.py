"""A camera that looks nearly level (a NAO's top camera): its second looks at attitudes around
camera.json's find the tilt and roll it does not announce."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch import Locator, MapmatchError
from mapmatch.geometry import angle_diff_deg
from mapmatch.matcher.observation import Observation
from mapmatch_soccer_field.plugin import axis_shift_m_per_deg, render
from mapmatch_soccer_field.sim.profiles import PROFILES

NAO_TOP = PROFILES["nao-v6-top"].nominal()  # 640 × 480, fx 598, 0.45 m high, 5° down


@pytest.fixture(scope="module")
def locators():
    """The NAO top camera's locator, and the same with one second look only (as before)."""
    return Locator("soccer_field", camera=NAO_TOP), Locator("soccer_field", camera=NAO_TOP, attitude_lattice_deg=0)


def _axis_ground_m(camera, tilt_deg):
    """Where the optical axis of ``camera`` tilted ``tilt_deg`` meets the ground: the pixel
    (cx, cy) projected by the camera model itself, metres ahead."""
    cam = camera.with_(tilt_deg=tilt_deg)
    ground, _ = cam.pixels_to_ground(np.array([[cam.cx, cam.cy]]))
    return float(np.hypot(*ground[0]))


@pytest.mark.parametrize("name", ["nao-v6-top", "default", "kidsize-wide", "nao-v6-bottom"])
def test_axis_shift_is_the_optical_axis_ground_point_moving_with_tilt(name):
    cam = PROFILES[name].nominal()
    # central difference of the camera model's own projection over ±0.05° of tilt
    numeric = (_axis_ground_m(cam, cam.tilt_deg - 0.05) - _axis_ground_m(cam, cam.tilt_deg + 0.05)) / 0.1
    assert axis_shift_m_per_deg(cam) == pytest.approx(numeric, rel=1e-3)


def test_only_a_nearly_level_camera_gets_the_attitude_lattice(locators):
    assert axis_shift_m_per_deg(NAO_TOP) == pytest.approx(1.034, abs=0.002)
    assert math.isinf(axis_shift_m_per_deg(NAO_TOP.with_(tilt_deg=-2.0)))  # looking up
    assert locators[0].matcher.settings.retry_attitude_lattice_deg == 1.0
    assert locators[1].matcher.settings.retry_attitude_lattice_deg is None
    for name in ("default", "kidsize-wide", "nao-v6-bottom"):
        s = Locator("soccer_field", camera=PROFILES[name].nominal()).matcher.settings
        assert s.retry_attitude_lattice_deg is None and s.retry_score_below is None
    asked = Locator("soccer_field", attitude_lattice_deg=0.5).matcher.settings  # any camera, when asked
    assert asked.retry_attitude_lattice_deg == 0.5
    for bad in (-1.0, 11.0, "1", True):
        with pytest.raises(MapmatchError, match="attitude_lattice_deg"):
            Locator("soccer_field", attitude_lattice_deg=bad)


@pytest.mark.parametrize("levelled", [(0.0, 0.0), (0.75, -2.25)])
def test_the_lattice_surrounds_the_told_camera_ring_by_ring_or_the_reading(locators, levelled):
    m = locators[0].matcher
    assert m.settings.retry_attitude_rings == 2
    obs = Observation(None, None, 0.0, 0.0, attitude=levelled)  # type: ignore[arg-type]
    rings = [{(round(levelled[0] + a, 6), round(levelled[1] + b, 6)) for a, b in ring}
             for ring in m._retry_offsets(obs)]
    lattice = {(float(a), float(b)) for a in range(-2, 3) for b in range(-2, 3)}
    near = {p for p in lattice if max(abs(p[0] - levelled[0]), abs(p[1] - levelled[1])) < 0.5}
    inner = {p for p in lattice if max(abs(p[0]), abs(p[1])) <= 1}
    assert len(rings) == 2 and rings[0] == inner - near and rings[1] == lattice - inner - near
    # with an attitude reading: one ring around it, 2 σ apart (at most the lattice's spacing)
    for sigma, d in ((0.25, 0.5), (0.5, 1.0), (2.0, 1.0)):
        read = Observation(None, None, 0.0, 0.0, attitude=levelled, reading=(*levelled, sigma))  # type: ignore[arg-type]
        ring = m._retry_offsets(read)
        assert len(ring) == 1 and set(ring[0]) == {(a * d, b * d) for a in (-1, 0, 1) for b in (-1, 0, 1)} - {(0, 0)}
    # without a lattice (any other camera): the one second look of an unsure search
    assert locators[1].matcher._retry_offsets(obs) == [[tuple(m.settings.retry_attitude_deg)]]


@pytest.mark.parametrize("x, y, h, tilt, roll, seed", [
    (1.001, 2.224, -75.63, 3.93, -0.55, 0),
    (-2.278, -1.903, 55.63, 5.33, 0.19, 4),
    (1.999, -0.645, 113.57, 5.02, 0.7, 36),
])
def test_unannounced_tilt_and_roll_are_estimated_not_absorbed_as_a_shift(locators, x, y, h, tilt, roll, seed):
    """Views where the told camera (5° down, level) with one second look lands over 0.3 m off
    (or finds nothing): the looks at the lattice's attitudes find the place, and the camera's
    tilt and roll as the renderer set them."""
    new, old = locators
    img = render(NAO_TOP.with_(tilt_deg=tilt, roll_deg=roll), x=x, y=y, heading_deg=h, rng=seed)
    before = old.locate(img, heading_deg=h + 5, rng=0)
    assert not before.found or math.hypot(before.x - x, before.y - y) > 0.3
    r = new.locate(img, heading_deg=h + 5, rng=0)
    assert math.hypot(r.x - x, r.y - y) < 0.1 and abs(angle_diff_deg(r.heading_deg, h)) < 2.0
    t, rl = r.extra["attitude_deg"]
    assert abs(t - tilt) < 0.25 and abs(rl - roll) < 0.4
    assert (t, rl) == pytest.approx((NAO_TOP.tilt_deg + r.attitude.tilt_deg, NAO_TOP.roll_deg + r.attitude.roll_deg))
    # the first look and the inner ring's (3 × 3 around camera.json's): a fit that good leaves
    # the outer ring unlooked at
    assert 2 <= r.extra["looks"] <= 10 and r.score >= 0.93
    # no look at another attitude fits as well elsewhere: these views do not trade attitude for place
    assert r.extra["looks_spread_m"] < 0.1


def test_an_answer_whose_other_looks_fit_as_well_elsewhere_is_not_confident(locators):
    """``Calibration.max_looks_spread_m``: looks at other attitudes that fit as well farther
    away than it cap the answer at ``spread_confidence``. This view's looks agree to 5.8 mm:
    a cap at 3 mm withdraws its confidence, one at 1 cm (or the plugin's 1 m) keeps it."""
    from dataclasses import replace

    img = render(NAO_TOP.with_(tilt_deg=3.93, roll_deg=-0.55), x=1.001, y=2.224, heading_deg=-75.63, rng=0)
    base = locators[0]
    r = base.locate(img, heading_deg=-70.63, rng=0)
    spread = r.extra["looks_spread_m"]
    assert base.matcher.calibration.max_looks_spread_m == 1.0 and r.confident and 0.003 < spread < 0.01
    for limit, kept in ((0.003, False), (0.01, True)):
        loc = Locator("soccer_field", camera=NAO_TOP)
        loc.matcher = replace(loc.matcher, calibration=replace(loc.matcher.calibration, max_looks_spread_m=limit))
        c = loc.locate(img, heading_deg=-70.63, rng=0)
        assert (c.x, c.y, c.heading_deg) == pytest.approx((r.x, r.y, r.heading_deg), abs=1e-9)
        assert c.confident is kept
        assert c.confidence == pytest.approx(r.confidence if kept else 0.5, abs=1e-9)
