"""Runs the plugin of docs/writing-a-plugin.md (docs/examples/floorplan_plugin.py), so the page cannot rot."""

from __future__ import annotations

import importlib.util
import math
import re
import sys
from pathlib import Path

import pytest

from mapmatch import Locator
from mapmatch.plugins import make_registry
from mapmatch.tracking import Tracker, map_symmetries

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "examples" / "floorplan_plugin.py"
PAGE = ROOT / "docs" / "writing-a-plugin.md"


@pytest.fixture(scope="module")
def fp():
    spec = importlib.util.spec_from_file_location("floorplan_plugin", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["floorplan_plugin"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    yield mod
    sys.modules.pop("floorplan_plugin", None)


@pytest.fixture(scope="module")
def plan(fp, tmp_path_factory):
    return fp.draw_demo_plan(tmp_path_factory.mktemp("plan") / "plan.png")


@pytest.fixture(scope="module")
def loc(fp, plan):
    reg = make_registry(entry_points=False, plugins=[fp])  # as if installed, without installing
    assert "floorplan" in reg.maps()
    return Locator("floorplan", registry=reg, map=str(plan))


def test_page_shows_the_tested_code():
    """Every python block of the page that names the example file is copied from it verbatim."""
    src = EXAMPLE.read_text()
    blocks = re.findall(r"```python\n# docs/examples/floorplan_plugin.py\n(.*?)```", PAGE.read_text(), re.S)
    assert len(blocks) >= 4
    for b in blocks:
        for chunk in b.split("\n# ...\n"):
            assert chunk.strip() in src, chunk[:200]
    assert '[project.entry-points."mapmatch.plugins"]' in PAGE.read_text()


def test_map_built_from_png(loc):
    g = loc.grid
    assert g.shape == (160, 200) and g.cell_m == 0.05
    assert g.extent.tolist() == [[0.0, 10.0], [0.0, 8.0]]
    assert 0.03 < g.features.mean() < 0.2 and map_symmetries(g) == ()  # an asymmetric plan: no twins


@pytest.mark.parametrize("x, y, h", [(3.0, 2.5, 30.0), (7.5, 6.0, -120.0)])
def test_locates_rendered_frame(fp, loc, plan, x, y, h):
    img = fp.render(loc.camera, x=x, y=y, heading_deg=h, rng=0, map=str(plan))
    assert img.shape == (240, 320, 3)
    r = loc.locate(img, heading_deg=h + 10.0, rng=0)  # a compass 10° off
    assert math.hypot(r.x - x, r.y - y) < 0.10, (r.x, r.y)
    assert abs(r.heading_deg - h) < 3.0 and r.score > 0.9
    assert r.heading_source == "hough"


def test_tracker_works_on_the_new_plugin(fp, loc, plan):
    tr = Tracker(loc, rng=0)
    poses = [(3.0, 2.5, 30.0), (3.13, 2.575, 30.0), (3.26, 2.65, 32.0)]
    odo = [None, (0.15, 0.0, 0.0), (0.15, 0.0, 2.0)]
    out = [tr.step(fp.render(loc.camera, x=x, y=y, heading_deg=h, rng=i, map=str(plan)),
                   heading_deg=h, odometry=o) for i, ((x, y, h), o) in enumerate(zip(poses, odo))]
    assert [r.mode for r in out] == ["global", "track", "track"]
    assert all(math.hypot(r.x - p[0], r.y - p[1]) < 0.15 for r, p in zip(out, poses))
    assert out[2].evaluations * 4 < out[0].evaluations
