"""The ``aerial`` map plugin: GPS-free positioning of an aircraft camera on an orthophoto."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from mapmatch.cache import MapCache
from mapmatch.geometry import Camera, load_camera
from mapmatch.errors import MapError, PluginError
from mapmatch.params import describe
from mapmatch.plugins import ImagePrior, MapPlugin, SampleFrame, hookimpl

from .features import EdgeExtractor
from .fine import FeatureStage, FineSettings
from .keypoints import KeypointSettings
from .footprint import outline
from .georef import GeoRaster, MapFile
from .camerafit import SEARCH_SIGMAS, CameraPrior
from .mapsource import OrthoMap, WeightSettings, feature_cell_m, working_cell_m
from .matcher import AerialMatcher, SearchSettings
from .options import check_options
from .outputs import result_extras
from .sim import demo_map, demo_options, render_view, sample_pose
from .terrain import Terrain, TerrainMatcher
from .tuning import CANDIDATES, TRACKER
from .windows import prior_window, reach_m, read_window

__all__ = ["build_matcher", "default_camera", "render", "sample", "OPTIONS", "open_map", "load_ortho",
           "make_ortho", "result_extras", "image_prior"]

DEFAULT_CAMERA = {
    "width": 640, "height": 480, "fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 239.5,
    "height_m": 1000.0, "tilt_deg": 75.0, "roll_deg": 0.0,
}

OPTIONS: dict[str, str] = {
    "map": "orthophoto GeoTIFF (any CRS), or 'demo' for the built-in procedural map (default)",
    "crs": "CRS of the map's coordinates when the file has none or a wrong one (e.g. EPSG:32615), "
           "or 'local' for metres in a local frame (no lat/lon)",
    "allow_vrt": "read a GDAL VRT map (it may make GDAL read the files it names; default false)",
    "bands": "1-based bands to read, e.g. [1,2,3] (default: the first three)",
    "cell_m": "fine working cell, metres (default: the map's pixel or the camera's ground sampling)",
    "coarse_factor": "coarse search cell in fine cells, 2-8 (default: from the camera footprint)",
    "heading_range_deg": "search headings within ± this of the prior (default 15; 180 = all)",
    "heading_step_deg": "coarse heading lattice, degrees (default 3)",
    "scale_range": "altitude error searched, e.g. 0.2 for ±20 % (default: 2.5 σ of the height; 0: trusted)",
    "height_sigma_m": "1-σ of the camera's height, metres: estimated with the pose (default: camera.json's, else 0: "
                      "exact; an aircraft's barometer: ~7.5 % of the height)",
    "tilt_sigma_deg": "1-σ of the camera's tilt, degrees (default: camera.json's, else 0: exact; a gimbal: ~1.5)",
    "roll_sigma_deg": "1-σ of the camera's roll, degrees (default: camera.json's, else 0: exact; a gimbal: ~1.5)",
    "candidates": "coarse peaks refined at the fine level (default 2, or 6 when the altitude is searched)",
    "prior_x": "prior window centre x, working frame metres (with prior_y, prior_radius_m)",
    "prior_y": "prior window centre y, working frame metres",
    "prior_lat": "prior window centre latitude, degrees (with prior_lon, prior_radius_m)",
    "prior_lon": "prior window centre longitude, degrees",
    "prior_radius_m": "prior window half-size, metres; only the map this window needs is read",
    "dem": "a DEM/DSM GeoTIFF (metres above a datum, any CRS): the ground elevation under the camera",
    "altitude_m": "with dem: the camera's altitude above the DEM's datum (height above ground = altitude - DEM)",
    "max_d": "eq. 8 max distance, fine cells (default 6)",
    "power": "eq. 8 exponent (default 2)",
    "beta": "edge-direction weight, 0 = plain eq. 8 (default 1)",
    "miss": "weight far from map edges (default -0.25; the paper: -1)",
    "unknown": "weight where the map has no data and outside it (default 0: neither for nor against)",
    "edge_keep": "fraction of cells seeding edges (default 0.14)",
    "max_points": "fine edge points used (default 1000)",
    "straight": "weight camera edges by 0.2 + straightness**straight (default 2; 0: off)",
    "map_straight": "weight map edges by 0.2 + straightness**map_straight (default 1; 0: off)",
    "heading_flip": "the heading prior may be half a turn off (a drone's yaw on a strip flown backwards): "
                    "search and accept prior + 180° too (default false; --prior-from-exif sets it)",
    "camera_covariance": "a camera polish's covariance marginalises the camera's height, tilt and roll under their "
                         "σ (default true: a shift the view cannot tell from a tilt shows in it); false: the "
                         "curvature in x, y, heading at the polished camera",
}


def _fine_options() -> dict[str, str]:
    """``fine_<name>`` options: every :class:`FineSettings` and :class:`KeypointSettings` field."""
    out = {}
    for cls in (FineSettings, KeypointSettings):
        for d in describe(cls):
            out[f"fine_{d['name']}"] = f"local-feature fine stage: {d['doc']} ({d['valid']}; default {d['default']})"
    return out


OPTIONS.update(_fine_options())


def fine_settings(**options: Any) -> FineSettings:
    """The :class:`FineSettings` of ``fine_<name>`` options (names without the prefix).

    Raises
    ------
    PluginError
        On an unknown name; MapmatchError on a value outside its declaration.
    """
    kp_names = {d["name"] for d in describe(KeypointSettings)}
    fine_names = {d["name"] for d in describe(FineSettings)}
    unknown = sorted(set(options) - kp_names - fine_names)
    if unknown:
        raise PluginError(f"unknown fine-stage option(s): {', '.join('fine_' + k for k in unknown)}")
    kp = KeypointSettings(**{k: v for k, v in options.items() if k in kp_names})
    return FineSettings(**{k: v for k, v in options.items() if k in fine_names}, keypoints=kp)


def default_camera() -> Camera:
    """A 640 × 480 aircraft camera, fx = fy = 500, 1000 m above ground, 75° below the horizon."""
    return Camera.from_dict(DEFAULT_CAMERA)


def open_map(map: Any = None, *, bands: Any = None, crs: Any = None, allow_vrt: bool = False) -> MapFile | GeoRaster:
    """The map: a :class:`MapFile` for a GeoTIFF path (nothing read yet), or a raster in
    memory (the built-in demo for None or ``"demo"``, a :class:`GeoRaster` as given)."""
    if not isinstance(allow_vrt, bool):
        raise PluginError(f"aerial option allow_vrt must be true or false, got {allow_vrt!r}")
    if isinstance(map, GeoRaster):
        return map
    if map is None or map == "demo":
        return demo_map(season=0)
    if not isinstance(map, (str, bytes)) and not hasattr(map, "__fspath__"):
        raise MapError(f"map must be a GeoTIFF path or 'demo', got {type(map).__name__}")
    return MapFile.open(map, bands=bands, crs=crs, allow_vrt=allow_vrt)


def load_ortho(map: Any = None, *, cell_m: float | None = None, bands: Any = None, crs: Any = None,
               allow_vrt: bool = False, bounds: np.ndarray | None = None) -> GeoRaster:
    """The map raster at ``cell_m`` (default: its own pixel), or the window covering ``bounds``."""
    src = open_map(map, bands=bands, crs=crs, allow_vrt=allow_vrt)
    if isinstance(src, MapFile):
        return src.read(cell_m=cell_m, bounds=bounds)
    return src if cell_m is None or abs(cell_m - src.cell_m) < 1e-9 else src.resampled(float(cell_m))


def build_matcher(
    camera: Camera,
    *,
    preset: str = "default",
    optimiser: str = "pso",
    make_optimiser: Callable[..., Any],
    map: Any = None,
    crs: Any = None,
    allow_vrt: bool = False,
    bands: Any = None,
    cell_m: float | None = None,
    coarse_factor: int | None = None,
    heading_range_deg: float = 15.0,
    heading_step_deg: float = 3.0,
    scale_range: float | None = None,
    height_sigma_m: float | None = None,
    tilt_sigma_deg: float | None = None,
    roll_sigma_deg: float | None = None,
    candidates: int | None = None,
    prior_x: float | None = None,
    prior_y: float | None = None,
    prior_lat: float | None = None,
    prior_lon: float | None = None,
    prior_radius_m: float | None = None,
    dem: Any = None,
    altitude_m: float | None = None,
    max_d: float = 6.0,
    power: float = 2.0,
    beta: float = 1.0,
    miss: float = -0.25,
    unknown: float = 0.0,
    edge_keep: float = 0.14,
    max_points: int = 1000,
    straight: float = 2.0,
    map_straight: float = 1.0,
    heading_flip: bool = False,
    camera_covariance: bool = True,
    ortho: OrthoMap | None = None,
    cache: MapCache | None = None,
    **fine: Any,
) -> AerialMatcher | TerrainMatcher:
    """A matcher for one camera on one orthophoto (options as in :data:`OPTIONS`).

    With a prior window only the part of the map the window and the camera's reach need is
    read and prepared (:mod:`.windows`). ``ortho`` (not a CLI option) passes a prebuilt
    :class:`OrthoMap` to share between matchers of several cameras; ``cache`` (given by
    :class:`~mapmatch.Locator`) stores the prepared map on disk. With ``dem`` the result is a
    :class:`~mapmatch_aerial.terrain.TerrainMatcher` (and the fine stage fits the camera to
    the DEM's heights). ``fine_<name>`` options set the local-feature fine stage
    (:class:`~mapmatch_aerial.fine.FineSettings`, :class:`~mapmatch_aerial.keypoints.KeypointSettings`).
    """
    if preset not in PRESETS:
        raise PluginError(f"unknown preset '{preset}'; valid: {', '.join(PRESETS)}")
    cam = load_camera(camera)
    check_options(cell_m=cell_m, coarse_factor=coarse_factor, heading_range_deg=heading_range_deg,
                  heading_step_deg=heading_step_deg, scale_range=scale_range, candidates=candidates, max_d=max_d,
                  power=power, beta=beta, miss=miss, unknown=unknown, edge_keep=edge_keep, max_points=max_points,
                  straight=straight, map_straight=map_straight, prior_radius_m=prior_radius_m, altitude_m=altitude_m,
                  height_sigma_m=height_sigma_m, tilt_sigma_deg=tilt_sigma_deg, roll_sigma_deg=roll_sigma_deg)
    camera_prior = CameraPrior.of(cam, height_sigma_m=height_sigma_m, tilt_sigma_deg=tilt_sigma_deg,
                                  roll_sigma_deg=roll_sigma_deg)
    if scale_range is None:
        scale_range = camera_prior.scale_range
    if candidates is None:  # peaks of several scales compete when the altitude is searched
        candidates = CANDIDATES["searched" if scale_range > 0 else "trusted"]
    if altitude_m is not None and dem is None:
        raise PluginError("altitude_m (above the DEM's datum) needs a dem")
    if not isinstance(heading_flip, bool):
        raise PluginError(f"aerial option heading_flip must be true or false, got {heading_flip!r}")
    if not isinstance(camera_covariance, bool):
        raise PluginError(f"aerial option camera_covariance must be true or false, got {camera_covariance!r}")
    stray = sorted(k for k in fine if not k.startswith("fine_"))
    if stray:
        raise PluginError(f"unknown aerial option(s): {', '.join(stray)}")
    fine_cfg = fine_settings(**{k[len("fine_"):]: v for k, v in fine.items()})
    window = None
    if ortho is None:
        source = open_map(map, bands=bands, crs=crs, allow_vrt=allow_vrt)
        prior = prior_window(source.frame, prior_x=prior_x, prior_y=prior_y, prior_lat=prior_lat,
                             prior_lon=prior_lon, prior_radius_m=prior_radius_m)
        if isinstance(source, MapFile):
            cell = cell_m if cell_m is not None else working_cell_m(source.native_cell_m, cam)
            if prior is not None:
                ext = source.extent
                reach = reach_m(cam, scale_range=scale_range)  # a camera off the map may still see it
                if prior[0, 1] <= ext[0, 0] - reach or prior[0, 0] >= ext[0, 1] + reach \
                        or prior[1, 1] <= ext[1, 0] - reach or prior[1, 0] >= ext[1, 1] + reach:
                    raise MapError(f"the prior window lies outside the map (x {ext[0, 0]:.1f}…{ext[0, 1]:.1f}, "
                                   f"y {ext[1, 0]:.1f}…{ext[1, 1]:.1f} in {source.frame.name})")
                window = read_window(prior, cam, cell_m=cell, scale_range=scale_range,
                                     shift_m=camera_prior.shift_m(cam, sigmas=SEARCH_SIGMAS))
            raster = source.read(cell_m=cell, bounds=window)
        else:
            raster = source if cell_m is None else source.resampled(float(cell_m))
        ortho = OrthoMap(raster, EdgeExtractor(keep=float(edge_keep)),
                         WeightSettings(max_d=float(max_d), power=float(power), beta=float(beta), miss=float(miss),
                                        unknown=float(unknown), straight=float(map_straight)), cache=cache)
    else:
        prior = prior_window(ortho.raster.frame, prior_x=prior_x, prior_y=prior_y, prior_lat=prior_lat,
                             prior_lon=prior_lon, prior_radius_m=prior_radius_m)
    settings = SearchSettings(heading_range_deg=float(heading_range_deg), heading_step_deg=float(heading_step_deg),
                              scale_range=float(scale_range), candidates=int(candidates), max_points=int(max_points),
                              bounds=prior, straight=float(straight), heading_flip=heading_flip,
                              camera_covariance=camera_covariance)
    opt = make_optimiser(**PRESETS[preset].get(optimiser, {}))
    frame = ortho.raster.frame
    terrain = None
    if dem is not None:
        terrain = Terrain.read(dem, frame, bounds=ortho.raster.bounds if window is None else window,
                               allow_vrt=allow_vrt)
    features = None
    if fine_cfg.enabled:
        fcell = feature_cell_m(ortho.cell_m, cam)
        features = FeatureStage(cam, ortho.keypoints(fcell, fine_cfg.keypoints), cell_m=fcell, settings=fine_cfg,
                                heights=None if terrain is None else terrain.heights_at)
    matcher = AerialMatcher(cam, ortho, opt, settings, coarse_factor=coarse_factor,
                            finish=lambda res: result_extras(frame, res), features=features, prior=camera_prior)
    if features is not None:
        features.prepare(matcher.bounds)
    if terrain is None:
        return matcher
    return TerrainMatcher(matcher, terrain, altitude_m=altitude_m)


# fine-level optimiser settings per preset: a small swarm seeded at the coarse peak
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "default": {"pso": {"particles": 12, "iterations": 10, "inertia": 0.6, "c1": 1.5, "c2": 1.5}},
}


def make_ortho(map: Any = None, *, camera: Camera | None = None, cell_m: float | None = None, bands: Any = None,
               crs: Any = None, allow_vrt: bool = False, bounds: np.ndarray | None = None, max_d: float = 6.0,
               power: float = 2.0, beta: float = 1.0, miss: float = -0.25, edge_keep: float = 0.14,
               straight: float = 1.0, unknown: float = 0.0, cache: MapCache | None = None) -> OrthoMap:
    """Read the map (or the window covering ``bounds``) at its working cell and wrap it for matching."""
    check_options(cell_m=cell_m, max_d=max_d, power=power, beta=beta, miss=miss, unknown=unknown,
                  edge_keep=edge_keep, map_straight=straight)
    source = open_map(map, bands=bands, crs=crs, allow_vrt=allow_vrt)
    if cell_m is None and camera is not None and isinstance(source, MapFile):
        cell_m = working_cell_m(source.native_cell_m, camera)
    if isinstance(source, MapFile):
        raster = source.read(cell_m=cell_m, bounds=bounds)
    else:
        raster = source if cell_m is None else source.resampled(float(cell_m))
    return OrthoMap(raster, EdgeExtractor(keep=float(edge_keep)),
                    WeightSettings(max_d=float(max_d), power=float(power), beta=float(beta), miss=float(miss),
                                   unknown=float(unknown), straight=float(straight)), cache=cache)


def render(camera: Any, *, x: float | None = None, y: float | None = None, heading_deg: float,
           lat: float | None = None, lon: float | None = None, rng: Any = None, map: Any = None, crs: Any = None,
           allow_vrt: bool = False, bands: Any = None, interpolation: str = "linear", season: int = 0,
           **_: Any) -> np.ndarray:
    """The camera's view of the map (BGR uint8) at ``x, y`` (working frame, metres) or at
    ``lat, lon``; ``map`` is a GeoTIFF (only the window the view needs is read) or the demo
    (``season``)."""
    cam = load_camera(camera)
    source = demo_map(season=int(season)) if demo_options({"map": map}) else open_map(
        map, bands=bands, crs=crs, allow_vrt=allow_vrt)
    x, y = _render_place(source.frame, x=x, y=y, lat=lat, lon=lon)
    if isinstance(source, MapFile):
        fp = outline(cam, x=x, y=y, heading_deg=heading_deg, max_range_m=3.0 * cam.height_m)
        pad = 4.0 * source.native_cell_m
        bounds = np.array([[fp[:, 0].min() - pad, fp[:, 0].max() + pad], [fp[:, 1].min() - pad, fp[:, 1].max() + pad]])
        try:
            source = source.read(bounds=bounds)
        except MapError as exc:
            if "outside" in str(exc):
                raise MapError(f"the view at ({x:.1f}, {y:.1f}) leaves the map (it lies outside it)") from None
            raise
    return render_view(source, cam, x=x, y=y, heading_deg=heading_deg, interpolation=interpolation)


def sample(*, rng: Any = 0, map: Any = None, crs: Any = None, allow_vrt: bool = False, **_: Any) -> SampleFrame:
    """The demo frame with its truth.

    Without a map: a view of the procedural map's *next* season, located on this
    season's map. With ``map``: a view of that orthophoto itself (same epoch).
    """
    gen = np.random.default_rng(rng)
    cam = default_camera()
    view_map = demo_map(season=1) if demo_options({"map": map}) else load_ortho(map, crs=crs, allow_vrt=allow_vrt)
    x, y, h = sample_pose(view_map, cam, rng=gen)
    img = render_view(view_map, cam, x=x, y=y, heading_deg=h)
    prior = h + float(gen.normal(0.0, 5.0))
    opts: dict[str, Any] = {"map": "demo" if map is None else map}
    opts.update({k: v for k, v in (("crs", crs), ("allow_vrt", allow_vrt)) if v})
    return SampleFrame(img, cam, x, y, h, prior, opts)


def _render_place(frame: Any, *, x: float | None, y: float | None, lat: float | None,
                  lon: float | None) -> tuple[float, float]:
    if (lat is None) != (lon is None):
        raise PluginError("render needs both --lat and --lon")
    if lat is not None:
        if x is not None or y is not None:
            raise PluginError("give the render position as --x/--y or as --lat/--lon, not both")
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise PluginError(f"latitude/longitude out of range: {lat}, {lon}")
        if not frame.georeferenced:
            raise PluginError("this map has a local frame (crs=local): give the position as --x/--y")
        gx, gy = frame.from_lonlat(lon, lat)
        return float(gx), float(gy)
    if x is None or y is None:
        raise PluginError("render needs --x and --y (working-frame metres) or --lat and --lon")
    return float(x), float(y)


def image_prior(path: Any, *, camera: Any, options: dict[str, Any]) -> ImagePrior:
    """A photo's EXIF/XMP priors on the map of ``options`` (:func:`mapmatch_aerial.exif.photo_prior`):
    the camera with the recorded attitude and height, the yaw as heading prior (and half a
    turn from it), the GPS position as the prior window (``prior_radius_m`` if given)."""
    from .exif import photo_prior, read_metadata

    if camera is None:
        raise PluginError("--prior-from-exif needs --camera CAMERA.json for the intrinsics")
    src = open_map(options.get("map"), bands=options.get("bands"), crs=options.get("crs"),
                   allow_vrt=bool(options.get("allow_vrt", False)))
    p = photo_prior(read_metadata(path), camera, frame=src.frame, radius_m=options.get("prior_radius_m"),
                    dem=options.get("dem") is not None)
    return ImagePrior(p.camera, p.heading_deg, dict(p.options), list(p.notes))


def _bench(argv: list[str]) -> int:
    if any(a == "--cases" or a.startswith("--cases=") for a in argv):  # real photos with known poses
        from .bench.cases import main as cases_main

        return cases_main(argv)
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
        map_cache=True,
        render_lonlat=True,
        tracker=TRACKER,
        required=("map",),  # the demo map serves only the sample frame
        image_prior=image_prior,
    )
