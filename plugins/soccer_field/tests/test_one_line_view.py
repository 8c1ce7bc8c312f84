"""A view of one straight line fits anywhere along it: its answer is not confident.

Frame 76 of ``mapmatch bench --plugin soccer_field --frames 300 --seed 2 --camera-profile
nao-v6-top``: a NAO head camera near a corner looks along the touchline, the only paint it
shows. The search lands 1.9 m along the line from the truth, where the view fits exactly as
well (the same score), and its best separated rival is an unpolished swarm point far below;
the evidence alone calls it right (0.96). The fit's curvature is flat along the line (σ ≈
1.7 m there); polished again 30 cm either way along it, the pose stays put and fits as well,
so that covariance bounds the confidence. A flat curvature alone is no ridge: frame 82 of the
default bench (seed 0) has σ ≈ 2 m along y from its finite differences, yet a polish started
30 cm off comes back, and the answer (2 cm off) stays confident.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch_soccer_field.bench.config import BenchConfig
from mapmatch_soccer_field.bench.frames import FrameWorker, make_match
from mapmatch.uncertainty import within_probability


def _located(cfg, index):
    f = make_match(cfg)[index]
    worker = FrameWorker(cfg)
    loc = worker.locators[cfg.optimisers[0]]
    image = worker.render(f)
    return f, loc, image, loc.locate(image, heading_deg=f.prior_deg, rng=f.locate_seed)


def _long_axis(r):
    w, v = np.linalg.eigh(np.asarray(r.covariance)[:2, :2])
    return math.sqrt(w[1]), v[:, 1]


def test_the_answer_of_a_one_line_view_is_as_unsure_as_its_covariance_along_the_line():
    f, loc, image, r = _located(BenchConfig(frames=300, seed=2, profile="nao-v6-top"), 76)
    # the answer slid along the touchline (y within 5 cm, x 1.9 m off) and fits as the truth does
    assert abs(r.y - f.y) < 0.05 and abs(r.x - f.x) > 1.0
    truth = loc.matcher.polish(image, pose=(f.x, f.y, f.heading_deg))
    assert abs(truth.score - r.score) < 0.01
    # its evidence would call it right; its covariance knows the line leaves x free
    cal = loc.matcher.calibration
    assert cal.integrity.confidence(r.evidence) >= cal.confident_at
    sigma, axis = _long_axis(r)
    assert sigma > 1.0 and abs(axis[0]) > 0.99
    check = r.extra["ridge_check"]
    assert check["ridge"] and check["shift_m"] > 0.15 and check["score_drop"] <= cal.ridge_tolerance
    assert r.confidence <= within_probability(r.covariance, cal.confident_within_m) < 0.1
    assert not r.confident and r.protection_radius_m > abs(r.x - f.x)


@pytest.mark.parametrize("index", [82])
def test_a_curvature_flat_only_at_its_finite_differences_keeps_the_answer_confident(index):
    f, loc, _, r = _located(BenchConfig(frames=500, seed=0), index)
    assert math.hypot(r.x - f.x, r.y - f.y) < 0.05
    sigma, _ = _long_axis(r)
    assert sigma > 1.0  # the curvature's: flat at the stencil's 2 cm
    assert within_probability(r.covariance, loc.matcher.calibration.confident_within_m) < 0.1
    check = r.extra["ridge_check"]
    assert not check["ridge"] and check["shift_m"] < 0.15  # both starts came back
    assert r.confident
