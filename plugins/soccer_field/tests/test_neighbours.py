"""A global look polishes starts around its best pose: junctions of one shape a metre apart."""

from __future__ import annotations

import math
from dataclasses import replace

from mapmatch import Locator
from mapmatch_soccer_field.bench.integrity import frames


def test_a_junction_beside_the_one_the_swarm_found_is_polished_and_wins():
    """The 34th ordinary frame of the integrity bench's seed 2: a T where a line meets the goal
    line, 0.9 m from the T of the goal area's line on the same goal line. The swarm settles on
    the wrong T (score 0.946, under ``refine_neighbour_below``; confident 0.92, 0.89 m off);
    polished from 0.9 m beside it, the true one scores 0.987 and is the answer, within 5 cm."""
    frame = list(frames("ordinary", 34, rng=(2, 0)))[-1]
    x, y, _ = frame.truth
    loc = Locator("soccer_field")
    assert loc.matcher.settings.refine_neighbour_m == 0.9 and loc.matcher.settings.refine_neighbour_below == 0.96
    r = loc.locate(frame.image, heading_deg=frame.prior_deg, rng=(2, 0, 33))
    assert math.hypot(r.x - x, r.y - y) < 0.05 and r.score > 0.98
    alone = Locator("soccer_field")
    alone.matcher.settings = replace(alone.matcher.settings, refine_neighbour_m=None)
    q = alone.locate(frame.image, heading_deg=frame.prior_deg, rng=(2, 0, 33))
    assert 0.7 < math.hypot(q.x - x, q.y - y) < 1.1 and q.score < r.score - 0.03
