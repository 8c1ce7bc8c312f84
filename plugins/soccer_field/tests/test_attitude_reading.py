"""An attitude sensor's reading (IMU + head joints): locate, observe and track with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.contracts import Capabilities
from mapmatch.result import LocateResult
from mapmatch import MapmatchError
from mapmatch.tracking import Tracker, predict_pose
from mapmatch_soccer_field.plugin import default_camera, render

POSE = (1.85, -1.10, 35.0)


@pytest.fixture(scope="module")
def tilted():
    """A frame from a camera tilted 2° more and rolled 0.5° more than ``camera.json`` says."""
    cam = default_camera()
    return render(cam.with_(tilt_deg=cam.tilt_deg + 2.0, roll_deg=cam.roll_deg + 0.5),
                  x=POSE[0], y=POSE[1], heading_deg=POSE[2], rng=5)


def test_observe_rectifies_with_the_reading_and_keeps_it(loc, tilted):
    obs = loc.matcher.observe(tilted, attitude_reading=(32.0, 0.5, 0.4))
    assert obs.attitude == pytest.approx((2.0, 0.5))
    assert obs.reading == pytest.approx((2.0, 0.5, 0.4))
    assert loc.matcher.observe(tilted).reading is None


def test_locate_with_the_true_reading_polishes_around_it(loc, tilted):
    r = loc.locate(tilted, heading_deg=POSE[2] + 8.0, rng=0, attitude_deg=(32.0, 0.5), attitude_sigma_deg=0.3)
    assert math.hypot(r.x - POSE[0], r.y - POSE[1]) < 0.05 and abs(r.heading_deg - POSE[2]) < 1.0
    assert r.attitude.tilt_deg == pytest.approx(2.0, abs=0.3)
    assert r.attitude.roll_deg == pytest.approx(0.5, abs=0.3)
    # a reading held tight keeps the polish there, even a wrong one
    w = loc.locate(tilted, heading_deg=POSE[2] + 8.0, rng=0, attitude_deg=(31.0, 0.0), attitude_sigma_deg=0.01)
    assert w.attitude.tilt_deg == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("att, sigma, needle", [
    ((float("nan"), 0.0), 0.5, "attitude_deg"),
    ((30.0,), 0.5, "attitude_deg"),
    ("level", 0.5, "attitude_deg"),
    ((30.0, 0.0), 0.0, "attitude_sigma_deg"),
    ((30.0, 0.0), float("inf"), "attitude_sigma_deg"),
    ((30.0, 0.0), 1e-200, "attitude_sigma_deg"),  # its weight would overflow
    ((1e6, 0.0), 0.5, "within ±180"),
])
def test_bad_readings_are_mapmatch_errors(loc, tilted, att, sigma, needle):
    with pytest.raises(MapmatchError, match=needle):
        loc.locate(tilted, heading_deg=40.0, attitude_deg=att, attitude_sigma_deg=sigma)
    with pytest.raises(MapmatchError, match=needle):
        Tracker(loc).step(tilted, heading_deg=40.0, attitude_deg=att, attitude_sigma_deg=sigma)


@pytest.mark.parametrize("kw", [{"attitude_sigma_deg": -1.0}, {"attitude_bias_rate": 1.5}])
def test_bad_tracker_reading_options(loc, kw):
    with pytest.raises(MapmatchError):
        Tracker(loc, **kw)


def test_a_matcher_without_readings_says_so():
    class Plain:
        grid = None
        capabilities = Capabilities()

        def for_tracking(self, **_):
            return self

        def locate(self, image, *, heading_deg, rng=None):
            raise AssertionError("not reached")

        def run(self, image, **kw):
            raise AssertionError("not reached")

    class Loc:
        matcher = Plain()

    with pytest.raises(MapmatchError, match="no attitude reading"):
        Tracker(Loc(), symmetries=[]).step(np.zeros((2, 2, 3), np.uint8), heading_deg=0.0, attitude_deg=(30.0, 0.0))


@pytest.fixture(scope="module")
def walk():
    cam = default_camera()
    poses = [np.array([-1.5, 0.8, -20.0])]
    for _ in range(11):
        poses.append(predict_pose(poses[-1], (0.12, 0.0, 3.0)))
    return poses, [render(cam, x=p[0], y=p[1], heading_deg=p[2], rng=200 + i) for i, p in enumerate(poses)]


@pytest.mark.parametrize("rate", [0.0, 0.3])
def test_tracker_learns_the_readings_bias(loc, walk, rate):
    poses, frames = walk
    tr = Tracker(loc, rng=0, attitude_bias_rate=rate, attitude_sigma_deg=0.5)
    for i, (p, img) in enumerate(zip(poses, frames)):
        # the camera is level as camera.json says; the sensor reads 1° more tilt, 0.5° more roll
        r = tr.step(img, heading_deg=p[2], odometry=None if i == 0 else (0.12, 0.0, 3.0), attitude_deg=(31.0, 0.5))
        assert math.hypot(r.x - p[0], r.y - p[1]) < 0.12
    if rate == 0.0:
        assert np.all(tr._memory.bias == 0.0)
    else:
        np.testing.assert_allclose(tr._memory.bias, (-1.0, -0.5), atol=0.45)


def test_a_matcher_that_takes_readings_but_observes_nothing_gets_each_frames_reading():
    # the aerial matcher's kind: no observation to hold the reading, so every search is passed it
    seen = []

    class Reads:
        grid = None
        capabilities = Capabilities(attitude_reading=True)
        camera = default_camera()

        def for_tracking(self, **_):
            return self

        def locate(self, image, *, heading_deg, rng=None, attitude_reading=None):
            seen.append(attitude_reading)
            return LocateResult(x=0.0, y=0.0, heading_deg=float(heading_deg), score=0.5, evaluations=1,
                                heading_source="compass", n_points=10, confidence=0.9, confident=True)

        def run(self, image, **kw):
            return self.locate(image, heading_deg=kw["heading_deg"], attitude_reading=kw.get("attitude_reading")), None

    tr = Tracker(type("Loc", (), {"matcher": Reads()})(), symmetries=[])
    img = np.zeros((2, 2, 3), np.uint8)
    tr.step(img, heading_deg=10.0, attitude_deg=(30.0, 1.0), attitude_sigma_deg=0.4)
    tr.step(img, heading_deg=10.0, odometry=(0.1, 0.0, 0.0), attitude_deg=(31.0, -1.0), attitude_sigma_deg=0.4)
    tr.step(img, heading_deg=10.0, odometry=(0.1, 0.0, 0.0))
    assert seen[0] == (30.0, 1.0, 0.4) and (31.0, -1.0, 0.4) in seen[1:-1] and seen[-1] is None

