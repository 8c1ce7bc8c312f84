"""The tracker's cheap look at a frame: the half-size extractor, a carried attitude, the
polish from a predicted pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch import Locator, MapmatchError
from mapmatch.geometry import Camera
from mapmatch.features import Downsampled
from mapmatch.errors import CameraError, ImageError
from mapmatch.tracking import Tracker
from mapmatch_soccer_field.extract import LineExtractor
from mapmatch_soccer_field.plugin import DEFAULT_CAMERA, render

CAM = Camera.from_dict(DEFAULT_CAMERA)
POSE = (1.3, -0.9, 35.0)


@pytest.fixture(scope="module")
def frame():
    return render(CAM, x=POSE[0], y=POSE[1], heading_deg=POSE[2], rng=7)


def test_scaled_camera_pinned_and_sees_the_same_ground():
    small = CAM.scaled(2)
    assert (small.width, small.height, small.fx, small.fy, small.cx, small.cy) == (320, 240, 160.0, 160.0,
                                                                                   159.5, 119.5)
    assert (small.height_m, small.tilt_deg, small.roll_deg) == (CAM.height_m, CAM.tilt_deg, CAM.roll_deg)
    uv = np.array([[10.0, 150.0], [159.5, 200.0], [300.0, 239.0]])
    full = 2.0 * (uv + 0.5) - 0.5  # the small pixel's centre in full-image pixels
    g_small, ok_s = small.pixels_to_ground(uv)
    g_full, ok_f = CAM.pixels_to_ground(full)
    assert ok_s.all() and ok_f.all()
    np.testing.assert_allclose(g_small, g_full, atol=1e-9)
    assert CAM.scaled(1) == CAM
    for bad in (0, 3, 2.0, -2):  # 640 is not a multiple of 3
        with pytest.raises(CameraError, match="scale factor"):
            CAM.scaled(bad)


def test_downsampled_pixels_lie_on_the_full_size_ones(frame):
    full = LineExtractor.for_camera(CAM).extract(frame)
    half = Downsampled(LineExtractor.for_camera(CAM.scaled(2)), factor=2).extract(frame)
    assert half.mask.shape == (240, 320) and half.visible.shape == (240, 320) and half.scale == 2
    # a quarter of the pixels, give or take the thin far lines that half size blurs away
    assert 0.1 * len(full.uv) < len(half.uv) < 0.5 * len(full.uv)
    # every half-size line pixel covers a 2 × 2 block with full-size line pixels in or beside it
    near = np.zeros(frame.shape[:2], bool)
    u, v = np.rint(full.uv).astype(int).T
    for du in (-2, -1, 0, 1, 2):
        for dv in (-2, -1, 0, 1, 2):
            near[np.clip(v + dv, 0, 479), np.clip(u + du, 0, 639)] = True
    hu, hv = np.rint(half.uv).astype(int).T
    assert near[hv, hu].mean() > 0.9  # the coordinates unscaled or off by a block: far below
    assert np.all(half.uv % 2 == 0.5)  # block centres: 2·(u + 0.5) − 0.5 = 2u + 0.5
    with pytest.raises(ImageError, match="multiple of 2"):
        Downsampled(LineExtractor()).extract(frame[:479])
    with pytest.raises(MapmatchError):
        Downsampled(LineExtractor(), factor=0)


def test_observe_with_a_given_attitude_skips_the_levelling(loc, frame):
    m = loc.matcher
    obs = m.observe(frame, attitude=(0.8, -0.5))
    assert obs.attitude == (0.8, -0.5)
    expect = m.rectifier.rectify(obs.features, CAM.with_(tilt_deg=30.8, roll_deg=-0.5))
    np.testing.assert_array_equal(obs.top.points, expect.points)
    level = m.observe(frame, attitude=(0.0, 0.0))
    np.testing.assert_array_equal(level.top.points, m.rectifier.rectify(level.features, CAM).points)
    small = m.observe(frame, tracking=True)
    assert len(small.features.uv) < 0.5 * len(obs.features.uv)  # the half-size look
    for bad in ((1.0,), (float("nan"), 0.0), "up", object()):
        with pytest.raises(MapmatchError, match="attitude"):
            m.observe(frame, attitude=bad)


def test_polish_from_a_prediction_reaches_the_pose(loc, frame):
    m = loc.matcher
    r = m.polish(frame, pose=(POSE[0] + 0.06, POSE[1] - 0.05, POSE[2] + 3.0))
    assert math.hypot(r.x - POSE[0], r.y - POSE[1]) < 0.03, (r.x, r.y)
    assert abs(r.heading_deg - POSE[2]) < 1.0
    assert r.heading_source == "prior" and r.score > 0.7 and r.covariance.shape == (3, 3)
    # with a prior the score is still the plain fit: equal to the polish's own fitness there
    p = m.polish(frame, pose=POSE, position_prior=(POSE[0], POSE[1], 0.15, POSE[2], 4.0))
    assert math.hypot(p.x - POSE[0], p.y - POSE[1]) < 0.03
    for bad in ((1.0, 2.0), (1.0, float("inf"), 3.0), "pose", [1.0, "north", 3.0], [[1.0, 2.0, 3.0]]):
        with pytest.raises(MapmatchError, match="pose"):
            m.polish(frame, pose=bad)
    with pytest.raises(MapmatchError, match="off the map"):
        m.polish(frame, pose=(1e300, 0.0, 0.0))
    plain = Locator("soccer_field", preset="paper").matcher
    with pytest.raises(MapmatchError, match="refine"):
        plain.polish(frame, pose=POSE)


def test_tracker_options_are_checked(loc):
    with pytest.raises(MapmatchError, match="local_search"):
        Tracker(loc, local_search="grid")
    for bad in (-0.1, 1.5, "yes"):
        with pytest.raises(MapmatchError, match="carry_attitude"):
            Tracker(loc, carry_attitude=bad)
    for bad in (-1.0, float("nan"), "heavy"):
        with pytest.raises(MapmatchError, match="prior_weight"):
            Tracker(loc, prior_weight=bad)
    for name in ("takeover_margin", "rival_drift", "rival_drop"):
        with pytest.raises(MapmatchError, match=name):
            Tracker(loc, **{name: -0.1})
    assert Tracker(loc, prior_weight=0.3)._tracking.settings.prior_weight == 0.3
    assert Tracker(loc, prior_weight=None)._tracking.settings.prior_weight == loc.matcher.settings.prior_weight


def test_tracker_carries_the_attitude_only_from_a_confident_track(loc):
    """A walk seen by a camera tilted 1.5° more than announced: after the first (global,
    levelled) frame the tracker rectifies with the attitude the polish found."""
    cam = CAM.with_(tilt_deg=31.5)
    poses = [(-1.5 + 0.1 * i, 0.8, -20.0) for i in range(5)]
    frames = [render(cam, x=p[0], y=p[1], heading_deg=p[2], rng=20 + i) for i, p in enumerate(poses)]
    tr = Tracker(loc, rng=0, recheck_every=None)
    carried = []
    for i, (p, img) in enumerate(zip(poses, frames)):
        r = tr.step(img, heading_deg=p[2] + 5.0, odometry=None if i == 0 else (0.1 * math.cos(math.radians(20)),
                                                                                0.1 * math.sin(math.radians(20)), 0.0))
        assert math.hypot(r.x - p[0], r.y - p[1]) < 0.05, (i, r.x, r.y)
        carried.append(tr._memory.expected)
    assert [r is None for r in carried[:1]] == [True]  # a global fix is not carried
    tilts = [a[0] for a in carried[1:] if a is not None]
    assert len(tilts) >= 3 and all(0.6 < t < 1.6 for t in tilts), carried  # 0.8 × (about 1.5°)
    tr.reset()
    assert tr._memory.expected is None


def test_a_poor_tracked_fit_is_polished_again_with_the_wide_loss(loc):
    """The camera tilts 3° down and rolls 2° between two frames (no odometry motion): the
    narrow loss of the tracked polish leaves the roll at level and the fit poor; the
    re-polish with the whole ladder of scales recovers the roll and the position."""
    pose = (-2.0, 1.0, 120.0)
    level = render(CAM, x=pose[0], y=pose[1], heading_deg=pose[2], rng=7)
    tipped = render(CAM.with_(tilt_deg=33.0, roll_deg=-2.0), x=pose[0], y=pose[1], heading_deg=pose[2], rng=8)
    out = {}
    for below in (None, 0.9):
        # fuse=False: the raw fixes (fusing with odometry would hide half the slide)
        tr = Tracker(loc, rng=0, repolish_below=below, recheck_every=None, fuse=False)
        tr.step(level, heading_deg=pose[2])
        out[below] = tr.step(tipped, heading_deg=pose[2], odometry=(0.0, 0.0, 0.0))
    once, again = out[None], out[0.9]
    assert once.mode == again.mode == "track"
    assert once.score < 0.9 and math.hypot(once.x - pose[0], once.y - pose[1]) > 0.08
    assert again.score > 0.9 and math.hypot(again.x - pose[0], again.y - pose[1]) < 0.05
    assert abs(again.attitude.roll_deg + 2.0) < 0.6 and abs(once.attitude.roll_deg + 2.0) > 1.5  # once: not rolled
    assert again.evaluations > once.evaluations  # the second polish ran
    for bad in ("high", float("nan")):
        with pytest.raises(MapmatchError, match="repolish_below"):
            Tracker(loc, repolish_below=bad)


def test_a_qvga_frame_is_not_halved_for_the_tracked_look():
    """The tracked look shrinks the frame only while it keeps 320 columns (``tracking_min_width``):
    the default 640 × 480 camera's look is the half-size one, a NAO V4's 320 × 240 frame is kept
    whole (halved, its far lines are a pixel wide)."""
    big = Locator("soccer_field").matcher.tracking_extractor
    assert isinstance(big, Downsampled) and big.factor == 2
    qvga = Camera.from_dict({**DEFAULT_CAMERA, "width": 320, "height": 240, "fx": 160.0, "fy": 160.0,
                             "cx": 159.5, "cy": 119.5})
    assert Locator("soccer_field", camera=qvga).matcher.tracking_extractor is None
    # a 1280 × 960 camera is halved to 640 columns: still above the limit
    hd = Camera.from_dict({**DEFAULT_CAMERA, "width": 1280, "height": 960, "fx": 640.0, "fy": 640.0,
                           "cx": 639.5, "cy": 479.5})
    assert isinstance(Locator("soccer_field", camera=hd).matcher.tracking_extractor, Downsampled)
