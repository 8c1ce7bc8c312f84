"""The search's speed options: the swarm's early stop and the heading fit's point budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch import Locator, MapmatchError
from mapmatch.contracts import TopView
from mapmatch.heading import HoughHeading
from mapmatch_soccer_field.plugin import render


def test_presets_and_options_set_the_swarms_patience_and_the_fits_points():
    assert Locator("soccer_field").matcher.optimiser.patience is None
    assert Locator("soccer_field").matcher.heading.fit_points == 1500
    paper = Locator("soccer_field", preset="paper").matcher
    assert paper.optimiser.patience is None and paper.heading.fit_points == 1500
    m = Locator("soccer_field", swarm_patience=0, heading_fit_points=800).matcher
    assert m.optimiser.patience is None and m.heading.fit_points == 800
    assert Locator("soccer_field", swarm_patience=9).matcher.optimiser.patience == 9
    assert Locator("soccer_field").matcher.levelling.hough_theta_deg == 0.5
    assert Locator("soccer_field", levelling_theta_deg=1.0).matcher.levelling.hough_theta_deg == 1.0


@pytest.mark.parametrize("options, match", [({"swarm_patience": -1}, "swarm_patience"),
                                            ({"swarm_patience": 1.5}, "swarm_patience"),
                                            ({"swarm_patience": 3, "optimiser": "exhaustive"}, "pso"),
                                            ({"heading_fit_points": 4}, "fit_points"),
                                            ({"levelling_theta_deg": 0.0}, "hough_theta_deg"),
                                            ({"levelling_theta_deg": 1.0, "preset": "paper"}, "level")])
def test_bad_search_options_are_refused(options, match):
    with pytest.raises(MapmatchError, match=match):
        Locator("soccer_field", **options)


def test_the_heading_fit_on_300_points_finds_the_lines_angle():
    """A painted line 3 m long at 23.4° in the top view (20 000 points, 1.5 cm of noise
    across it): the robust fit on 300 of them gives its angle as well as on 1500."""
    rng = np.random.default_rng(5)
    t = rng.uniform(0.5, 3.5, 20_000)
    a = math.radians(23.4)
    across = rng.normal(0.0, 0.015, len(t))
    pts = np.column_stack([t * math.cos(a) - across * math.sin(a), -1.0 + t * math.sin(a) + across * math.cos(a)])
    pts = pts[np.argsort(pts[:, 1], kind="stable")]  # an image's row order
    angles = {}
    for n in (300, 1500):
        angle, _ = HoughHeading(symmetry_deg=90.0, fit=True, fit_points=n).longest_line(pts)
        angles[n] = angle
    assert abs(angles[300] - 23.4) < 0.1 and abs(angles[1500] - 23.4) < 0.1
    # a prior near the line's heading picks −angle
    est = HoughHeading(symmetry_deg=90.0, fit=True, fit_points=300).estimate(TopView(pts), -20.0)
    assert est.source == "hough" and abs(est.heading_deg + 23.4) < 0.1


def test_an_early_stopped_search_locates_the_frame(loc):
    """-O swarm_patience=5: a frame is located to a few centimetres with fewer evaluations
    than the swarm's full rounds, and the same seed gives the same answer."""
    x, y, h = 1.2, -0.8, 140.0
    img = render(loc.camera, x=x, y=y, heading_deg=h, rng=3)
    early = Locator("soccer_field", swarm_patience=5)
    r = early.locate(img, heading_deg=h + 7.0, rng=11)
    full = loc.locate(img, heading_deg=h + 7.0, rng=11)
    assert math.hypot(r.x - x, r.y - y) < 0.05 and abs(r.heading_deg - h) < 1.0
    assert math.hypot(full.x - r.x, full.y - r.y) < 0.02
    assert r.evaluations < full.evaluations
    again = early.locate(img, heading_deg=h + 7.0, rng=11)
    assert (again.x, again.y, again.heading_deg) == (r.x, r.y, r.heading_deg)


@pytest.mark.parametrize("seed", range(4))
def test_the_heading_fit_selects_the_points_near_the_segment_as_over_the_whole_view(seed):
    """The fit's points: those within 1.5 cells across and 2 along of the Hough segment,
    found here over the whole view, give the angle the fit finds (it tests only the
    segment's box)."""
    import cv2

    rng = np.random.default_rng(seed)
    est = HoughHeading(symmetry_deg=90.0, fit=True)
    pts = rng.uniform(-4.5, 4.5, (6000, 2))
    a, b = rng.uniform(-80, 80, 2) + 90.0, rng.uniform(-80, 80, 2) + 90.0  # raster cells
    t = rng.uniform(-0.1, 1.1, 3000)
    on = a + t[:, None] * (b - a) + rng.normal(0.0, 0.8, (3000, 2))
    pts = np.vstack([pts, (on - 90.0) * 0.05])
    seg = np.array([*a, *b], float)
    angle = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) % 180.0
    p = pts / 0.05 + 90.0
    d = (b - a) / np.hypot(*(b - a))
    rel = p - a
    along, across = rel @ d, np.abs(rel @ np.array([-d[1], d[0]]))
    q = p[(across <= 1.5) & (along >= -2) & (along <= np.hypot(*(b - a)) + 2)]
    q = q[np.linspace(0, len(q) - 1, min(len(q), 1500)).astype(np.int64)]
    vx, vy, _, _ = cv2.fitLine(q.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
    want = math.degrees(math.atan2(vy, vx)) % 180.0
    assert abs(((want - angle) + 90.0) % 180.0 - 90.0) < 3.0  # the reference keeps its fit
    assert est._fit(pts, seg, angle) == want
