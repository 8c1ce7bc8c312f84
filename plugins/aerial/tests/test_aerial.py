"""The aerial plugin: CRS handling, render-then-locate, bad inputs, CLI and bench."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mapmatch.testing import shared_data

from mapmatch import Locator
from mapmatch.geometry import Camera
from mapmatch.cli import main as cli
from mapmatch.errors import CameraError, MapError, NoFeaturesError, PluginError
from mapmatch.geometry import angle_diff_deg

rasterio = pytest.importorskip("rasterio")

from mapmatch_aerial.features import EdgeExtractor, orientation_weights  # noqa: E402
from mapmatch_aerial.georef import local_metric_crs, read_geotiff  # noqa: E402
from mapmatch_aerial.plugin import default_camera, make_ortho, sample  # noqa: E402
from mapmatch_aerial.sim import render_view, sample_pose  # noqa: E402


def data_dir() -> Path:
    """``../shared/data`` beside the repository, or ``$MAPMATCH_DATA``."""
    return shared_data(__file__)


def need(rel: str) -> Path:
    p = data_dir() / rel
    if not p.exists():
        pytest.skip(f"shared data not found: {p} (set MAPMATCH_DATA to the folder holding naip/ and rasterio/)")
    return p


RGB = "rasterio/RGB.byte.tif"
NAIP_2015 = "naip/m_4709963_se_14_1_20150926.tif"
NAIP_2016 = "naip/m_4709963_se_14_1_20160816.tif"


# ------------------------------------------------------------------ CRS
def test_projected_map_round_trips_through_lat_lon():
    r = read_geotiff(need(RGB))
    assert r.crs.to_epsg() == 32618
    assert r.cell_m == pytest.approx(300.04, abs=0.01)
    (x0, x1), (y0, y1) = r.bounds
    assert (x0, y1) == pytest.approx((101985.0, 2826915.0), abs=1e-6)
    xs, ys = np.array([x0 + 1000, (x0 + x1) / 2, x1 - 5]), np.array([y0 + 7, (y0 + y1) / 2, y1 - 1000])
    lon, lat = r.lonlat.to_lonlat(xs, ys)
    assert np.all((lon > -80) & (lon < -76)) and np.all((lat > 23) & (lat < 26))  # Bahamas / Cuba, UTM 18N
    bx, by = r.lonlat.from_lonlat(lon, lat)
    assert np.max(np.hypot(bx - xs, by - ys)) < 1e-6


def test_naip_lat_lon_matches_pyproj_directly():
    from pyproj import Transformer

    r = read_geotiff(need(NAIP_2016), cell_m=20.0)
    assert r.crs.to_epsg() == 26914
    lon, lat = r.lonlat.to_lonlat(488000.0, 5207000.0)
    lon2, lat2 = Transformer.from_crs(26914, 4326, always_xy=True).transform(488000.0, 5207000.0)
    assert (lon, lat) == pytest.approx((lon2, lat2), abs=1e-12)
    assert 46.9 < lat < 47.1 and -99.2 < lon < -99.1


def test_epsg4326_map_is_handled_in_a_local_metric_frame(tmp_path):
    from rasterio.warp import calculate_default_transform, reproject

    src = need(RGB)
    dst = tmp_path / "rgb_4326.tif"
    with rasterio.open(src) as ds:
        t, w, h = calculate_default_transform(ds.crs, "EPSG:4326", ds.width, ds.height, *ds.bounds)
        prof = ds.profile | {"crs": "EPSG:4326", "transform": t, "width": w, "height": h}
        with rasterio.open(dst, "w", **prof) as out:
            for b in range(1, ds.count + 1):
                reproject(rasterio.band(ds, b), rasterio.band(out, b))
    geo = read_geotiff(dst)
    utm = read_geotiff(src)
    assert geo.crs.to_epsg() == 32618 and "resampled into EPSG:32618" in geo.meta["frame"]
    assert 250 < geo.cell_m < 350  # metres, not 0.0027 degrees
    # the same ground lands on the same metric coordinates: sample both at interior points
    gen = np.random.default_rng(0)
    (x0, x1), (y0, y1) = utm.bounds
    pts = np.column_stack([gen.uniform(x0, x1, 400), gen.uniform(y0, y1, 400)])
    vals = []
    for r in (utm, geo):
        c, w = r.world_to_pixel(pts[:, 0], pts[:, 1])
        ci, ri = np.rint(c).astype(int), np.rint(w).astype(int)
        inside = (ci >= 0) & (ci < r.shape[1]) & (ri >= 0) & (ri < r.shape[0])
        v = np.full(len(pts), -1.0)
        v[inside] = np.where(r.valid[ri[inside], ci[inside]], r.data[ri[inside], ci[inside], 0], -1)
        vals.append(v)
    both = (vals[0] > 0) & (vals[1] > 0)
    assert both.sum() > 100
    assert np.corrcoef(vals[0][both], vals[1][both])[0, 1] > 0.8
    assert local_metric_crs(-99.2, 47.0).to_epsg() == 32614
    assert local_metric_crs(151.2, -33.9).to_epsg() == 32756


# ------------------------------------------------------------------ features
def test_direction_is_polarity_invariant_and_flipped_to_y_up():
    img = np.full((60, 80, 3), 50.0, np.float32)
    img[:, 40:] = 200.0  # a north-south edge: gradient along x
    dark, bright = EdgeExtractor().extract(img), EdgeExtractor().extract(255.0 - img)
    assert dark.mask.sum() > 40 and np.array_equal(dark.mask, bright.mask)
    th = dark.theta[dark.mask]
    assert np.all(np.minimum(th, math.pi - th) < 0.05)
    img2 = np.full((60, 80, 3), 50.0, np.float32)
    img2[:20, :] = 200.0  # an east-west edge; its gradient is along y in either raster orientation
    w = orientation_weights(EdgeExtractor().extract(img2), beta=1.0)
    on = w.w > 0.99
    assert np.allclose(w.w1[on], -0.5, atol=0.02)  # cos(2·90°)·w/2: direction survives the row flip


# ------------------------------------------------------------------ locate
def test_demo_sample_is_located_with_lat_lon():
    s = sample(rng=0)
    loc = Locator("aerial", camera=s.camera, **s.options)
    r = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert math.hypot(r.x - s.x, r.y - s.y) < 25.0
    assert abs(angle_diff_deg(r.heading_deg, s.heading_deg)) < 2.0
    assert -1.0 <= r.score <= 1.0 and r.evaluations > 0
    lon, lat = loc.matcher.ortho.raster.lonlat.to_lonlat(s.x, s.y)
    assert math.hypot((r.lon - lon) * 111e3 * math.cos(math.radians(lat)), (r.lat - lat) * 111e3) < 25.0
    # clockwise from true north: the geodesic azimuth of a step along the heading
    from pyproj import Geod

    h = math.radians(r.heading_deg)
    lon1, lat1 = loc.matcher.ortho.raster.lonlat.to_lonlat(r.x + 100 * math.cos(h), r.y + 100 * math.sin(h))
    assert r.aviation_heading_deg == pytest.approx(Geod(ellps="WGS84").inv(r.lon, r.lat, lon1, lat1)[0] % 360,
                                                   abs=1e-3)
    r2 = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert (r2.x, r2.y, r2.heading_deg) == (r.x, r.y, r.heading_deg)  # same seed, same answer


def test_exhaustive_optimiser_and_prior_window_on_the_demo():
    s = sample(rng=1)
    exh = Locator("aerial", camera=s.camera, optimiser="exhaustive", **s.options)
    r = exh.locate(s.image, heading_deg=s.prior_heading_deg)
    assert math.hypot(r.x - s.x, r.y - s.y) < 25.0 and r.optimiser == "exhaustive"
    win = Locator("aerial", camera=s.camera, prior_x=s.x + 200, prior_y=s.y - 100, prior_radius_m=500,
                  **s.options)
    r = win.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert math.hypot(r.x - s.x, r.y - s.y) < 25.0
    assert r.evaluations < exh.locate(s.image, heading_deg=s.prior_heading_deg).evaluations / 3


def test_render_then_locate_across_naip_epochs():
    ortho = make_ortho(need(NAIP_2016))
    views = read_geotiff(need(NAIP_2015))
    gen = np.random.default_rng(5)
    errs = []
    for alt, tilt in [(700.0, 88.0), (1200.0, 65.0), (1400.0, 80.0)]:
        cam = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, alt, tilt)
        x, y, h = sample_pose(views, cam, rng=gen)
        img = render_view(views, cam, x=x, y=y, heading_deg=h, interpolation="cubic")
        loc = Locator("aerial", camera=cam, map=str(need(NAIP_2016)))
        loc.matcher.ortho = ortho  # noqa: the same map, read once for speed
        r = loc.locate(img, heading_deg=h + 6.0, rng=0)
        errs.append((math.hypot(r.x - x, r.y - y), abs(angle_diff_deg(r.heading_deg, h))))
    assert all(e <= 25.0 and he <= 5.0 for e, he in errs), errs
    assert np.mean([e for e, _ in errs]) < 10.0


def test_scale_search_recovers_an_altitude_error():
    s = sample(rng=2)
    wrong = s.camera.with_(height_m=s.camera.height_m * 0.9)
    loc = Locator("aerial", camera=wrong, scale_range=0.2, **s.options)
    r = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert math.hypot(r.x - s.x, r.y - s.y) < 40.0
    assert r.altitude_m == pytest.approx(s.camera.height_m, rel=0.05)


# ------------------------------------------------------------------ bad input
def test_prior_window_keeps_the_work_flat_on_a_larger_map():
    from mapmatch_aerial.bench import mosaic
    from mapmatch_aerial.mapsource import OrthoMap
    from mapmatch_aerial.plugin import build_matcher
    from mapmatch.search import ParticleSwarm

    s = sample(rng=3)
    base = make_ortho("demo")
    evals = []
    for nx, ny in [(1, 1), (3, 2)]:
        ortho = base if nx == 1 else OrthoMap(mosaic(base.raster, nx, ny), base.extractor, base.weights)
        m = build_matcher(s.camera, make_optimiser=ParticleSwarm, ortho=ortho, prior_x=s.x + 150, prior_y=s.y,
                          prior_radius_m=600)
        r = m.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
        assert math.hypot(r.x - s.x, r.y - s.y) < 25.0
        evals.append(r.evaluations)
    # the same window costs the same on a 6× larger map (the camera polish stops when it
    # converges: the map around the window's rim may cost it an iteration more or less)
    assert abs(evals[1] - evals[0]) <= 0.01 * evals[0]


def _write_tif(path: Path, *, crs, transform) -> Path:
    data = (np.random.default_rng(0).random((3, 64, 64)) * 255).astype(np.uint8)
    kw = {"driver": "GTiff", "width": 64, "height": 64, "count": 3, "dtype": "uint8"}
    if crs is not None:
        kw["crs"] = crs
    if transform is not None:
        kw["transform"] = transform
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with rasterio.open(path, "w", **kw) as ds:
            ds.write(data)
    return path


def test_map_without_crs_or_geotransform_is_a_clear_error(tmp_path):
    from rasterio.transform import Affine

    gt = Affine(5.0, 0.0, 500000.0, 0.0, -5.0, 5200000.0)
    no_crs = _write_tif(tmp_path / "nocrs.tif", crs=None, transform=gt)
    with pytest.raises(MapError, match="no CRS"):
        read_geotiff(no_crs)
    no_gt = _write_tif(tmp_path / "nogt.tif", crs="EPSG:26914", transform=None)
    with pytest.raises(MapError, match="no geotransform"):
        read_geotiff(no_gt)
    with pytest.raises(MapError, match="not found"):
        read_geotiff(tmp_path / "missing.tif")
    ok = _write_tif(tmp_path / "ok.tif", crs="EPSG:26914", transform=gt)
    with pytest.raises(MapError, match="band"):
        read_geotiff(ok, bands=[4])


def test_cli_reports_bad_maps_in_one_line(tmp_path, capsys):
    no_crs = _write_tif(tmp_path / "nocrs.tif", crs=None, transform=None)
    assert cli(["locate", "--plugin", "aerial", "--map", str(no_crs)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no CRS" in err


def test_view_leaving_the_map_is_an_error(tmp_path, capsys):
    from mapmatch_aerial.sim import demo_map

    m = demo_map()
    (x0, _), (y0, _) = m.bounds
    with pytest.raises(MapError, match="leaves the map"):
        render_view(m, default_camera(), x=x0 + 10, y=y0 + 10, heading_deg=-135.0)
    huge = default_camera().with_(height_m=20000.0)  # the map would be 3 % of its view
    with pytest.raises(MapError, match=r"cover at most 2\.9 % of the camera's view"):
        Locator("aerial", camera=huge)
    out = tmp_path / "v.png"
    assert cli(["render", "--plugin", "aerial", "--x", str(x0), "--y", str(y0), "--heading-deg", "0",
                "-o", str(out)]) == 2
    assert "leaves the map" in capsys.readouterr().err


def test_image_without_edges_is_an_error():
    loc = Locator("aerial")
    grey = np.full((480, 640, 3), 128, np.uint8)
    with pytest.raises(NoFeaturesError, match="no usable edges"):
        loc.locate(grey, heading_deg=0.0)


def test_camera_above_the_horizon_is_an_error():
    cam = dict(default_camera().to_dict(), tilt_deg=-40.0)
    with pytest.raises(CameraError, match="horizon|ground"):
        Locator("aerial", camera=cam)


def test_bad_options_are_errors():
    with pytest.raises(PluginError, match="prior"):
        Locator("aerial", prior_x=481000.0, prior_y=5207000.0)
    with pytest.raises(MapError, match="outside the map"):
        Locator("aerial", prior_x=0.0, prior_y=0.0, prior_radius_m=100.0)
    with pytest.raises(PluginError, match="no option"):
        Locator("aerial", altitude=3)
    with pytest.raises(PluginError, match="scale_range"):
        Locator("aerial", scale_range=2.0)


# ------------------------------------------------------------------ CLI, bench
def test_cli_demo_prints_truth_and_geojson(capsys):
    assert cli(["locate", "--plugin", "aerial"]) == 0
    out = capsys.readouterr().out
    assert "truth:" in out and "lat =" in out
    assert cli(["locate", "--plugin", "aerial", "--geojson", "--seed", "1"]) == 0
    feat = json.loads(capsys.readouterr().out)
    assert feat["type"] == "Feature" and feat["geometry"]["type"] == "GeometryCollection"
    point, foot, ellipse = feat["geometry"]["geometries"]
    lon, lat = point["coordinates"]
    assert -100 < lon < -99 and 46 < lat < 48
    assert feat["properties"]["position_error_m"] < 25.0


def test_cli_render_writes_a_view(tmp_path):
    s = sample(rng=0)
    out = tmp_path / "view.png"
    assert cli(["render", "--plugin", "aerial", "--x", str(s.x), "--y", str(s.y), "--heading-deg", "30",
                "-o", str(out)]) == 0
    import cv2

    img = cv2.imread(str(out))
    assert img.shape == (480, 640, 3) and img.std() > 5


def test_bench_writes_reports(tmp_path, capsys):
    # no --map: the demo map, views from its next season (works without ../shared)
    assert cli(["bench", "--plugin", "aerial", "--frames", "3", "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "report.json").read_text())
    pair = rep["pairs"][0]
    assert pair["frames"] == 3 and pair["success"] >= 2 / 3
    assert pair["cpu_ms_median"] > 0 and all("error_m" in r for r in pair["rows"])
    assert "| map \\ views |" in (tmp_path / "report.md").read_text()


def test_tracker_follows_a_flight_over_the_demo_map():
    """The Tracker works on the aerial plugin too (its matcher searches a box; it has no
    polish or tracking look, so the tracker falls back to the small swarm)."""
    from mapmatch.tracking import Tracker
    from mapmatch_aerial.plugin import render

    s = sample(rng=0)
    loc = Locator("aerial", camera=s.camera, **s.options)
    tr = Tracker(loc, rng=0, box_m=60.0, jump_m=80.0, prior_sigma_m=20.0, symmetries=())
    assert not tr._can_polish  # the aerial matcher has no Matcher.polish
    step = 30.0  # metres per frame along the heading
    h = math.radians(s.heading_deg)
    out = []
    for i in range(4):
        x, y = s.x + i * step * math.cos(h), s.y + i * step * math.sin(h)
        img = render(s.camera, x=x, y=y, heading_deg=s.heading_deg, season=1)
        r = tr.step(img, heading_deg=s.prior_heading_deg, odometry=None if i == 0 else (step, 0.0, 0.0))
        out.append((r, x, y))
    assert [r.mode for r, _, _ in out] == ["global", "track", "track", "track"]
    assert all(math.hypot(r.x - x, r.y - y) < 25.0 for r, x, y in out), [(r.x - x, r.y - y) for r, x, y in out]
    assert max(r.evaluations for r, _, _ in out[1:]) * 4 < out[0][0].evaluations
