"""Without a compass: every heading the lines allow is searched; the field's twins come back
as two equal hypotheses, flagged ambiguous."""

from __future__ import annotations

import math

import pytest

from mapmatch import Locator
from mapmatch.geometry import angle_diff_deg
from mapmatch.matcher.compassless import candidate_headings
from mapmatch_soccer_field import field_model
from mapmatch_soccer_field.sim import plain_frame

POSES = [(1.85, -1.10, 35.0), (-2.6, 1.4, -150.0), (3.1, 0.4, 170.0), (-0.8, -2.2, 80.0), (0.4, 1.9, -95.0),
         (-3.6, -0.3, 10.0)]


def _right(x, y, h, truth):
    return math.hypot(x - truth[0], y - truth[1]) <= 0.3 and abs(float(angle_diff_deg(h, truth[2]))) <= 15.0


@pytest.fixture(scope="module")
def loc():
    return Locator("soccer_field")


@pytest.mark.parametrize("pose", POSES)
def test_the_answer_or_its_twin_is_the_truth_and_both_are_listed(loc, pose):
    img = plain_frame(field_model("spl"), loc.camera, x=pose[0], y=pose[1], heading_deg=pose[2], rng=1)
    r = loc.locate(img, heading_deg=None, rng=0)
    assert r.ambiguous == "symmetry" and len(r.hypotheses) == 2
    a, b = r.hypotheses
    assert (a.x, a.y, a.heading_deg) == (r.x, r.y, r.heading_deg)
    # the twin under the half turn about the centre spot, of equal weight and score
    assert (b.x, b.y) == pytest.approx((-a.x, -a.y)) and abs(float(angle_diff_deg(b.heading_deg, a.heading_deg + 180))) < 1e-9
    assert a.weight == b.weight == 0.5 and a.score == b.score == r.score
    assert any(_right(h.x, h.y, h.heading_deg, pose) for h in r.hypotheses)
    assert r.to_dict()["hypotheses"][1]["weight"] == 0.5 and r.to_dict()["ambiguous"] == "symmetry"


def test_a_compass_gives_one_answer(loc):
    x, y, h = POSES[0]
    img = plain_frame(field_model("spl"), loc.camera, x=x, y=y, heading_deg=h, rng=1)
    r = loc.locate(img, heading_deg=h + 10, rng=0)
    assert r.ambiguous is None and r.hypotheses == () and _right(r.x, r.y, r.heading_deg, (x, y, h))


def test_candidate_headings_are_the_lines_directions_over_half_a_turn(loc):
    x, y, h = POSES[0]
    img = plain_frame(field_model("spl"), loc.camera, x=x, y=y, heading_deg=h, rng=1)
    top = loc.matcher.observe(img).top
    half = candidate_headings(loc.matcher.heading, top, half_turn=True)
    full = candidate_headings(loc.matcher.heading, top, half_turn=False)
    assert len(half) == 2 and len(full) == 4
    assert min(abs(float(angle_diff_deg(c, h))) for c in full) < 3.0  # one of them is the heading
    assert abs(float(angle_diff_deg(half[1], half[0]))) == pytest.approx(90.0)


def test_a_map_without_symmetry_has_no_twin():
    from mapmatch.plugins import make_registry
    from mapmatch.testing import lines_plugin, render_lines

    reg = make_registry(entry_points=False, plugins=[lines_plugin()])
    loc = Locator("lines", registry=reg, cache=False)
    assert loc.matcher.symmetries == ()
    img = render_lines(loc.camera, x=2.0, y=1.5, heading_deg=40.0)
    r = loc.locate(img, heading_deg=None, rng=0)
    assert r.ambiguous is None and len(r.hypotheses) == 1 and r.hypotheses[0].weight == 1.0
    assert _right(r.x, r.y, r.heading_deg, (2.0, 1.5, 40.0))
