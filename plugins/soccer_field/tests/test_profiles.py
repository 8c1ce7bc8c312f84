"""Bench camera profiles and the renderer's realism: a distorted lens, sunlight, hard shadows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mapmatch import MapmatchError
from mapmatch_soccer_field import field_model
from mapmatch_soccer_field.bench import main
from mapmatch_soccer_field.bench.config import BenchConfig
from mapmatch_soccer_field.sim import Scene, render_frame
from mapmatch_soccer_field.sim.jittered_camera import DistortedJitteredCamera, JitteredCamera, jittered
from mapmatch_soccer_field.sim.light import light_texture
from mapmatch_soccer_field.sim.profiles import PROFILES, camera_profile

SPL = field_model("spl")
PLAIN = dict(noise_sigma=0, robots=0, ball=False, illumination_gradient=0, vignetting=0, white_balance=0,
             background=False)


def test_profiles_are_the_robots_cameras():
    top = PROFILES["nao-v6-top"].nominal()
    assert top.fx == pytest.approx(320 / np.tan(np.radians(56.3 / 2)), abs=0.01) and top.height_m == 0.45
    assert PROFILES["nao-v6-bottom"].nominal().tilt_deg == 40.0
    wide = PROFILES["kidsize-wide"].nominal()
    assert wide.has_distortion and wide.dist[0] < -0.2
    assert PROFILES["nao-v6-top"].nominal(tilt_deg=-5.0).tilt_deg == -5.0  # looking slightly up
    with pytest.raises(MapmatchError, match="unknown camera profile"):
        camera_profile("gopro")


def test_the_lens_map_renders_what_the_distorted_camera_sees():
    """The pinhole render through the cached lens map equals a direct render of the
    distorted camera (each pixel's own undistorted ray), on the ground."""
    cam = PROFILES["kidsize-wide"].nominal()
    jc = jittered(SPL, cam)
    assert isinstance(jc, DistortedJitteredCamera) and isinstance(jittered(SPL, PROFILES["default"].nominal()),
                                                                  JitteredCamera)
    pose = dict(x=-1.0, y=0.5, heading_deg=20.0)
    sc = Scene(**PLAIN)
    a = jc.render(**pose, tilt_deg=cam.tilt_deg + 0.5, roll_deg=-0.5, height_m=0.66, scene=sc, rng=1)
    b = render_frame(SPL, cam.with_(tilt_deg=cam.tilt_deg + 0.5, roll_deg=-0.5, height_m=0.66), **pose, scene=sc,
                     rng=1)
    assert a.shape == b.shape == (480, 640, 3)
    assert np.abs(a.astype(int) - b.astype(int))[200:].mean() < 3.0


def test_sunlight_brightens_and_shadows_darken_the_carpet_where_the_venue_puts_them():
    lt = light_texture(SPL, 4, 5, 3)
    gain = lt.gain[..., 0]
    assert gain.max() > 1.6 and gain.min() < 0.62 and np.median(gain) == 1.0
    assert light_texture(SPL, 4, 5, 3) is lt and light_texture(SPL, 0, 0, 3) is None  # cached per venue; none
    cam = PROFILES["default"].nominal()
    pose = dict(x=0.0, y=0.0, heading_deg=0.0)
    plain = render_frame(SPL, cam, **pose, scene=Scene(**PLAIN, world_seed=3), rng=0).astype(int)
    lit = render_frame(SPL, cam, **pose, scene=Scene(**PLAIN, world_seed=3, sun_patches=8, hard_shadows=8),
                       rng=0).astype(int)
    d = (lit - plain).sum(axis=2)
    assert (d > 60).mean() > 0.01 and (d < -60).mean() > 0.001  # some of the view in sun, some in shadow
    with pytest.raises(MapmatchError, match="sun_patches"):
        Scene(sun_patches=-1)


def test_realism_reaches_the_match_and_the_command_line():
    cfg = BenchConfig(realism=True, profile="nao-v6-top", tilt_deg=-3.0, compass=False)
    sc = cfg.scenario()
    assert sc.sun_patches > 0 and sc.hard_shadows > 0 and sc.extra_balls > 0
    assert cfg.camera().tilt_deg == -3.0 and cfg.camera().fx == PROFILES["nao-v6-top"].camera["fx"]
    from mapmatch_soccer_field.bench.config import command_line

    cmd = command_line(cfg)
    assert "--camera-profile nao-v6-top" in cmd and "--tilt-deg -3" in cmd and "--realism" in cmd
    assert "--no-compass" in cmd


def test_tiny_profile_bench_without_a_compass(tmp_path):
    out = tmp_path / "b"
    assert main(["--frames", "4", "--camera-profile", "nao-v6-top", "--no-compass", "--realism", "--out",
                 str(out)]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["settings"]["camera_profile"] == "nao-v6-top" and rep["settings"]["compass"] is False
    targets = {t["target"] for t in rep["targets_real_robots"]}
    assert any("symmetry" in t for t in targets)
    assert "no compass" in (out / "report.md").read_text().splitlines()[0]


def test_a_bottom_cameras_view_spans_too_little_ground_to_be_sure_a_head_cameras_enough():
    """``view_extent_m`` (the matcher's ``extra``): the NAO bottom camera's view of a line
    spans 0.95 m, below the soccer tracker's ``sure_extent_m`` (1.5 m); the default camera's
    view from the same pose 4.7 m."""
    from mapmatch import Locator
    from mapmatch.tracking import TrackerConfig
    from mapmatch_soccer_field.tuning import TRACKER

    assert TRACKER["sure_extent_m"] == 1.5 and TrackerConfig().recheck.sure_extent_m is None
    pose = dict(x=2.0, y=1.5, heading_deg=0.0)
    spans = {}
    for name in ("nao-v6-bottom", "default"):
        cam = PROFILES[name].nominal()
        img = render_frame(SPL, cam, **pose, scene=Scene(**PLAIN), rng=0)
        r = Locator("soccer_field", camera=cam).locate(img, heading_deg=0.0, rng=0)
        spans[name] = r.extra["view_extent_m"]
    assert 0.5 < spans["nao-v6-bottom"] < 1.3 < 2.5 < spans["default"]
