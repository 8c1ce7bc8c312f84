"""Cameras at and near nadir: a tilt correction may pass 90° (the second look, the polish, a
tracker's carried attitude) and must give the same camera, exactly, with tilt in (−90, 90]."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.errors import CameraError
from mapmatch.geometry import Camera, equivalent_attitude, rotation_matrix
from mapmatch.matcher.observation import tilted
from mapmatch.plugins import make_registry
from mapmatch.testing import LINES_CAMERA, lines_plugin, render_lines
from mapmatch.tracking import Tracker


@pytest.mark.parametrize("h, t, r", [(0.0, 91.5, 0.0), (37.0, 95.0, 12.0), (-150.0, 135.0, -80.0),
                                     (10.0, 180.0, 3.0), (-20.0, -100.0, 40.0), (5.0, 260.0, 170.0)])
def test_a_tilt_past_nadir_is_the_camera_turned_about_and_rolled_half_a_turn(h, t, r):
    h2, t2, r2 = equivalent_attitude(h, t, r)
    assert -90.0 < t2 <= 90.0 and -180.0 < r2 <= 180.0
    np.testing.assert_allclose(rotation_matrix(h2, t2, r2), rotation_matrix(h, t, r), atol=1e-12)
    # the roll is not merely negated (that is another camera unless the roll is ±90°)
    assert not np.allclose(rotation_matrix(h + 180.0, 180.0 - t, -r), rotation_matrix(h, t, r), atol=1e-6)
    assert equivalent_attitude(h, 60.0, r) == (h, 60.0, r)  # a valid tilt is left alone


def test_a_corrected_camera_projects_as_the_uncorrected_formula_says():
    cam = Camera.from_dict(dict(LINES_CAMERA, height_m=2.5, tilt_deg=90.0))
    gen = np.random.default_rng(0)
    uv = gen.uniform([0, 0], [cam.width - 1, cam.height - 1], size=(300, 2))
    for dt, dr in [(1.5, 0.0), (0.0117, 0.3), (4.0, -2.0), (-1.5, 0.0)]:
        c = tilted(cam, (dt, dr))
        assert -90.0 < c.tilt_deg <= 90.0 and c.turned == (dt > 0)
        assert c.attitude_deg == pytest.approx((90.0 + dt, dr), abs=1e-12)
        for heading in (0.0, 33.0, -120.0):
            R = rotation_matrix(heading, 90.0 + dt, dr)  # the formula with the tilt past 90°
            np.testing.assert_allclose(c.rotation(heading), R, atol=1e-12)
            g, ok = c.pixels_to_ground(uv, heading_deg=heading)
            back, front = c.project(g[ok], heading_deg=heading)
            assert ok.all() and front.all()
            np.testing.assert_allclose(back, uv[ok], atol=1e-6)
        # corrections compose: back to the nominal camera
        assert tilted(c, (-dt, -dr)).attitude_deg == pytest.approx((90.0, 0.0), abs=1e-9)
    turned = tilted(cam, (1.5, 0.0))
    with pytest.raises(CameraError, match="no camera.json form"):
        turned.to_dict()
    with pytest.raises(CameraError, match=r"\(-90, 90\]"):
        cam.with_(tilt_deg=91.5)  # camera.json's range is unchanged


@pytest.mark.parametrize("tilt", [90.0, 89.6])
def test_nadir_cameras_are_located_and_tracked_with_second_looks(tilt):
    reg = make_registry(entry_points=False, plugins=[lines_plugin()])
    cam = dict(LINES_CAMERA, height_m=2.5, tilt_deg=tilt)
    loc = Locator("lines", registry=reg, camera=cam)
    # every global search gets a second look at 1.5° more tilt: past nadir for tilt 90
    loc.matcher.settings = replace(loc.matcher.settings, retry_below=1.0)
    gen = np.random.default_rng(4)
    errs = []
    for i in range(2):
        x, y, h = gen.uniform(2.5, 5.5), gen.uniform(2.0, 4.0), gen.uniform(-180, 180)
        r = loc.locate(render_lines(cam, x=x, y=y, heading_deg=h, rng=i), heading_deg=h + 4.0, rng=i)
        errs.append(math.hypot(r.x - x, r.y - y))
    assert max(errs) < 0.15, errs
    tr = Tracker(loc, rng=0)
    x, y, h = 2.0, 2.0, 20.0
    for k in range(6):  # the polish carries an attitude a little past 90° from frame to frame
        xk, yk = x + 0.12 * k * math.cos(math.radians(h)), y + 0.12 * k * math.sin(math.radians(h))
        r = tr.step(render_lines(cam, x=xk, y=yk, heading_deg=h, rng=k), heading_deg=h,
                    odometry=None if k == 0 else (0.12, 0.0, 0.0))
        assert math.hypot(r.x - xk, r.y - yk) < 0.15, (k, r.mode, r.x - xk, r.y - yk)
    assert r.mode == "track"
