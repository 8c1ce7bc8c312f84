"""Maps as they come (issue 26): other CRSs, units and orientations, contradictory metadata,
safe reading, windows of large maps and the on-disk cache of the prepared map."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from mapmatch import Locator, MapCache
from mapmatch.cli import main as cli
from mapmatch.errors import MapError, PluginError
from mapmatch.geometry import Camera, angle_diff_deg
from mapmatch.testing import shared_data

rasterio = pytest.importorskip("rasterio")

from mapmatch_aerial.bench.variants import VARIANTS, write_variants  # noqa: E402
from mapmatch_aerial.georef import MapFile, read_geotiff  # noqa: E402
from mapmatch_aerial.rasterfile import GDAL_CONFIG  # noqa: E402
from mapmatch_aerial.sim import render_view, sample_pose  # noqa: E402

NAIP_2015 = "naip/m_4709963_se_14_1_20150926.tif"
NAIP_2016 = "naip/m_4709963_se_14_1_20160816.tif"


def need(rel: str):
    p = shared_data(__file__) / rel
    if not p.exists():
        pytest.skip(f"shared data not found: {p} (set MAPMATCH_DATA to the folder holding naip/)")
    return p


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    return {v.name: v for v in write_variants(need(NAIP_2016), tmp_path_factory.mktemp("variants"))}


@pytest.fixture(scope="module")
def frames():
    """Two cross-epoch views (2015) with their truth in the source's CRS, and their errors on
    the source map (2016) itself."""
    views = read_geotiff(need(NAIP_2015))
    gen = np.random.default_rng(5)
    out = []
    for alt, tilt in [(700.0, 88.0), (1200.0, 65.0)]:
        cam = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, alt, tilt)
        x, y, h = sample_pose(views, cam, rng=gen)
        img = render_view(views, cam, x=x, y=y, heading_deg=h, interpolation="cubic")
        r = Locator("aerial", camera=cam, map=str(need(NAIP_2016))).locate(img, heading_deg=h + 6.0, rng=0)
        out.append({"camera": cam, "image": img, "x": x, "y": y, "h": h, "error_m": math.hypot(r.x - x, r.y - y)})
    return out


@pytest.mark.parametrize("name", VARIANTS)
def test_every_map_variant_is_located_as_the_original_or_refused_naming_the_fix(name, variants, frames):
    v = variants[name]
    if not v.located:
        with pytest.raises(MapError) as err:
            Locator("aerial", camera=frames[0]["camera"], map=str(v.path), **v.options)
        assert v.fix in str(err.value), str(err.value)
        return
    for f in frames:
        loc = Locator("aerial", camera=f["camera"], map=str(v.path), **v.options)
        r = loc.locate(f["image"], heading_deg=f["h"] + 6.0, rng=0)
        x, y = v.to_source(r)
        err = math.hypot(x - f["x"], y - f["y"])
        # the same accuracy as on the original: its error, plus a cell for GDAL's resampling
        assert err <= f["error_m"] + 5.0, (name, err, f["error_m"])
        assert abs(angle_diff_deg(r.heading_deg, f["h"])) < 1.0
        if name == "local":
            assert r.crs == "local" and "lat" not in r.extra
        else:  # back in the map's own CRS, and on the globe
            mx, my = r.map_x, r.map_y
            assert r.map_crs == loc.matcher.ortho.raster.frame.source_name
            assert math.isfinite(mx) and math.isfinite(my) and 46.9 < r.lat < 47.1


def test_a_3857_map_has_its_true_ground_scale_and_answers_in_3857(variants, frames):
    v = variants["epsg3857"]
    mf = MapFile.open(v.path)
    assert mf.frame.kind == "metric" and mf.frame.crs.to_epsg() == 32614
    assert mf.frame.scale == pytest.approx(1 / 1.4668, rel=2e-3)  # cos(47.03°): ground metres per map unit
    assert mf.native_cell_m == pytest.approx(5.0, rel=0.01)  # not 7.33 "metres" of Web Mercator
    from pyproj import Transformer

    f = frames[0]
    r = Locator("aerial", camera=f["camera"], map=str(v.path)).locate(f["image"], heading_deg=f["h"] + 6.0, rng=0)
    ex, ey = Transformer.from_crs(26914, 3857, always_xy=True).transform(f["x"], f["y"])
    # in Web Mercator units: the error in metres times 1/cos(latitude)
    assert math.hypot(r.map_x - ex, r.map_y - ey) < 1.4668 * (f["error_m"] + 5.0)


def test_the_cli_names_the_fix_for_a_mislabelled_map_and_locates_with_it(variants, capsys):
    mis = str(variants["mislabelled"].path)
    assert cli(["locate", "--plugin", "aerial", "--map", mis]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("mapmatch: error:") and "-O crs=EPSG:" in err
    assert cli(["locate", "--plugin", "aerial", "--map", mis, "-O", "crs=EPSG:26914", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["position_error_m"] < 25.0 and out["map_crs"] == "EPSG:26914"


def test_crs_units_and_options_that_cannot_be_used_are_refused(tmp_path, variants):
    with pytest.raises(MapError, match="not a CRS pyproj knows"):
        MapFile.open(variants["local"].path, crs="EPSG:99999999")
    with pytest.raises(PluginError, match="local frame"):
        Locator("aerial", map=str(variants["local"].path), crs="local", prior_lat=47.0, prior_lon=-99.1,
                prior_radius_m=500)
    from rasterio.transform import Affine

    deg = tmp_path / "deg.tif"  # a UTM tag on coordinates that are plainly degrees
    with rasterio.open(deg, "w", driver="GTiff", width=8, height=8, count=1, dtype="uint8", crs="EPSG:32614",
                       transform=Affine(1e-5, 0, -99.1, 0, -1e-5, 47.0)) as ds:
        ds.write(np.zeros((1, 8, 8), np.uint8))
    with pytest.raises(MapError, match="look like degrees.*-O crs=EPSG:4326"):
        MapFile.open(deg)


# ------------------------------------------------------------------ safe reading
def test_gdal_reads_no_network_no_vsi_path_and_a_vrt_only_when_asked(tmp_path, variants):
    for bad in ("/vsicurl/https://example.com/map.tif", "https://example.com/map.tif", "/vsizip/a.zip/map.tif"):
        with pytest.raises(MapError, match="not a file on disk"):
            MapFile.open(bad)
    src = variants["south_up"].path
    vrt = tmp_path / "map.tif"  # a VRT whatever its name says
    vrt.write_text('<VRTDataset rasterXSize="64" rasterYSize="64"><SRS>EPSG:26914</SRS>'
                   '<GeoTransform>485900.6, 5.0, 0.0, 5209246.2, 0.0, -5.0</GeoTransform>'
                   + "".join(f'<VRTRasterBand dataType="Byte" band="{b}"><SimpleSource><SourceFilename>{src}'
                             f'</SourceFilename><SourceBand>{b}</SourceBand></SimpleSource></VRTRasterBand>'
                             for b in (1, 2, 3)) + "</VRTDataset>")
    with pytest.raises(MapError, match="allow_vrt=true"):
        MapFile.open(vrt)
    r = read_geotiff(vrt, allow_vrt=True)
    assert r.shape == (64, 64) and r.valid.any()
    with pytest.raises(PluginError, match="allow_vrt"):
        Locator("aerial", map=str(vrt), allow_vrt="yes")
    # the configuration is scoped to each read: nothing stays set in GDAL or the environment
    assert not any(k in os.environ for k in GDAL_CONFIG)
    with rasterio.Env() as env:
        assert not any(k in env.options for k in GDAL_CONFIG)


# ------------------------------------------------------------------ windows and the cache
def test_a_window_reads_the_same_cells_as_the_whole_map(variants):
    for name in ("south_up", "rotated"):  # straight from the file; through the warper
        mf = MapFile.open(variants[name].path)
        whole = mf.read()
        (x0, x1), (y0, y1) = whole.bounds
        part = mf.read(bounds=np.array([[x0 + 900, x0 + 1900], [y1 - 2100, y1 - 1100]]))
        c0, c1, r0, r1 = part.meta["window_cells"]
        assert part.shape == (r1 - r0, c1 - c0) and part.shape[0] * part.shape[1] < whole.valid.size / 4
        assert np.array_equal(part.data, whole.data[r0:r1, c0:c1])
        assert (part.left, part.top) == pytest.approx((x0 + c0 * whole.cell_m, y1 - r0 * whole.cell_m))


def test_a_prior_window_reads_only_its_part_and_a_second_locator_reads_the_cache(tmp_path, frames):
    f = frames[0]  # 700 m up, nearly nadir: it sees about 500 m around
    cache = MapCache(tmp_path / "cache")
    opts = {"map": str(need(NAIP_2016)), "prior_x": f["x"] + 150.0, "prior_y": f["y"] - 100.0,
            "prior_radius_m": 300.0}
    t0 = time.perf_counter()
    first = Locator("aerial", camera=f["camera"], cache=cache, **opts)
    t1 = time.perf_counter()
    second = Locator("aerial", camera=f["camera"], cache=cache, **opts)
    t2 = time.perf_counter()
    whole = read_geotiff(need(NAIP_2016))
    assert first.matcher.ortho.raster.valid.size < 0.5 * whole.valid.size  # the window, not the map
    count = lambda: len(list((tmp_path / "cache" / "arrays").glob("*.npz")))  # noqa: E731
    n0 = count()
    assert n0 == 5  # edges, fine, coarse and sweep levels, the map keypoints of the fine stage (one tile)
    assert t2 - t1 < 0.6 * (t1 - t0)
    a, b = first.matcher.ortho.level(1).weights, second.matcher.ortho.level(1).weights
    assert np.array_equal(a.w0, b.w0) and np.array_equal(a.w, b.w)
    r1 = first.locate(f["image"], heading_deg=f["h"] + 6.0, rng=0)
    r2 = second.locate(f["image"], heading_deg=f["h"] + 6.0, rng=0)
    assert (r1.x, r1.y, r1.heading_deg) == (r2.x, r2.y, r2.heading_deg)
    assert math.hypot(r1.x - f["x"], r1.y - f["y"]) < 25.0
    n1 = count()  # and the camera polish's distance field, when the first locate polished
    assert n1 in (n0, n0 + 1)
    # another map (or another window) is another entry: never a stale grid
    Locator("aerial", camera=f["camera"], cache=cache, **{**opts, "map": str(need(NAIP_2015))})
    assert count() == n1 + n0


def test_a_coarse_cell_is_read_from_an_overview(monkeypatch):
    src = need(NAIP_2016)  # 5 m, with an internal overview at 10 m
    fine = read_geotiff(src)
    opened = []
    real = rasterio.open
    monkeypatch.setattr(rasterio, "open", lambda *a, **kw: opened.append(kw.get("overview_level")) or real(*a, **kw))
    coarse = read_geotiff(src, cell_m=20.0)
    assert 0 in opened  # the 10 m overview: half the cell or finer
    ref = fine.resampled(20.0)  # the 5 m pixels averaged
    both = coarse.valid & ref.valid
    assert coarse.shape == ref.shape and np.mean(np.abs(coarse.data[both] - ref.data[both])) < 2.0
