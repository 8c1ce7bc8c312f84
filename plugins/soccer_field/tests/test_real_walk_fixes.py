"""Two failures of the real NAO walks (robocup_dnt2013), each checked against the data set's truth.

* The triwalk's first frame: its longest line gives a heading 6° off the placed one, and a polish
  from that heading stalls 2.3 m away; a polish also started from the compass's heading
  (``MatchSettings.refine_prior_heading_deg``) finds the placed pose.
* A flat cable on the carpet (triwalk 000022–000025) is white enough to pass for paint, but the
  middle of its blob keeps the carpet's tint where paint is unsaturated
  (``LineExtractor.core_sat_ratio``).
* After the triwalk's turn (000020) the cable pulls the tracked polish 0.5 m off its odometry
  prediction; the global search that follows is unsure, and the prediction stands
  (``Recovery.hold_unsure_search``) where the fix used to win.
* At 000025 (seed 2) the cable pulls the polish 0.74 m off (score 0.61) and the global search,
  unsure, does worse (0.58): the fix is refused as that search's answer would be
  (``Recovery.unsure_fix_predicts``) where it used to restart the track.
* After the triwalk's corner (seed 0) the odometry alone carries the track for a few frames; the
  unsure global answer at 000026 lies within 3 σ of the prediction and is fused with it
  (``Recovery.fuse_within_sigmas``) where it used to restart the track 7° off; the cable's
  unsure answers farther than ``jump_m`` are still refused.
* The walks as the bench tracks them (odometry from the placed poses plus noise, seeds 0–4).

Skipped when ``../shared/data`` is not beside the repository.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.imageio import read_image
from mapmatch.matcher.refine import Refiner
from mapmatch.testing import shared_data
from mapmatch_soccer_field.bench.dnt import read_dnt
from mapmatch_soccer_field.bench.real import (CALIBRATION_IMAGES, FIELD, calibrate_dnt, seen_camera, static_targets,
                                              track_walk)

ROOT = shared_data(__file__) / "robocup_dnt2013"
pytestmark = pytest.mark.skipif(not (ROOT / "index.csv").is_file(),
                                reason=f"the real NAO images are not at {ROOT} (shared/data beside the repository)")


@pytest.fixture(scope="module")
def setup():
    images = read_dnt(ROOT)
    mount = calibrate_dnt(images, CALIBRATION_IMAGES).camera
    loc = Locator("soccer_field", camera=seen_camera(mount, static_targets(images)), field=FIELD)
    walk = sorted((i for i in images if i.set == "triwalk"), key=lambda i: i.index)
    return loc, mount, walk


@pytest.fixture(scope="module")
def straightwalk():
    return sorted((i for i in read_dnt(ROOT) if i.set == "straightwalk"), key=lambda i: i.index)


def _one_look(matcher, img, mount, seed):
    """The first look of a global search with the placed heading as compass (as a tracker's start runs it)."""
    reading = (mount.tilt_deg + img.head_deg[0], mount.roll_deg, 1.0)
    obs = matcher.observe(read_image(img.path), attitude_reading=reading)
    return matcher.run(None, heading_deg=img.heading_deg + img.head_deg[1], rng=seed, observed=obs,
                       second_look=False)[0]


def test_the_start_is_polished_from_the_compass_heading_too(setup):
    loc, mount, walk = setup
    first = walk[0]  # placed at (-3.00, 0.00), heading 33.6°
    m = loc.matcher
    assert m.settings.refine_prior_heading_deg == 3.0
    old = copy.copy(m)
    old.settings = replace(m.settings, refine_prior_heading_deg=None)
    old.refiner = Refiner(m.camera, m.grid, m.fine_grid, old.settings)
    for seed in range(3):
        r = _one_look(m, first, mount, seed)
        assert math.hypot(r.x - first.x, r.y - first.y) < 0.1 and abs(r.heading_deg - first.heading_deg) < 4.0
        assert r.score > 0.95
        o = _one_look(old, first, mount, seed)  # from the line's heading alone: the centre circle, 2.3 m off
        assert math.hypot(o.x - first.x, o.y - first.y) > 2.0 and o.score < r.score - 0.15


def test_a_cable_on_the_carpet_is_not_paint(setup):
    loc, _, walk = setup
    ex = loc.matcher.extractor
    assert ex.core_sat_ratio == pytest.approx(0.25)
    plain = replace(ex, core_sat_ratio=None)
    for k in (23, 24, 25):  # the cable lies in the lower left, the penalty area's lines above row 120
        image = read_image(walk[k - 1].path)
        with_test, without = ex.extract(image).mask, plain.extract(image).mask
        assert without[150:, :80].sum() > 300  # the cable passes the colour and run tests
        assert with_test[150:, :80].sum() <= 0.02 * without[150:, :80].sum()
        # the painted lines stay: at least 95 % of their pixels
        assert with_test[:130].sum() >= 0.95 * without[:130].sum() > 200


def test_the_core_test_keeps_white_paint_and_refuses_a_tinted_strip():
    """A synthetic carpet (HSV 60, 100, 150) with a white line and a light strip of a third of the
    carpet's saturation, both 8 px wide: only the line is kept."""
    from mapmatch_soccer_field.extract import LineExtractor
    import cv2

    hsv = np.zeros((120, 160, 3), np.uint8)
    hsv[:] = (60, 100, 150)
    hsv[:, 30:38] = (60, 0, 250)      # paint: unsaturated
    hsv[:, 100:108] = (60, 40, 230)   # a tinted strip: 0.4 of the carpet's saturation
    image = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    base = LineExtractor(white_test="min_channel", field_hull=False)
    kept = replace(base, core_sat_ratio=0.28).extract(image).mask
    both = base.extract(image).mask
    assert both[:, 101:107].all() and both[:, 31:37].all()
    assert kept[:, 31:37].all() and not kept[:, 90:120].any()
    # a strip too thin to have a core is not judged (a far line has no unmixed middle)
    hsv[:, 100:108] = (60, 100, 150)
    hsv[:, 100:102] = (60, 40, 230)
    thin = replace(base, core_sat_ratio=0.28).extract(cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)).mask
    assert thin[:, 100:102].any(axis=1).all()


def test_the_new_options_are_declared_and_refused_outside_their_meaning():
    from mapmatch.errors import MapmatchError
    from mapmatch.matcher.settings import MatchSettings
    from mapmatch_soccer_field.extract import LineExtractor

    assert MatchSettings().refine_prior_heading_deg is None and LineExtractor().core_sat_ratio is None
    for bad in (0.0, -1.0, 200.0, "3"):
        with pytest.raises(MapmatchError):
            MatchSettings(refine_prior_heading_deg=bad)
    for bad in (0.0, 1.5):
        with pytest.raises(MapmatchError):
            LineExtractor(core_sat_ratio=bad)
    with pytest.raises(MapmatchError):
        LineExtractor(core_min_px=0)


def test_after_the_turn_an_unsure_search_does_not_let_the_cable_pull_the_track(setup):
    loc, mount, walk = setup
    assert loc.tracker_config().recovery.hold_unsure_search
    held = track_walk(loc, mount, walk[:22], seed=1)
    pulled = track_walk(loc, mount, walk[:22], seed=1, hold_unsure_search=False, unsure_fix_predicts=False)
    assert [r["image"] for r in held[19:]] == ["000020", "000021", "000022"]
    assert all(r["pos_err_m"] < 0.2 for r in held[19:])
    assert held[19]["mode"] == "predict" and not held[19]["confident"]
    assert pulled[19]["mode"] == "global" and all(r["pos_err_m"] > 0.45 for r in pulled[19:])


def test_a_lost_fix_that_beat_an_unsure_search_is_refused_after_the_turn(setup):
    loc, mount, walk = setup
    assert loc.tracker_config().recovery.unsure_fix_predicts
    refused = track_walk(loc, mount, walk[:25], seed=2)[-1]
    taken = track_walk(loc, mount, walk[:25], seed=2, unsure_fix_predicts=False)[-1]
    assert refused["image"] == taken["image"] == "000025"
    assert (refused["mode"], refused["reason"]) == ("predict", "unsure") and refused["pos_err_m"] < 0.2
    assert not refused["confident"]
    assert taken["mode"] == "global" and taken["pos_err_m"] > 0.6


def test_after_the_corner_an_answer_near_the_prediction_is_fused_not_a_restart(setup):
    loc, mount, walk = setup
    assert loc.tracker_config().recovery.fuse_within_sigmas == 3.0
    fused = track_walk(loc, mount, walk, seed=0)
    restarted = track_walk(loc, mount, walk, seed=0, fuse_within_sigmas=None)
    f, r = fused[25], restarted[25]
    assert f["image"] == r["image"] == "000026" and f["mode"] == r["mode"] == "global"
    assert f["pos_err_m"] < r["pos_err_m"] - 0.03  # 0.29 m fused, 0.34 m restarted 7° off
    assert sum(x["ok"] for x in fused) >= sum(x["ok"] for x in restarted) + 2
    # the cable's unsure answers farther than jump_m from the prediction stay refused, not fused
    assert [x["reason"] for x in fused[19:25]] == [x["reason"] for x in restarted[19:25]]


def test_the_walks_are_tracked_within_30_cm(setup, straightwalk):
    """Seeds 0–4 of the bench's walks: the frames within 30 cm and 15° of the placed pose, and none
    wrong but flagged confident. (The triwalk's seed 3 tracks 35 of 38: at 000024 a right global
    answer 13 cm off fits as well 30 cm along its covariance's longer axis, so it is not
    confident, and the track refuses it.)"""
    loc, mount, walk = setup
    for seq, least_mean, least in ((walk, 0.95, 0.92), (straightwalk, 0.98, 0.96)):
        rates = []
        for seed in range(5):
            recs = track_walk(loc, mount, seq, seed=seed)
            rates.append(np.mean([r["ok"] for r in recs]))
            assert not [r["image"] for r in recs if r.get("confident") and not r["ok"]]
        assert np.mean(rates) >= least_mean and min(rates) >= least, (seq[0].set, rates)
