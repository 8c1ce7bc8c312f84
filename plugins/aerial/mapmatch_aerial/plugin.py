"""The ``aerial`` map plugin: GPS-free positioning of an aircraft camera on an orthophoto."""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from mapmatch.geometry import Camera, load_camera
from mapmatch.errors import MapError, PluginError
from mapmatch.plugins import MapPlugin, SampleFrame, hookimpl

from .features import EdgeExtractor
from .georef import GeoRaster, native_cell_m, read_geotiff
from .mapsource import OrthoMap, WeightSettings, working_cell_m
from .matcher import AerialMatcher, SearchSettings
from .sim import demo_map, demo_options, render_view, sample_pose
from .tuning import TRACKER

__all__ = ["build_matcher", "default_camera", "render", "sample", "OPTIONS", "load_ortho", "result_extras"]

DEFAULT_CAMERA = {
    "width": 640, "height": 480, "fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 239.5,
    "height_m": 1000.0, "tilt_deg": 75.0, "roll_deg": 0.0,
}

OPTIONS: dict[str, str] = {
    "map": "orthophoto GeoTIFF (any CRS), or 'demo' for the built-in procedural map (default)",
    "bands": "1-based bands to read, e.g. [1,2,3] (default: the first three)",
    "cell_m": "fine working cell, metres (default: the map's pixel or the camera's ground sampling)",
    "coarse_factor": "coarse search cell in fine cells, 2-8 (default: from the camera footprint)",
    "heading_range_deg": "search headings within ± this of the prior (default 15; 180 = all)",
    "heading_step_deg": "coarse heading lattice, degrees (default 3)",
    "scale_range": "search the altitude error too, e.g. 0.2 for ±20 % (default 0: off)",
    "candidates": "coarse peaks refined at the fine level (default 2)",
    "prior_x": "prior window centre easting, map metres (with prior_y, prior_radius_m)",
    "prior_y": "prior window centre northing, map metres",
    "prior_lat": "prior window centre latitude, degrees (with prior_lon, prior_radius_m)",
    "prior_lon": "prior window centre longitude, degrees",
    "prior_radius_m": "prior window half-size, metres",
    "max_d": "eq. 8 max distance, fine cells (default 6)",
    "power": "eq. 8 exponent (default 2)",
    "beta": "edge-direction weight, 0 = plain eq. 8 (default 1)",
    "miss": "weight far from map edges (default -0.25; the paper: -1)",
    "edge_keep": "fraction of cells seeding edges (default 0.14)",
    "max_points": "fine edge points used (default 1000)",
    "straight": "weight camera edges by 0.2 + straightness**straight (default 2; 0: off)",
    "map_straight": "weight map edges by 0.2 + straightness**map_straight (default 1; 0: off)",
}


def default_camera() -> Camera:
    """A 640 × 480 aircraft camera, fx = fy = 500, 1000 m above ground, 75° below the horizon."""
    return Camera.from_dict(DEFAULT_CAMERA)


def load_ortho(map: Any = None, *, cell_m: float | None = None, bands: Any = None) -> GeoRaster:
    """The map raster: the built-in demo (None or ``"demo"``), a :class:`GeoRaster` or a GeoTIFF path."""
    if isinstance(map, GeoRaster):
        return map if cell_m is None or abs(cell_m - map.cell_m) < 1e-9 else map.resampled(float(cell_m))
    if map is None or map == "demo":
        return demo_map(season=0) if cell_m is None else demo_map(season=0).resampled(float(cell_m))
    if not isinstance(map, (str, bytes)) and not hasattr(map, "__fspath__"):
        raise MapError(f"map must be a GeoTIFF path or 'demo', got {type(map).__name__}")
    return read_geotiff(map, cell_m=cell_m, bands=bands)


def build_matcher(
    camera: Camera,
    *,
    preset: str = "default",
    optimiser: str = "pso",
    make_optimiser: Callable[..., Any],
    map: Any = None,
    bands: Any = None,
    cell_m: float | None = None,
    coarse_factor: int | None = None,
    heading_range_deg: float = 15.0,
    heading_step_deg: float = 3.0,
    scale_range: float = 0.0,
    candidates: int = 2,
    prior_x: float | None = None,
    prior_y: float | None = None,
    prior_lat: float | None = None,
    prior_lon: float | None = None,
    prior_radius_m: float | None = None,
    max_d: float = 6.0,
    power: float = 2.0,
    beta: float = 1.0,
    miss: float = -0.25,
    edge_keep: float = 0.14,
    max_points: int = 1000,
    straight: float = 2.0,
    map_straight: float = 1.0,
    ortho: OrthoMap | None = None,
) -> AerialMatcher:
    """A matcher for one camera on one orthophoto (options as in :data:`OPTIONS`).

    ``ortho`` (not a CLI option) passes a prebuilt :class:`OrthoMap` to share between
    matchers of several cameras.
    """
    if preset not in PRESETS:
        raise PluginError(f"unknown preset '{preset}'; valid: {', '.join(PRESETS)}")
    cam = load_camera(camera)
    _check_numbers(heading_range_deg=heading_range_deg, heading_step_deg=heading_step_deg,
                   scale_range=scale_range, max_d=max_d, power=power, edge_keep=edge_keep)
    if ortho is None:
        ortho = make_ortho(map, camera=cam, cell_m=cell_m, bands=bands, max_d=max_d, power=power, beta=beta,
                           miss=miss, edge_keep=edge_keep, straight=map_straight)
    bounds = _prior_bounds(ortho.raster, prior_x=prior_x, prior_y=prior_y, prior_lat=prior_lat,
                           prior_lon=prior_lon, prior_radius_m=prior_radius_m)
    settings = SearchSettings(heading_range_deg=float(heading_range_deg), heading_step_deg=float(heading_step_deg),
                              scale_range=float(scale_range), candidates=int(candidates), max_points=int(max_points),
                              bounds=bounds, straight=float(straight))
    opt = make_optimiser(**PRESETS[preset].get(optimiser, {}))
    raster = ortho.raster
    return AerialMatcher(cam, ortho, opt, settings, coarse_factor=coarse_factor,
                         finish=lambda res: result_extras(raster, res))


# fine-level optimiser settings per preset: a small swarm seeded at the coarse peak
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "default": {"pso": {"particles": 12, "iterations": 10, "inertia": 0.6, "c1": 1.5, "c2": 1.5}},
}


def make_ortho(map: Any = None, *, camera: Camera | None = None, cell_m: float | None = None, bands: Any = None,
               max_d: float = 6.0, power: float = 2.0, beta: float = 1.0, miss: float = -0.25,
               edge_keep: float = 0.14, straight: float = 1.0) -> OrthoMap:
    """Read the map at its working cell and wrap it for matching."""
    if cell_m is None and camera is not None and not demo_options({"map": map}) and not isinstance(map, GeoRaster):
        cell_m = working_cell_m(native_cell_m(map), camera)
    raster = load_ortho(map, cell_m=cell_m, bands=bands)
    return OrthoMap(raster, EdgeExtractor(keep=float(edge_keep)),
                    WeightSettings(max_d=float(max_d), power=float(power), beta=float(beta), miss=float(miss),
                                   straight=float(straight)))


def result_extras(raster: GeoRaster, res: Any) -> dict[str, Any]:
    """Latitude/longitude (WGS 84), aviation heading and the map frame of a result."""
    lon, lat = raster.lonlat.to_lonlat(res.x, res.y)
    return {"lat": float(lat), "lon": float(lon), "easting": float(res.x), "northing": float(res.y),
            "aviation_heading_deg": float((90.0 - res.heading_deg) % 360.0), "crs": raster.crs.to_string()}


def render(camera: Any, *, x: float, y: float, heading_deg: float, rng: Any = None, map: Any = None,
           bands: Any = None, interpolation: str = "linear", season: int = 0, **_: Any) -> np.ndarray:
    """The camera's view of the map (BGR uint8); ``map`` is a GeoTIFF or the demo (``season``)."""
    cam = load_camera(camera)
    ortho = demo_map(season=int(season)) if demo_options({"map": map}) else load_ortho(map, bands=bands)
    return render_view(ortho, cam, x=x, y=y, heading_deg=heading_deg, interpolation=interpolation)


def sample(*, rng: Any = 0, map: Any = None, **_: Any) -> SampleFrame:
    """The demo frame with its truth.

    Without a map: a view of the procedural map's *next* season, located on this
    season's map. With ``map``: a view of that orthophoto itself (same epoch).
    """
    gen = np.random.default_rng(rng)
    cam = default_camera()
    view_map = demo_map(season=1) if demo_options({"map": map}) else load_ortho(map)
    x, y, h = sample_pose(view_map, cam, rng=gen)
    img = render_view(view_map, cam, x=x, y=y, heading_deg=h)
    prior = h + float(gen.normal(0.0, 5.0))
    return SampleFrame(img, cam, x, y, h, prior, {"map": "demo" if map is None else map})


def _check_numbers(**values: float) -> None:
    for k, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise PluginError(f"aerial option {k} must be a finite number, got {v!r}")
    if values["heading_step_deg"] <= 0 or values["heading_range_deg"] < 0:
        raise PluginError("aerial heading_step_deg must be > 0 and heading_range_deg ≥ 0")
    if not 0 <= values["scale_range"] < 0.9:
        raise PluginError(f"aerial scale_range must be in [0, 0.9), got {values['scale_range']}")
    if not 0 < values["edge_keep"] < 1:
        raise PluginError(f"aerial edge_keep must be in (0, 1), got {values['edge_keep']}")


def _prior_bounds(raster: GeoRaster, *, prior_x, prior_y, prior_lat, prior_lon, prior_radius_m) -> np.ndarray | None:
    """The prior window ``[[xmin, xmax], [ymin, ymax]]`` in map metres, or None."""
    given_xy = prior_x is not None or prior_y is not None
    given_ll = prior_lat is not None or prior_lon is not None
    if not (given_xy or given_ll or prior_radius_m is not None):
        return None
    if given_xy and given_ll:
        raise PluginError("give the prior window as prior_x/prior_y or as prior_lat/prior_lon, not both")
    if prior_radius_m is None or not (given_xy or given_ll):
        raise PluginError("a prior window needs a centre (prior_x/prior_y or prior_lat/prior_lon) and prior_radius_m")
    if given_ll:
        if prior_lat is None or prior_lon is None:
            raise PluginError("a prior window needs both prior_lat and prior_lon")
        if not (-90 <= prior_lat <= 90 and -180 <= prior_lon <= 180):
            raise PluginError(f"prior latitude/longitude out of range: {prior_lat}, {prior_lon}")
        cx, cy = raster.lonlat.from_lonlat(prior_lon, prior_lat)
    else:
        if prior_x is None or prior_y is None:
            raise PluginError("a prior window needs both prior_x and prior_y")
        cx, cy = float(prior_x), float(prior_y)
    r = float(prior_radius_m)
    if not (math.isfinite(r) and r > 0):
        raise PluginError(f"prior_radius_m must be positive, got {prior_radius_m}")
    return np.array([[cx - r, cx + r], [cy - r, cy + r]])


def _bench(argv: list[str]) -> int:
    from .bench import main

    return main(argv)


@hookimpl
def mapmatch_maps():
    yield MapPlugin(
        name="aerial",
        summary="aircraft camera on a georeferenced orthophoto (GeoTIFF, any CRS); lat/lon out",
        matcher=build_matcher,
        default_camera=default_camera,
        render=render,
        sample=sample,
        presets=tuple(PRESETS),
        options=OPTIONS,
        bench=_bench,
        tracker=TRACKER,
    )
