"""Real photos on real orthophotos: the local-feature fine stage, partial overlap both ways,
priors from a photo's EXIF/XMP, and the case bench (issue 28).

The Brighton tests use ``../shared/data/brighton_dji2016`` (real DJI photos, truth from a
joint PnP refinement against the survey's point cloud); the overlap tests render views of a
NAIP orthophoto and locate them on a cropped or holed copy (truth: the render's pose). Both
skip with a reason when the shared data are absent.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.cache import MapCache
from mapmatch.cli import main as cli
from mapmatch.errors import CameraError, ImageError, MapmatchError
from mapmatch.geometry import Camera, angle_diff_deg
from mapmatch.testing import shared_data

pytest.importorskip("rasterio")

from mapmatch_aerial.bench.cases import case_camera, load_cases, run_cases, summarise_cases  # noqa: E402
from mapmatch_aerial.exif import DroneMetadata, photo_prior, read_metadata  # noqa: E402
from mapmatch_aerial.fine import yaw_alignment  # noqa: E402
from mapmatch_aerial.georef import MapFile, read_geotiff  # noqa: E402
from mapmatch_aerial.sim import render_view  # noqa: E402

BRIGHTON = "brighton_dji2016"
NAIP_2016 = "naip/m_4709963_se_14_1_20160816.tif"
NAIP_2015 = "naip/m_4709963_se_14_1_20150926.tif"


def need(rel: str) -> Path:
    p = shared_data(__file__) / rel
    if not p.exists():
        pytest.skip(f"shared data not found: {p} (set MAPMATCH_DATA to the folder holding {rel.split('/')[0]}/)")
    return p


@pytest.fixture(scope="module")
def brighton():
    root = need(BRIGHTON)
    cases, _ = load_cases(root / "cases.json")
    return root, {c["id"]: c for c in cases}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return MapCache(tmp_path_factory.mktemp("cache"))


def _dji_jpeg(path: Path, src: Path, pe: dict) -> None:
    """A copy of ``src`` carrying what the drone recorded (``prior_exif``) as a DJI writes it:
    EXIF GPS (degrees, minutes, seconds) and the ``drone-dji`` XMP attributes."""
    from PIL import Image
    from PIL.TiffImagePlugin import IFDRational

    def dms(v: float) -> tuple:
        v = abs(v)
        d, m = int(v), int((v - int(v)) * 60)
        return IFDRational(d), IFDRational(m), IFDRational(round((v - d - m / 60) * 3600 * 10000), 10000)

    ex = Image.Exif()
    ex[0x010F], ex[0x0110] = "DJI", "FC300S"
    gps = ex.get_ifd(0x8825)
    gps[1], gps[2] = ("N" if pe["lat"] >= 0 else "S"), dms(pe["lat"])
    gps[3], gps[4] = ("E" if pe["lon"] >= 0 else "W"), dms(pe["lon"])
    gps[5], gps[6] = 0, IFDRational(round(pe["gps_alt"] * 1000), 1000)
    y, p, r = pe["gimbal_yaw_pitch_roll"]
    fy, fp, fr = pe["flight_yaw_pitch_roll"]
    xmp = ('<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">'
           '<rdf:Description rdf:about="DJI Meta Data" xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/" '
           f'drone-dji:AbsoluteAltitude="{pe["gps_alt"]:+.2f}" drone-dji:RelativeAltitude="{pe["relative_alt"]:+.2f}" '
           f'drone-dji:GimbalRollDegree="{r:+.2f}" drone-dji:GimbalYawDegree="{y:+.2f}" '
           f'drone-dji:GimbalPitchDegree="{p:+.2f}" drone-dji:FlightRollDegree="{fr:+.2f}" '
           f'drone-dji:FlightYawDegree="{fy:+.2f}" drone-dji:FlightPitchDegree="{fp:+.2f}"/>'
           '</rdf:RDF></x:xmpmeta>')
    with Image.open(src) as im:
        im.save(path, quality=95, exif=ex, xmp=xmp.encode())


# ------------------------------------------------------------------ real photos, true camera
@pytest.mark.parametrize("cid", ["brighton_DJI_0018", "brighton_DJI_0025", "brighton_DJI_0031"])
def test_real_photos_are_located_within_a_metre_with_the_true_camera_and_a_compass(brighton, cache, cid):
    # 0018: the map covers 19 % of it (the forest is not in the survey's cloud); 0025: a tilt past
    # nadir (the turned camera); 0031: the map covers 68 %
    root, cases = brighton
    c = cases[cid]
    cam = case_camera(c["camera"])
    loc = Locator("aerial", camera=cam, map=str(root / c["map"]), cache=cache)
    from mapmatch.imageio import read_image

    t = c["truth"]
    r = loc.locate(read_image(str(root / c["image"])), heading_deg=t["heading_deg"] - 5.0, rng=0)
    assert math.hypot(r.x - t["x"], r.y - t["y"]) < 1.0
    assert abs(angle_diff_deg(r.heading_deg, t["heading_deg"])) < 2.0
    assert r.confident and r.heading_source == "features" and r.extra["fine_stage"] == "used"
    f = r.extra["fine"]
    assert f["used"] and f["inliers"] >= 25 and 0 < f["inlier_ratio"] <= 1 and f["rms_px"] < 10
    # the share of the view on map data, against the set's own measure of it
    assert r.extra["overlap"] == pytest.approx(c["image_frac_covered_by_map"], abs=0.08)


def test_the_case_bench_scores_real_photos(brighton, capsys, tmp_path):
    root, cases = brighton
    ids = ["brighton_DJI_0019", "brighton_DJI_0027"]
    assert cli(["bench", "--plugin", "aerial", "--cases", str(root / "cases.json"), "--only", *ids,
                "--out", str(tmp_path / "out")]) == 0
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    s = rep["summary"]
    assert s["cases"] == 2 and s["within_1m_2deg"] == 2 and s["confident_wrong"] == 0
    for row in rep["rows"]:
        t = cases[row["id"]]["truth"]
        assert row["error_m"] < 1.0 and row["fine"]["used"]
        assert row["heading_error_deg"] < 2.0 and t["heading_deg"] is not None
    assert "within 1 m and 2°" in (tmp_path / "out" / "report.md").read_text()
    capsys.readouterr()


# ------------------------------------------------------------------ EXIF / XMP priors
def test_dji_metadata_is_read_from_the_photo_and_becomes_the_set_s_own_prior(brighton, tmp_path):
    root, cases = brighton
    c = cases["brighton_DJI_0026"]  # one of the six whose recorded yaw is half a turn off
    pe = c["prior_exif"]
    jpg = tmp_path / "DJI_0026.JPG"
    _dji_jpeg(jpg, root / c["image"], pe)
    m = read_metadata(jpg)
    assert (m.lat, m.lon) == pytest.approx((pe["lat"], pe["lon"]), abs=1e-7)
    assert m.gps_alt_m == pytest.approx(pe["gps_alt"], abs=1e-3)
    assert m.relative_alt_m == pytest.approx(pe["relative_alt"], abs=1e-6)
    assert (m.gimbal_yaw_deg, m.gimbal_pitch_deg, m.gimbal_roll_deg) == pytest.approx(tuple(pe["gimbal_yaw_pitch_roll"]))
    assert (m.make, m.model) == ("DJI", "FC300S")
    frame = MapFile.open(root / c["map"]).frame
    p = photo_prior(m, case_camera(c["camera"]), frame=frame)  # its height, tilt and roll: replaced
    # the set's own conversion: heading = 90 − (yaw + convergence), x/y in EPSG:32615
    assert p.heading_deg == pytest.approx(pe["truth"]["heading_deg"], abs=1e-3)
    x, y = frame.from_lonlat(p.options["prior_lon"], p.options["prior_lat"])
    assert (x, y) == pytest.approx((pe["truth"]["x"], pe["truth"]["y"]), abs=1e-3)
    assert p.camera.tilt_deg == pytest.approx(pe["camera"]["tilt_deg"]) and p.camera.roll_deg == 0.0
    assert p.camera.height_m == pytest.approx(pe["relative_alt"]) and p.options["heading_flip"] is True
    assert DroneMetadata.from_mapping(pe).gimbal_yaw_deg == m.gimbal_yaw_deg


@pytest.mark.parametrize("dem", [True, False])
def test_a_photo_located_from_its_own_exif_with_a_yaw_half_a_turn_off(brighton, tmp_path, capsys, dem):
    root, cases = brighton
    c = cases["brighton_DJI_0025"]
    jpg = tmp_path / "DJI_0025.JPG"
    _dji_jpeg(jpg, root / c["image"], c["prior_exif"])
    intrinsics = {k: c["camera"][k] for k in ("width", "height", "fx", "fy", "cx", "cy", "dist")}
    cam = tmp_path / "fc300s.json"
    cam.write_text(json.dumps({**intrinsics, "height_m": 50.0, "tilt_deg": 60.0}))  # height and tilt: the photo's
    args = ["locate", "--plugin", "aerial", "--map", str(root / c["map"]), "--image", str(jpg), "--camera", str(cam),
            "--prior-from-exif", "--json"]
    if dem:
        args += ["-O", f"dem={root / 'maps' / 'brighton_dsm_20cm.tif'}"]
    assert cli(args) == 0
    out = json.loads(capsys.readouterr().out)
    t = c["truth"]
    err = math.hypot(out["x"] - t["x"], out["y"] - t["y"])
    # the recorded camera (gimbal pitch −89.9, roll 0) turned to the answer vs the true rotation
    R = np.asarray(c["R_world_from_camera"])
    nominal = Camera.from_dict({**intrinsics, "height_m": 39.9, "tilt_deg": 89.9}).rotation(0.0)
    herr = abs(angle_diff_deg(out["heading_deg"], yaw_alignment(R, nominal)))
    assert herr < 2.0, herr
    # with the survey's DSM the camera's 1.8° lean is fitted; on flat ground it cannot be told
    # from a slope and moves the answer by about height × tan(lean) ≈ 1.2 m
    assert err < (1.0 if dem else 2.5), err
    assert out["confident"] and out["fine"]["used"]


def test_an_aircraft_photo_without_relative_altitude_takes_its_gps_altitude_with_a_dem():
    frame = MapFile.open(need(NAIP_2016)).frame
    lon, lat = frame.to_lonlat(488000.0, 5207000.0)
    m = DroneMetadata.from_mapping({"lat": float(lat), "lon": float(lon), "gps_alt": 5400.0,
                                    "flight_yaw_pitch_roll": [30.0, 0.0, 0.0]})
    cam = {"width": 640, "height": 480, "fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 239.5, "height_m": 4900.0,
           "tilt_deg": 90.0}
    flat = photo_prior(m, cam, frame=frame)
    assert "altitude_m" not in flat.options and flat.camera.height_m == 4900.0  # camera.json's height kept
    assert any("camera.json height_m is kept" in n for n in flat.notes)
    on_dem = photo_prior(m, cam, frame=frame, dem=True)
    assert on_dem.options["altitude_m"] == 5400.0  # above the DEM's datum
    # the airframe's yaw (a fixed camera), clockwise from true north → CCW from the grid's +x
    conv = frame.convergence_deg(488000.0, 5207000.0)
    assert on_dem.heading_deg == pytest.approx(90.0 - 30.0 + conv, abs=1e-6)
    assert on_dem.options["prior_radius_m"] == 15.0


def test_exif_priors_refuse_what_they_cannot_use(tmp_path, capsys):
    from PIL import Image

    bare = tmp_path / "bare.jpg"
    Image.fromarray(np.full((48, 64, 3), 90, np.uint8)).save(bare)
    assert read_metadata(bare).lat is None
    cam = tmp_path / "c.json"
    cam.write_text(json.dumps({"width": 64, "height": 48, "fx": 50.0, "fy": 50.0, "cx": 31.5, "cy": 23.5,
                               "height_m": 100.0, "tilt_deg": 90.0}))
    tif = need(NAIP_2016)
    assert cli(["locate", "--plugin", "aerial", "--map", str(tif), "--image", str(bare), "--camera", str(cam),
                "--prior-from-exif"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "records no GPS position" in err
    assert cli(["locate", "--plugin", "aerial", "--map", str(tif), "--prior-from-exif"]) == 2
    assert "give it with --image" in capsys.readouterr().err
    with pytest.raises(ImageError, match="not found"):
        read_metadata(tmp_path / "missing.jpg")
    with pytest.raises(MapmatchError, match="finite number"):
        DroneMetadata.from_mapping({"lat": float("nan")})


def test_a_camera_past_nadir_is_refused_naming_the_equivalent():
    d = {"width": 1000, "height": 562, "fx": 584.0, "fy": 584.0, "cx": 499.5, "cy": 280.5, "height_m": 37.0,
         "tilt_deg": 91.33, "roll_deg": 27.9}
    with pytest.raises(CameraError, match=r"tilt_deg 88\.67, roll_deg -152\.1 with every heading turned by 180°"):
        Camera.from_dict(d)
    turned = case_camera(d)  # what the case bench (and Camera.with_attitude) make of it
    assert turned.turned and turned.attitude_deg == pytest.approx((91.33, 27.9))


# ------------------------------------------------------------------ partial overlap
@pytest.fixture(scope="module")
def naip():
    return read_geotiff(need(NAIP_2016))


def _crop(r, bounds):
    """The raster cut to ``bounds`` (whole cells), the rest of the map unknown to the matcher."""
    from dataclasses import replace

    c0 = int((bounds[0, 0] - r.left) / r.cell_m)
    c1 = int((bounds[0, 1] - r.left) / r.cell_m)
    r0 = int((r.top - bounds[1, 1]) / r.cell_m)
    r1 = int((r.top - bounds[1, 0]) / r.cell_m)
    return replace(r, data=r.data[r0:r1, c0:c1].copy(), valid=r.valid[r0:r1, c0:c1].copy(),
                   left=r.left + c0 * r.cell_m, top=r.top - r0 * r.cell_m, meta=dict(r.meta))


def _share_on(raster, cam, x, y, h) -> float:
    """Independent overlap: the share of the pixels whose ground point lies on the raster."""
    from mapmatch_aerial.footprint import ground_points

    xy, hit = ground_points(cam, x=x, y=y, heading_deg=h, step=8)
    b = raster.bounds
    inside = (xy[..., 0] >= b[0, 0]) & (xy[..., 0] <= b[0, 1]) & (xy[..., 1] >= b[1, 0]) & (xy[..., 1] <= b[1, 1])
    return float((inside & hit).sum() / hit.sum())


def test_a_view_larger_than_the_map_with_the_map_a_fifth_of_it(naip):
    cam = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, 3000.0, 90.0)  # it sees 3.8 × 2.9 km
    (x0, x1), (y0, y1) = naip.bounds
    x, y, h = (x0 + x1) / 2, (y0 + y1) / 2, 25.0
    img = render_view(naip, cam, x=x, y=y, heading_deg=h, outside="black")  # the quad's nodata corners
    # a 1.4 × 1.4 km map whose corner is 140 m from the view's centre: a sixth of the view, and the
    # camera's ground point is not on it (before: "the camera's view … is larger than the map")
    part = _crop(naip, np.array([[x + 100.0, x + 1500.0], [y + 100.0, y + 1500.0]]))
    expected = _share_on(part, cam, x, y, h)
    assert 0.12 < expected < 0.3
    r = Locator("aerial", camera=cam, map=part).locate(img, heading_deg=h + 4.0, rng=0)
    assert math.hypot(r.x - x, r.y - y) < 15.0 and abs(angle_diff_deg(r.heading_deg, h)) < 1.0
    assert r.extra["overlap"] == pytest.approx(expected, abs=0.05)
    assert not part.bounds[0, 0] <= r.x <= part.bounds[0, 1] or not part.bounds[1, 0] <= r.y <= part.bounds[1, 1]


def test_a_map_with_holes_is_matched_on_what_it_has(naip):
    """A quarter of the map in holes ~100 m across: the holes count neither for nor against a
    placement (``unknown`` 0), which locates at least as many views as scoring them as misses
    (the old weighting), none of them wrong and confident; the overlap leaves the holes out."""
    from dataclasses import replace

    import cv2

    from mapmatch_aerial.sim import sample_pose

    cam = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, 1000.0, 75.0)
    views = read_geotiff(need(NAIP_2015))  # another summer
    gen = np.random.default_rng(3)
    noise = cv2.GaussianBlur(gen.normal(size=naip.valid.shape).astype(np.float32), (0, 0), 12.0)
    holes = noise > np.quantile(noise, 0.75)
    data = naip.data.copy()
    data[holes] = 0
    holed = replace(naip, data=data, valid=naip.valid & ~holes, meta=dict(naip.meta))
    poses = [sample_pose(views, cam, rng=gen) for _ in range(4)]
    located = {}
    for unknown in (0.0, -0.25):
        loc = Locator("aerial", camera=cam, map=holed, unknown=unknown)
        ok = 0
        for x, y, h in poses:
            r = loc.locate(render_view(views, cam, x=x, y=y, heading_deg=h), heading_deg=h - 5.0, rng=0)
            right = math.hypot(r.x - x, r.y - y) < 25.0 and abs(angle_diff_deg(r.heading_deg, h)) < 2.0
            ok += right
            if unknown == 0.0:
                assert right or not r.confident
                # the answer's source and what the local features did agree
                assert (r.extra["fine_stage"] == "used") == (r.heading_source == "features")
                assert r.extra["fine_stage"] in ("used", "weak", "none", "skipped")
                if right:
                    assert 0.5 < r.extra["overlap"] < 0.9  # the holes are not counted as seen
        located[unknown] = ok
    assert located[0.0] >= 3 and located[0.0] >= located[-0.25], located


# ------------------------------------------------------------------ options and the bench's input
def test_fine_stage_options_are_declared_and_checked(capsys):
    from mapmatch_aerial.plugin import OPTIONS

    assert "fine_min_inliers" in OPTIONS and "fine_view_features" in OPTIONS and "heading_flip" in OPTIONS
    for bad in ("fine_ratio=2", "fine_bogus=1", "heading_flip=3", "fine_confident_inliers=-1"):
        assert cli(["locate", "--plugin", "aerial", "-O", bad]) == 2, bad
        err = capsys.readouterr().err.strip()
        # (without --image the sample's note comes first)
        assert err.splitlines()[-1].startswith("mapmatch: error:") and err.count("mapmatch: error:") == 1, err
        assert "Traceback" not in err
    loc = Locator("aerial", fine_enabled=False)  # the edge fine level only
    assert loc.matcher.features is None
    from mapmatch_aerial.plugin import sample

    s = sample(rng=0)
    r = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert r.heading_source == "search" and r.extra["fine_stage"] == "off" and r.extra["fine"] is None
    assert math.hypot(r.x - s.x, r.y - s.y) < 25.0


def test_a_bad_case_file_is_one_line(tmp_path, capsys):
    p = tmp_path / "cases.json"
    p.write_text(json.dumps([{"id": "a", "image": "a.png", "map": "m.tif", "camera": {}}]))
    assert cli(["bench", "--plugin", "aerial", "--cases", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "lacks truth" in err
    p.write_text("{")
    assert cli(["bench", "--plugin", "aerial", "--cases", str(p)]) == 2
    assert "cannot read the case file" in capsys.readouterr().err


def test_the_case_bench_on_rendered_cases_counts_what_it_sees(tmp_path, naip):
    """Three rendered views of the NAIP map written as a case file; one with a truth 30 m off
    (the bench must call it wrong), one whose image is missing (an error row)."""
    import cv2

    cam = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, 900.0, 80.0)
    (x0, x1), (y0, y1) = naip.bounds
    cases = []
    for i, (fx, fy, h) in enumerate([(0.4, 0.4, 10.0), (0.6, 0.55, -70.0), (0.5, 0.5, 100.0)]):
        x, y = x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)
        cv2.imwrite(str(tmp_path / f"v{i}.png"), render_view(naip, cam, x=x, y=y, heading_deg=h))
        cases.append({"id": f"v{i}", "image": f"v{i}.png", "map": str(need(NAIP_2016)), "camera": cam.to_dict(),
                      "truth": {"x": x + (30.0 if i == 1 else 0.0), "y": y, "heading_deg": h}})
    cases[2]["image"] = "missing.png"
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    got, root = load_cases(tmp_path / "cases.json")
    rows = run_cases(got, root, compass_deg=3.0)
    s = summarise_cases(rows)
    assert s["cases"] == 3 and s["located"] == 2 and s["errors"] == 1
    assert rows[0]["error_m"] < 5.0 and rows[1]["error_m"] == pytest.approx(30.0, abs=5.0)
    assert rows[1]["wrong"] and not rows[0]["wrong"] and s["within_5m"] == 1
    assert s["confident_wrong"] == int(rows[1]["confident"])
