"""The camera as an aircraft knows it: height, tilt and roll estimated with the pose; no compass."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.errors import CameraError, PluginError
from mapmatch.geometry import Camera, angle_diff_deg

pytest.importorskip("rasterio")

from mapmatch_aerial.camerafit import CameraPrior, typical_sigmas  # noqa: E402
from mapmatch_aerial.plugin import default_camera, make_ortho  # noqa: E402
from mapmatch_aerial.scan import SpectralScan, template_extent  # noqa: E402
from mapmatch_aerial.sim import demo_map, render_view, sample_pose  # noqa: E402


def _view(true: Camera, rng: int):
    """A view of the demo map's next season taken by ``true``, and its pose."""
    gen = np.random.default_rng(rng)
    season = demo_map(season=1)
    x, y, h = sample_pose(season, true, rng=gen)
    return render_view(season, true, x=x, y=y, heading_deg=h), (x, y, h)


def test_camera_json_sigmas_round_trip_and_bad_ones_are_refused():
    d = {**default_camera().to_dict(), "height_sigma_m": 50.0, "tilt_sigma_deg": 2.0}
    cam = Camera.from_dict(d)
    assert (cam.height_sigma_m, cam.tilt_sigma_deg, cam.roll_sigma_deg) == (50.0, 2.0, None)
    assert Camera.from_dict(cam.to_dict()) == cam
    for bad in (-1.0, float("nan"), "x"):
        with pytest.raises(CameraError, match="height_sigma_m"):
            Camera.from_dict({**d, "height_sigma_m": bad})
    prior = CameraPrior.of(cam, roll_sigma_deg=0.5)  # an option over camera.json's, else the default
    assert prior.height == pytest.approx(50.0 / cam.height_m) and prior.tilt_deg == 2.0 and prior.roll_deg == 0.5
    with pytest.raises(PluginError, match="height_sigma_m"):
        CameraPrior.of(cam, height_sigma_m=cam.height_m)


def test_a_focal_sigma_joins_the_heights_as_a_footprint_scale():
    """fx known to 3 % scales the footprint as a height known to 3 % does; with the height's
    own 4 %, the scale is known to √(3² + 4²) = 5 %."""
    base = default_camera()
    focal = base.with_(focal_sigma_px=0.03 * base.fx)
    assert CameraPrior.of(focal).height == pytest.approx(0.03)
    both = focal.with_(height_sigma_m=0.04 * base.height_m)
    assert CameraPrior.of(both).height == pytest.approx(0.05)
    assert CameraPrior.of(base).exact and not CameraPrior.of(focal).exact
    with pytest.raises(PluginError, match="footprint's scale"):
        CameraPrior.of(base.with_(focal_sigma_px=0.4 * base.fx, height_sigma_m=0.4 * base.height_m))


def test_the_spectral_scan_scores_as_the_direct_correlation():
    ortho = make_ortho("demo")
    cam = default_camera()
    img, _ = _view(cam, 1)
    m = Locator("aerial", camera=cam, map="demo").matcher
    _, _, pts = m._view_points(img)
    level = ortho.level(m.coarse_factor)
    box = level.cell_box(m.bounds)
    heads, scales = [10.0, 77.0, -150.0], [0.9, 1.0, 1.1]
    scan = SpectralScan(level, box, extent=template_extent(pts, heads, scales, level.cell_m))
    for h, k in zip(heads, scales):
        direct = level.dense(pts, h, box, k)
        assert np.abs(scan.dense(pts, h, k) - direct).max() < 1e-4 * np.abs(direct).max()


@pytest.mark.parametrize("rng", [2, 5])
def test_a_camera_told_wrong_is_estimated_with_the_pose(rng):
    told = default_camera()
    true = told.with_(height_m=told.height_m * 1.12).with_attitude(told.tilt_deg - 2.5, 2.0)
    img, (x, y, h) = _view(true, rng)
    exact = Locator("aerial", camera=told, map="demo")  # no σ stated: trusted as told
    r0 = exact.locate(img, heading_deg=h + 3.0, rng=0)
    loc = Locator("aerial", camera=told.with_(**typical_sigmas(told)), map="demo")  # σ 7.5 % of the height, 1.5°
    r = loc.locate(img, heading_deg=h + 3.0, rng=0)
    assert r0.extra["altitude_m"] == told.height_m and r0.extra["tilt_deg"] == told.tilt_deg  # trusted: kept
    err = math.hypot(r.x - x, r.y - y)
    assert err < 15.0 and err < math.hypot(r0.x - x, r0.y - y)
    assert abs(float(angle_diff_deg(r.heading_deg, h))) < 2.0
    assert r.extra["altitude_m"] == pytest.approx(true.height_m, rel=0.04)
    assert r.extra["tilt_deg"] == pytest.approx(true.tilt_deg, abs=1.5)
    assert r.attitude is not None and r.attitude.height_scale == pytest.approx(r.extra["scale"])


def test_without_a_compass_every_heading_is_searched():
    cam = default_camera()
    img, (x, y, h) = _view(cam, 3)
    loc = Locator("aerial", camera=cam, map="demo")
    r = loc.locate(img, heading_deg=None, rng=0)
    assert math.hypot(r.x - x, r.y - y) < 25.0 and abs(float(angle_diff_deg(r.heading_deg, h))) < 3.0


def _located(capsys, *flags: str) -> dict:
    from mapmatch.cli import main as cli

    assert cli(["locate", "--plugin", "aerial", "--json", *flags]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_cli_reads_a_compass_clockwise_from_north_or_none_at_all(capsys):
    from mapmatch.cli import main as cli
    from mapmatch_aerial.plugin import sample

    s = sample(rng=0)
    h = s.prior_heading_deg
    math_ = _located(capsys, "--heading-deg", str(h))
    for flags in (["--compass-deg", str(90.0 - h)], ["--heading-deg", str(90.0 - h), "--heading-convention", "aviation"]):
        r = _located(capsys, *flags)
        assert (r["x"], r["y"], r["heading_deg"]) == pytest.approx((math_["x"], math_["y"], math_["heading_deg"]))
    assert math.hypot(math_["x"] - s.x, math_["y"] - s.y) < 25.0
    free = _located(capsys, "--no-compass")
    assert math.hypot(free["x"] - s.x, free["y"] - s.y) < 25.0
    assert abs(float(angle_diff_deg(free["heading_deg"], s.heading_deg))) < 3.0
    assert cli(["locate", "--plugin", "aerial", "--heading-deg", "10", "--compass-deg", "80"]) == 2
    assert "give one compass prior" in capsys.readouterr().err


def test_a_tracked_frame_is_polished_from_the_prediction_inside_its_box():
    told = default_camera()
    true = told.with_(height_m=told.height_m * 1.06).with_attitude(told.tilt_deg + 1.5, -1.0)
    img, (x, y, h) = _view(true, 4)
    m = Locator("aerial", camera=told.with_(**typical_sigmas(told)), map="demo").matcher.for_tracking(
        heading_gate_deg=12.0)
    near, _ = m.run(img, heading_deg=h + 1.0, box=np.array([[x - 20, x + 40], [y - 30, y + 30]]), rng=0)
    assert math.hypot(near.x - x, near.y - y) < 15.0 and near.extra["altitude_m"] == pytest.approx(true.height_m,
                                                                                                   rel=0.05)
    box = np.array([[x + 200, x + 260], [y - 30, y + 30]])  # a prediction 230 m off: the fix stays in its box
    far, _ = m.run(img, heading_deg=h + 1.0, box=box, rng=0)
    assert box[0, 0] <= far.x <= box[0, 1] and box[1, 0] <= far.y <= box[1, 1] and far.score < near.score


def test_the_local_features_pose_is_polished_when_the_camera_is_known_only_to_its_sigma():
    # the local features fit the told camera: a tilt 3° off moves their pose height × tan(3°)
    told = default_camera()
    true = told.with_(height_m=told.height_m * 1.1).with_attitude(told.tilt_deg - 3.0, 1.5)
    gen = np.random.default_rng(2)
    season = demo_map(season=0)
    x, y, h = sample_pose(season, true, rng=gen)
    img = render_view(season, true, x=x, y=y, heading_deg=h)
    window = {"prior_x": x + 80.0, "prior_y": y - 50.0, "prior_radius_m": 300.0}  # a few footprints: features first
    shift = true.height_m * math.tan(math.radians(3.0))
    exact = Locator("aerial", camera=told, map="demo", **window).locate(img, heading_deg=h + 2.0, rng=0)
    assert exact.heading_source == "features" and math.hypot(exact.x - x, exact.y - y) > 0.6 * shift
    r = Locator("aerial", camera=told.with_(**typical_sigmas(told)), map="demo", **window).locate(
        img, heading_deg=h + 2.0, rng=0)
    assert r.heading_source == "features" and r.extra["fine_stage"] == "used" and r.extra["fine"]["used"]
    assert math.hypot(r.x - x, r.y - y) < 10.0 and abs(float(angle_diff_deg(r.heading_deg, h))) < 1.0
    assert r.extra["tilt_deg"] == pytest.approx(true.tilt_deg, abs=1.0)
    assert r.extra["altitude_m"] == pytest.approx(true.height_m, rel=0.03)
    assert r.confidence == pytest.approx(exact.confidence)  # the features' evidence, as for the told camera
    moved = r.extra["fine"]["polish_shift_m"]  # the polish moved the features' pose by the tilt's shift
    assert moved == pytest.approx(math.hypot(r.x - exact.x, r.y - exact.y), rel=0.05) and moved > 0.6 * shift
    assert "polish_shift_m" not in exact.extra["fine"]


def test_an_attitude_reading_turns_the_told_camera_and_replaces_its_sigma():
    told = default_camera().with_(**typical_sigmas(default_camera()))
    m = Locator("aerial", camera=told, map="demo").matcher
    read = m.with_reading((told.tilt_deg - 4.0, 2.5, 0.3))
    assert read.camera.attitude_deg == pytest.approx((told.tilt_deg - 4.0, 2.5))
    assert (read.prior.tilt_deg, read.prior.roll_deg, read.prior.height) == (0.3, 0.3, m.prior.height)
    assert read.camera.height_m == told.height_m and read.polisher is not None
    assert m.with_reading((told.tilt_deg, 0.0, 80.0)).prior.tilt_deg == 30.0  # beyond: unknown, not uncertain


@pytest.mark.parametrize("rng", [2, 6])
def test_a_gimbal_reading_places_a_camera_its_sigma_alone_cannot(rng):
    # the gimbal leans 4° from the told tilt: 2.7 σ of the told 1.5°, where the polish stops short
    told = default_camera().with_(**typical_sigmas(default_camera()))
    true = told.with_attitude(told.tilt_deg - 4.0, 2.5)
    img, (x, y, h) = _view(true, rng)
    loc = Locator("aerial", camera=told, map="demo")
    free = loc.locate(img, heading_deg=h + 2.0, rng=0)
    read = loc.locate(img, heading_deg=h + 2.0, rng=0, attitude_deg=true.attitude_deg, attitude_sigma_deg=0.3)
    err = math.hypot(read.x - x, read.y - y)
    assert err < 8.0 and err < math.hypot(free.x - x, free.y - y)
    assert read.extra["tilt_deg"] == pytest.approx(true.tilt_deg, abs=0.6)
    assert read.extra["roll_deg"] == pytest.approx(true.roll_deg, abs=0.6)


def test_a_camera_stating_its_sigma_pays_for_it_in_the_confidence():
    """With σ's stated, the covariance marginalises the camera, and the confidence is the
    margin's times the chance that covariance gives the truth within 25 m (the bench's
    "right"): a polish that may trade a tilt for a shift is no surer than that. A camera
    trusted as told, and a tracked fix (the track judges it with the odometry), pay nothing."""
    from dataclasses import replace

    told = default_camera()
    img, (x, y, h) = _view(told, 2)

    def both(matcher, **run):
        free = replace(matcher, calibration=replace(matcher.calibration, confident_within_m=None))
        return matcher.run(img, rng=0, **run)[0], free.run(img, rng=0, **run)[0]

    m = Locator("aerial", camera=told.with_(**typical_sigmas(told)), map="demo").matcher
    assert m.calibration.confident_within_m == 25.0
    r, r0 = both(m, heading_deg=h + 3.0)
    assert (r.x, r.y, r.heading_deg) == (r0.x, r0.y, r0.heading_deg)
    np.testing.assert_array_equal(r.covariance, r0.covariance)
    lam = float(np.linalg.eigvalsh(np.asarray(r.covariance)[:2, :2]).max())
    assert r.confidence == pytest.approx(r0.confidence * (1.0 - math.exp(-25.0 ** 2 / (2.0 * lam))), rel=1e-9)
    assert r.confidence < r0.confidence and math.hypot(r.x - x, r.y - y) < 25.0
    e, e0 = both(Locator("aerial", camera=told, map="demo").matcher, heading_deg=h + 3.0)
    assert e.confidence == e0.confidence
    t, t0 = both(m.for_tracking(heading_gate_deg=12.0), heading_deg=h + 1.0,
                 box=np.array([[x - 30, x + 30], [y - 30, y + 30]]))
    assert t.confidence == t0.confidence and math.hypot(t.x - x, t.y - y) < 25.0


def test_a_camera_known_to_its_sigma_keeps_its_tilt_on_a_map_seven_years_older():
    """A 2009 NAIP view located on the 2016 map by its true camera, told with the typical σ
    (the cross-epoch bench's ``--camera-error 0 0 0``, seed 0, view 30). The fit is flat where a
    tilt trades for a shift: with priors weighing 3 times their σ the polish went 46.6 m off
    (4.4° of tilt); at ``prior_gain`` 10 it stays within 25 m and 2 σ of the told tilt."""
    from mapmatch_aerial.bench.crossepoch import _matcher, _search_opts
    from mapmatch_aerial.tuning import POLISH

    ortho, f = _naip_view("20090818", 30, tilt_deg=(60.0, 90.0), error=(0.0, 0.0, 0.0))
    assert POLISH["prior_gain"] == 10.0
    r = _matcher(ortho, f["camera"], "pso", _search_opts({})).locate(f["image"], heading_deg=f["prior_deg"], rng=30)
    assert math.hypot(r.x - f["x"], r.y - f["y"]) < 25.0
    assert abs(r.extra["tilt_deg"] - f["true_camera"].tilt_deg) < 2 * 1.5


def test_a_searched_altitude_refines_more_coarse_peaks():
    """A nadir 2015 NAIP view on the 2016 map, its camera told 9 % low and its roll not told
    (the cross-epoch bench's ``--camera-error 0.15 3 3 --tilt-deg 90 90``, seed 0, view 2):
    with the altitude searched, peaks of several scales compete, and the truth's ranked below
    two others (a box around the truth scores 0.50, the global answer with 2 peaks 0.25, 2.3 km
    off). The default refines 6 when the altitude is searched, 2 when it is trusted."""
    from mapmatch_aerial.bench.crossepoch import _matcher, _search_opts
    from mapmatch_aerial.tuning import CANDIDATES

    ortho, f = _naip_view("20150926", 2, tilt_deg=(90.0, 90.0), error=(0.15, 3.0, 3.0))
    m = _matcher(ortho, f["camera"], "pso", _search_opts({}))
    assert m.scale_range > 0 and m.settings.candidates == CANDIDATES["searched"] > CANDIDATES["trusted"]
    r = m.locate(f["image"], heading_deg=f["prior_deg"], rng=2)
    assert math.hypot(r.x - f["x"], r.y - f["y"]) < 25.0
    two = _matcher(ortho, f["camera"], "pso", _search_opts({"candidates": 2}))
    far = two.locate(f["image"], heading_deg=f["prior_deg"], rng=2)
    assert math.hypot(far.x - f["x"], far.y - f["y"]) > 1000.0 and far.score < r.score
    exact = _matcher(ortho, f["camera"].with_(height_sigma_m=None, tilt_sigma_deg=None, roll_sigma_deg=None), "pso",
                     _search_opts({}))
    assert exact.scale_range == 0 and exact.settings.candidates == CANDIDATES["trusted"]


def _naip_view(epoch: str, index: int, *, tilt_deg: tuple[float, float], error: tuple[float, float, float]):
    """The 2016 NAIP map and view ``index`` of ``epoch``'s views as the cross-epoch bench draws
    them at seed 0 (600–1500 m high, ``tilt_deg`` and the camera ``error`` ranges); skips without
    the shared data."""
    from mapmatch.testing import shared_data
    from mapmatch_aerial.bench.crossepoch import _map_opts, _tag, _views, make_frames

    naip = shared_data(__file__) / "naip"
    views = str(naip / f"m_4709963_se_14_1_{epoch}.tif")
    if not Path(views).exists():
        pytest.skip(f"shared data not found: {naip} (set MAPMATCH_DATA to the folder holding naip/)")
    ortho = make_ortho(str(naip / "m_4709963_se_14_1_20160816.tif"), **_map_opts({}))
    frames = make_frames(_views(views), index + 1, rng=[0, _tag(views)], also_on=ortho.raster,
                         cameras={"tilt_deg": tilt_deg, "altitude_m": (600.0, 1500.0), "error": error})
    return ortho, frames[index]
