"""The default sequence's third kidnap (seed 0, frame 1738): the robot is put 9 cm behind a
goal line, where the first views fit the other goal better than the truth.

Frames 1732-1745 of ``mapmatch bench --plugin soccer_field --track`` (the same renders, compass
and odometry), tracked from frame 1732 on; the poses are the bench's truth.
"""

from __future__ import annotations

import math

import pytest

from mapmatch.locator import Locator
from mapmatch.tracking import Tracker
from mapmatch_soccer_field.bench.config import BenchConfig
from mapmatch_soccer_field.bench.frames import FrameWorker, make_match

KIDNAP = 1738
FIRST = 1732


@pytest.fixture(scope="module")
def frames():
    cfg = BenchConfig(frames=2000, seed=0, track=True, kidnaps=3)
    match = make_match(cfg)
    assert match[KIDNAP].event == "kidnap"
    worker = FrameWorker(cfg, locate=False)
    return cfg, [(f, worker.render(f)) for f in match[FIRST:1746]]


def _tracked(frames, **options):
    cfg, shots = frames
    tr = Tracker(Locator("soccer_field", camera=cfg.camera(), field=cfg.field), rng=cfg.seed, **options)
    out = {}  # frame number: (mode, reason, position error in metres)
    for k, (f, img) in enumerate(shots):
        r = tr.step(img, heading_deg=f.prior_deg, odometry=None if k == 0 else f.odometry, timestamp=f.t_s,
                    rng=f.locate_seed)
        out[FIRST + k] = (r.mode, r.reason, math.hypot(r.x - f.x, r.y - f.y))
    return out


def test_a_search_that_found_the_truth_but_not_enough_of_it_confirms_the_next_frame(frames):
    """Frame 1742's search lands on the truth but its view shows under 30 % of the map's lines
    there: not found. With ``confirm_rejected`` (the plugin's setting) frame 1743's answer agrees
    with that place and is taken, 5 frames after the kidnap; without it the track waits for
    frame 1744. No frame before is reported at a wrong place other than the old prediction."""
    asked = _tracked(frames)
    assert [asked[i][:2] for i in range(KIDNAP, 1744)] == [("predict", "innovation")] * 2 + \
        [("predict", "unsure")] * 2 + [("predict", "not-found"), ("global", "score")]
    assert asked[1743][2] < 0.05 and asked[1744][2] < 0.05
    off = _tracked(frames, confirm_rejected=False)
    assert off[1743][:2] == ("predict", "unsure") and off[1744][:2] == ("global", "score")
    assert off[1744][2] < 0.05
