"""A bottom camera's metre of carpet: the search polishes many peaks, since many fit alike."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mapmatch import Locator
from mapmatch_soccer_field import field_model
from mapmatch_soccer_field.sim import Scene, render_frame
from mapmatch_soccer_field.sim.profiles import PROFILES

SPL = field_model("spl")
PLAIN = dict(noise_sigma=0, robots=0, ball=False, illumination_gradient=0, vignetting=0, white_balance=0,
             background=False)
# a NAO bottom camera (40° down, 0.41 m) near the centre circle, looking across it: it sees a
# piece of the circle and of the halfway line, under a metre of paint (frame 430 of
# `mapmatch bench --plugin soccer_field --frames 1500 --seed 0 --camera-profile nao-v6-bottom`)
POSE = dict(x=0.89, y=0.299, heading_deg=157.05)


def test_a_view_of_a_metre_of_carpet_polishes_enough_peaks_to_find_its_place():
    cam = PROFILES["nao-v6-bottom"].nominal()
    img = render_frame(SPL, cam, **POSE, scene=Scene(**PLAIN), rng=0)
    wide = Locator("soccer_field", camera=cam)
    narrow = Locator("soccer_field", camera=cam)
    narrow.matcher.settings = replace(narrow.matcher.settings, small_view_m=None)
    assert wide.matcher.settings.small_view_hypotheses > wide.matcher.settings.hypotheses
    a = wide.locate(img, heading_deg=POSE["heading_deg"] + 8.0, rng=0)
    b = narrow.locate(img, heading_deg=POSE["heading_deg"] + 8.0, rng=0)
    assert a.extra["view_extent_m"] < wide.matcher.settings.small_view_m
    assert np.hypot(a.x - POSE["x"], a.y - POSE["y"]) < 0.1
    assert abs((a.heading_deg - POSE["heading_deg"] + 180) % 360 - 180) < 3.0
    # the three peaks of a larger view leave this one's place unpolished: a rival 4.5 m off wins
    assert np.hypot(b.x - POSE["x"], b.y - POSE["y"]) > 1.0 and a.score >= b.score
    assert not a.confident  # a view spanning under 1.5 m is never confident


def test_a_view_of_a_metre_of_carpet_is_searched_by_a_larger_swarm():
    """A view of under a metre of paint near the centre circle, the compass 26° off: its place
    is a narrow peak that the preset's 50 particles miss on two seeds of three and the
    small-view swarm finds on each (frame 459 of the same bench)."""
    cam = PROFILES["nao-v6-bottom"].nominal()
    pose = dict(x=0.652, y=0.399, heading_deg=157.054)
    img = render_frame(SPL, cam, **pose, scene=Scene(**PLAIN), rng=0)
    wide = Locator("soccer_field", camera=cam)
    usual = Locator("soccer_field", camera=cam)
    usual.matcher.settings = replace(usual.matcher.settings, small_view_swarm=None)
    n, k = wide.matcher.settings.small_view_swarm
    missed = 0
    for rng in (0, 1, 2):
        a = wide.locate(img, heading_deg=131.38, rng=rng)
        b = usual.locate(img, heading_deg=131.38, rng=rng)
        assert a.extra["view_extent_m"] < wide.matcher.settings.small_view_m
        assert a.evaluations >= n * k > 4 * b.evaluations
        assert np.hypot(a.x - pose["x"], a.y - pose["y"]) < 0.1
        assert abs((a.heading_deg - pose["heading_deg"] + 180) % 360 - 180) < 2.0
        assert a.score >= b.score - 1e-3
        right = np.hypot(b.x - pose["x"], b.y - pose["y"]) < 0.3 \
            and abs((b.heading_deg - pose["heading_deg"] + 180) % 360 - 180) < 15.0
        missed += not right  # NaN (not found) is missed too
    assert missed >= 2


def test_a_few_centimetres_of_paint_are_not_found_anywhere():
    """Four points within 11 cm fit every line of the field (score 1): the answer is "not
    found", which a tracker takes as no fix instead of a jump."""
    cam = PROFILES["nao-v6-bottom"].nominal()
    img = render_frame(SPL, cam, x=-1.0, y=1.65, heading_deg=80.0, scene=Scene(**PLAIN), rng=0)
    loc = Locator("soccer_field", camera=cam)
    told = loc.matcher.calibration.found_extent_m
    r = loc.locate(img, heading_deg=80.0, rng=0)
    assert r.extra["view_extent_m"] < told and not r.found and not r.confident
    assert np.isnan(r.x) and np.isnan(r.y)  # never a pose that looks real
    loc.matcher.calibration = replace(loc.matcher.calibration, found_extent_m=None)
    anywhere = loc.locate(img, heading_deg=80.0, rng=0)
    assert anywhere.found and anywhere.score > 0.99
    assert anywhere.second is not None and anywhere.second.score > 0.99  # a place a metre off fits alike
