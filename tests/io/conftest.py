"""Fixtures of the navigation-stack tests: small streams of rendered frames."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from mapmatch.tracking import predict_pose

T0 = 1704067200.0  # 2024-01-01T00:00:00Z: GPS week 2295, 86 418 000 ms


@pytest.fixture(scope="session")
def flight(tmp_path_factory):
    """Three views of a flight over the aerial demo map, half a second apart, with a log
    giving each its compass and Unix time."""
    aerial = pytest.importorskip("mapmatch_aerial.plugin")
    from mapmatch_aerial.sim import demo_map, render_view

    d = tmp_path_factory.mktemp("flight")
    m, cam = demo_map(season=0), aerial.default_camera()
    pose, lines = np.array([m.bounds[0].mean(), m.bounds[1].mean() - 300.0, 70.0]), []
    for i in range(3):
        cv2.imwrite(str(d / f"v{i}.png"), render_view(m, cam, x=pose[0], y=pose[1], heading_deg=pose[2]))
        lines.append({"heading_deg": float(pose[2]) + 2.0, "timestamp": T0 + 0.5 * i})
        pose = predict_pose(pose, (20.0, 0.0, 0.0))  # 40 m/s along the heading
    (d / "log.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    return d


@pytest.fixture(scope="session")
def loc():
    """The soccer field's default Locator, built once: it keeps no state between calls."""
    from mapmatch import Locator

    return Locator("soccer_field")
