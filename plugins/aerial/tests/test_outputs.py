"""What an aerial answer gives: GeoJSON with footprint and uncertainty, render at lat/lon,
terrain from a DEM, and nadir cameras (tilt 90° and just under), single frame and tracked."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.cli import main as cli
from mapmatch.errors import MapError
from mapmatch.geometry import angle_diff_deg
from mapmatch.testing import shared_data
from mapmatch.tracking import Tracker

pytest.importorskip("rasterio")

from mapmatch_aerial.plugin import default_camera, render, sample  # noqa: E402
from mapmatch_aerial.sim import demo_map, render_view, sample_pose  # noqa: E402

BRIGHTON = "brighton_dji2016"


def _inside(ring: list[list[float]], p: list[float]) -> bool:
    """Even-odd rule: is point ``p`` inside the closed ``ring``?"""
    x, y, inside = p[0], p[1], False
    for (x0, y0), (x1, y1) in zip(ring[:-1], ring[1:]):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _area(ring: list[list[float]]) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring[:-1], ring[1:]))


def test_geojson_is_a_feature_with_position_footprint_and_one_sigma_ellipse():
    s = sample(rng=0)
    loc = Locator("aerial", camera=s.camera, **s.options)
    r = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    feat = json.loads(json.dumps(loc.geojson(r)))  # plain JSON all through
    assert feat["type"] == "Feature" and feat["geometry"]["type"] == "GeometryCollection"
    point, foot, ellipse = feat["geometry"]["geometries"]
    assert [g["type"] for g in (point, foot, ellipse)] == ["Point", "Polygon", "Polygon"]
    assert point["coordinates"] == pytest.approx([r.lon, r.lat], abs=1e-7)
    for poly in (foot, ellipse):
        ring = poly["coordinates"][0]
        assert ring[0] == ring[-1] and len(ring) >= 4 and _area(ring) > 0  # closed, counter-clockwise (RFC 7946)
        assert all(-180 <= lon <= 180 and -90 <= lat <= 90 for lon, lat in ring)
    # 75° down with a 51° field of view: it sees its ground point and far more ahead than behind
    assert _inside(foot["coordinates"][0], point["coordinates"])
    assert _inside(ellipse["coordinates"][0], point["coordinates"])
    fx, fy = loc.matcher.ortho.raster.frame.from_lonlat(*np.array(foot["coordinates"][0]).T)
    h = math.radians(r.heading_deg)
    along = (np.asarray(fx) - r.x) * math.cos(h) + (np.asarray(fy) - r.y) * math.sin(h)
    assert along.max() > 3 * -along.min() > 0
    p = feat["properties"]
    assert p["geometries"] == ["camera ground point", "image footprint", "1-sigma position ellipse"]
    # the camera as the matcher estimated it with the pose (it starts from the told one)
    assert p["height_above_ground_m"] == pytest.approx(r.altitude_m, abs=1e-3)
    assert p["height_above_ground_m"] == pytest.approx(s.camera.height_m, rel=0.03)
    assert p["tilt_deg"] == pytest.approx(r.extra["tilt_deg"], abs=1e-3) and p["tilt_deg"] == pytest.approx(75.0, abs=1.5)
    assert np.asarray(p["covariance"]).shape == (3, 3) and len(p["sigma_m"]) == 2
    assert p["crs"] == p["map_crs"] == "EPSG:26914"


def test_render_at_lat_lon_is_the_render_at_its_map_point(tmp_path):
    s = sample(rng=0)
    lon, lat = demo_map().frame.to_lonlat(s.x, s.y)
    a, b = tmp_path / "xy.png", tmp_path / "ll.png"
    assert cli(["render", "--plugin", "aerial", "--x", str(s.x), "--y", str(s.y), "--heading-deg", "30",
                "-o", str(a)]) == 0
    assert cli(["render", "--plugin", "aerial", "--lat", repr(lat), "--lon", repr(lon), "--heading-deg", "30",
                "-o", str(b)]) == 0
    import cv2

    assert np.abs(cv2.imread(str(a)).astype(int) - cv2.imread(str(b))).max() <= 1
    assert cli(["render", "--plugin", "aerial", "--lat", "47.0", "--heading-deg", "0", "-o", str(b)]) == 2
    assert cli(["render", "--plugin", "soccer_field", "--lat", "47", "--lon", "-99", "--heading-deg", "0",
                "-o", str(b)]) == 2


# ------------------------------------------------------------------ terrain
def test_a_dem_turns_the_altitude_above_the_datum_into_height_above_ground():
    root = shared_data(__file__) / BRIGHTON
    if not root.exists():
        pytest.skip(f"shared data not found: {root}")
    from mapmatch.geometry import Camera
    from mapmatch_aerial.georef import read_geotiff

    case = next(c for c in json.loads((root / "cases.json").read_text()) if c["id"] == "brighton_DJI_0030")
    cam = Camera.from_dict({**case["camera"], **case["alt_nadir_roll0"]["camera_overrides"]})
    t = case["alt_nadir_roll0"]["truth"]
    ortho = read_geotiff(root / "maps/brighton_ortho_5cm.tif", cell_m=0.1)
    img = render_view(ortho, cam, x=t["x"], y=t["y"], heading_deg=t["heading_deg"], outside="black")
    opts = {"map": str(root / "maps/brighton_ortho_5cm.tif"), "dem": str(root / "maps/brighton_dsm_20cm.tif"),
            "cell_m": 0.1}
    told = cam.with_(height_m=50.0)  # what camera.json says is overridden by altitude − DEM
    loc = Locator("aerial", camera=told, altitude_m=case["camera_z_m"], **opts)
    r = loc.locate(img, heading_deg=t["heading_deg"] + 4.0, rng=0)
    assert math.hypot(r.x - t["x"], r.y - t["y"]) < 0.5
    assert abs(angle_diff_deg(r.heading_deg, t["heading_deg"])) < 1.0
    assert r.ground_elevation_m == pytest.approx(case["ground_z_m"], abs=0.5)
    assert r.height_above_ground_m == pytest.approx(case["camera"]["height_m"], abs=0.5)
    assert r.altitude_asl_m == pytest.approx(case["camera_z_m"], abs=1e-6)
    assert loc.geojson(r)["properties"]["altitude_m"] == pytest.approx(case["camera_z_m"], abs=1e-3)
    # a gimbal's reading is taken (and passed to the matcher of the DEM's height)
    read = loc.locate(img, heading_deg=t["heading_deg"] + 4.0, rng=0, attitude_deg=cam.attitude_deg,
                      attitude_sigma_deg=0.3)
    assert math.hypot(read.x - t["x"], read.y - t["y"]) < 0.5
    assert read.altitude_asl_m == r.altitude_asl_m
    with pytest.raises(MapError, match="not above the ground"):
        Locator("aerial", camera=cam, altitude_m=100.0, **opts)


# ------------------------------------------------------------------ nadir
@pytest.mark.parametrize("tilt", [90.0, 89.4])
def test_nadir_cameras_are_located_and_tracked(tilt):
    cam = default_camera().with_(tilt_deg=tilt, height_m=900.0)
    views = demo_map(season=1)
    gen = np.random.default_rng(11)
    loc = Locator("aerial", camera=cam)
    for _ in range(2):
        x, y, h = sample_pose(views, cam, rng=gen)
        r = loc.locate(render_view(views, cam, x=x, y=y, heading_deg=h), heading_deg=h + 5.0, rng=0)
        assert math.hypot(r.x - x, r.y - y) < 25.0 and abs(angle_diff_deg(r.heading_deg, h)) < 2.0
    tr = Tracker(loc, rng=0, box_m=60.0, jump_m=80.0, prior_sigma_m=20.0, symmetries=())
    step = 40.0
    for i in range(4):
        xi, yi = x + i * step * math.cos(math.radians(h)), y + i * step * math.sin(math.radians(h))
        img = render(cam, x=xi, y=yi, heading_deg=h, season=1)
        t = tr.step(img, heading_deg=h + 3.0, odometry=None if i == 0 else (step, 0.0, 0.0))
        assert math.hypot(t.x - xi, t.y - yi) < 25.0, (i, t.mode)
