"""The debug overlay: the map drawn where the paint is, the horizon where the formula puts it."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.cli import main
from mapmatch.testing import camera_file
from mapmatch.overlay import COLOURS, debug_image, horizon_pixels, project_map
from mapmatch_soccer_field import field_model
from mapmatch_soccer_field.sim import plain_frame

POSE = (1.0, -1.5, 120.0)


@pytest.fixture(scope="module")
def loc():
    return Locator("soccer_field")


def test_the_map_at_the_true_pose_lands_on_the_paint(loc):
    img = plain_frame(field_model("spl"), loc.camera, x=POSE[0], y=POSE[1], heading_deg=POSE[2], rng=0)
    paint = cv2.dilate((img.min(axis=2) > 180).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    uv = np.rint(project_map(loc.grid, loc.camera, x=POSE[0], y=POSE[1], heading_deg=POSE[2],
                             max_range_m=4.0)).astype(int)
    assert len(uv) > 200
    assert paint[uv[:, 1], uv[:, 0]].mean() > 0.9
    # 2 m off, almost nothing lands on it
    off = np.rint(project_map(loc.grid, loc.camera, x=POSE[0] + 2.0, y=POSE[1], heading_deg=POSE[2],
                              max_range_m=4.0)).astype(int)
    assert paint[off[:, 1], off[:, 0]].mean() < 0.4


def test_the_horizon_is_where_the_tilt_puts_it(loc):
    hz = horizon_pixels(loc.camera)
    # tilt 30°, no roll: v = cy − fy · tan 30° on every column
    assert np.allclose(hz[:, 1], 239.5 - 320.0 * math.tan(math.radians(30.0)), atol=1e-6)
    rolled = horizon_pixels(loc.camera.with_(roll_deg=5.0))
    slope = np.polyfit(rolled[:, 0], rolled[:, 1], 1)[0]
    assert slope == pytest.approx(math.tan(math.radians(-5.0)), abs=0.01)


def test_debug_image_draws_every_layer(loc):
    img = plain_frame(field_model("spl"), loc.camera, x=POSE[0], y=POSE[1], heading_deg=POSE[2], rng=0)
    r, tr = loc.trace(img, heading_deg=POSE[2] - 8, rng=0)
    out = debug_image(img, camera=loc.camera, grid=loc.grid, features=tr.features, answer=r, rival=r.second,
                      note="test")
    assert out.shape == img.shape and not np.array_equal(out, img)
    for key in ("features", "answer", "horizon", "boundary"):
        assert np.all(out == COLOURS[key], axis=2).sum() > 50, key
    assert tr.features.boundary is not None and len(tr.features.boundary) >= 2


def test_cli_writes_the_debug_image_also_when_the_locate_fails(tmp_path, capsys):
    img = plain_frame(field_model("spl"), Locator("soccer_field").camera, x=POSE[0], y=POSE[1],
                      heading_deg=POSE[2], rng=0)
    src, out = tmp_path / "f.png", tmp_path / "dbg.png"
    cv2.imwrite(str(src), img)
    cam = camera_file(tmp_path)
    assert main(["locate", "--camera", cam, "--image", str(src), "--heading-deg", "110", "--debug-image", str(out)]) == 0
    assert cv2.imread(str(out)).shape == img.shape
    black, out2 = tmp_path / "black.png", tmp_path / "dbg2.png"
    cv2.imwrite(str(black), np.zeros_like(img))
    assert main(["locate", "--camera", cam, "--image", str(black), "--debug-image", str(out2)]) == 2
    assert "no green field" in capsys.readouterr().err and cv2.imread(str(out2)) is not None
    assert main(["locate", "--camera", cam, "--image", str(src), "--debug-image", str(tmp_path / "dbg.gif")]) == 2
    assert "must name a .png or .jpg" in capsys.readouterr().err
