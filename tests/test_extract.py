"""Line extraction: the colour tests, the "white between green" run test and its limits."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mapmatch.camera import Camera
from mapmatch.errors import NoFeaturesError
from mapmatch_soccer_field.extract import LineExtractor, _runs, line_run_limits
from mapmatch_soccer_field.plugin import DEFAULT_CAMERA

CAM = Camera.from_dict(DEFAULT_CAMERA)
GREEN = (40, 140, 40)   # BGR carpet
PAINT = (235, 235, 235)


def test_runs_count_non_green_pixels_through_each_pixel():
    g = np.ones((1, 10), bool)
    g[0, 3:6] = False          # a run of 3
    g[0, 8:] = False           # a run of 2 touching the border (border counts as green)
    r = _runs(g, 1)[0]
    assert r.tolist() == [-1, -1, -1, 3, 3, 3, -1, -1, 2, 2]
    assert _runs(g.T, 0)[:, 0].tolist() == r.tolist()


def test_run_limits_follow_the_ground_scale():
    """Pinned: at the principal row (ground 0.6 / tan 30° = 1.039 m ahead) a horizontal
    pixel spans (1.039² + 0.36)^½ / 320 = 3.75 mm, so a 5 cm line is 13.3 px wide; with
    factor 2 and 3 px slack the limit is 29.7 px, 15 at step 2."""
    lim = line_run_limits(CAM, line_width_m=0.05, factor=2.0, slack_px=3.0, step=2)
    row = int(round(CAM.cy))
    k = (row - lim.row0) // lim.step
    d = np.hypot(0.6 / np.tan(np.radians(30.0)), 0.6)
    m_h = d / CAM.fx
    # the limit uses the nearest of three columns of the row: the centre one
    assert lim.horizontal[k] == int(np.ceil((2 * 0.05 / m_h + 3.0) / 2))
    assert lim.horizontal[k] == 15
    # farther rows (smaller v) allow shorter runs, far rows foreshorten vertically
    assert lim.horizontal[0] < lim.horizontal[-1]
    assert lim.vertical[0] < lim.horizontal[0]  # far lines are foreshortened vertically
    # rows seeing nothing nearer than max_range are not tested
    far = CAM.pixels_to_ground(np.array([[CAM.cx, lim.row0 - 1.0]]))[0][0]
    assert not np.hypot(*far) <= 5.0


def _frame() -> np.ndarray:
    img = np.zeros((480, 640, 3), np.uint8)
    img[:] = GREEN
    img[:60] = (90, 90, 90)                                   # a grey wall above the carpet
    cv2.rectangle(img, (200, 10), (300, 50), PAINT, -1)       # a white ad on the wall
    cv2.line(img, (0, 300), (639, 300), PAINT, 8)              # a painted line across the view
    cv2.rectangle(img, (450, 150), (520, 290), PAINT, -1)      # a white robot body on the carpet
    return img


def test_between_green_keeps_lines_and_drops_blobs_and_walls():
    img = _frame()
    plain = LineExtractor().extract(img).mask
    runs = LineExtractor.for_camera(CAM).extract(img).mask
    line = np.zeros_like(plain)
    line[296:305] = True
    robot = np.zeros_like(plain)
    robot[150:291, 450:521] = True
    # the colour test alone takes the robot (and, through the field hull, nothing of the wall here)
    assert plain[robot].mean() > 0.9
    assert runs[robot & ~line].mean() < 0.05
    assert runs[line].mean() > 0.9
    assert not runs[:60].any()


def test_min_channel_test_finds_a_thin_far_line_the_hsv_test_misses():
    """A sub-pixel line blended 40 % into the carpet: saturation too high for the HSV test,
    min(B, G, R) still well above the carpet's."""
    img = np.zeros((480, 640, 3), np.uint8)
    img[:] = GREEN
    mix = (0.4 * np.array(PAINT) + 0.6 * np.array(GREEN)).astype(np.uint8)
    img[150] = mix
    hsv = LineExtractor(open_px=0)
    with pytest.raises(NoFeaturesError):
        hsv.extract(img)
    found = LineExtractor.for_camera(CAM).extract(img).mask
    assert found[150].mean() > 0.95
    assert found.sum() == found[150].sum()


def test_unknown_white_test_is_rejected():
    with pytest.raises(ValueError, match="white_test"):
        LineExtractor(white_test="bright")
