"""The ``soccer_field`` map plugin: the paper's pipeline on a RoboCup field."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mapmatch.cache import MapCache
from mapmatch.geometry import Camera, load_camera
from mapmatch.features import Downsampled
from mapmatch.errors import MapmatchError, PluginError
from mapmatch.io.tables import parse_table
from mapmatch.params import Param, check_value, describe, fields_of
from mapmatch.heading import HoughHeading
from mapmatch.levelling import LineLevelling
from mapmatch.matcher import Matcher, MatchSettings
from mapmatch.plugins import MapPlugin, SampleFrame, hookimpl
from mapmatch.polish import tilt_sensitivity_m_per_deg
from mapmatch.features import GroundRectifier

from .extract import LineExtractor
from .field import field_model
from .mapsource import FieldMap
from .tuning import CALIBRATION, PAPER_CALIBRATION, TRACKER

__all__ = ["axis_shift_m_per_deg", "build_matcher", "default_camera", "render", "sample", "PRESETS"]

# Each preset: map, rectifier, heading and search settings, and options per optimiser.
PRESETS: dict[str, dict[str, Any]] = {
    "default": {
        "map": {"search_margin_m": 0.3, "goal_frame": True},
        # a block of carpet far brighter than the image's (seen through a goal's net, a sunlit
        # patch) is judged against itself: its brightest texture is not paint
        # each block of the image is judged against its own carpet (a far carpet seen at a
        # grazing angle, a shadow, a sunlit patch); an upright line may end at a line across
        # the view or the field's edge; the field's edge is found column by column; only a
        # rejected region of 2 blocks or more (a robot, not a lone block where two lines cross) grows a halo
        # a sunlit patch of carpet is brighter than the carpet around it but keeps most of its
        # colour: paint is refused where it is more than 0.6 of the carpet's saturation (the
        # lines' own pixels, blurred into the carpet, stay under it); and a white piece whose
        # middle is more than 0.25 of the carpet's saturation is not paint (a flat cable on the
        # real NAO triwalk's carpet: 0.27-0.43; paint's middle: 0.1 at most, 95th percentile 0.06)
        "extractor": {"between_green": True, "carpet_blocks": 16, "carpet_rise": 10.0, "carpet_fall": 10.0,
                      "upright": "line_ends", "boundary": "columns", "halo_min_blocks": 2, "paint_sat_ratio": 0.6,
                      "core_sat_ratio": 0.25},
        "rectifier": {"max_feature_width_m": 0.15},
        "camera_range": True,  # the range grows for a camera that sees far lines well (camera_range_m)
        # the line's angle fitted to 1500 of its points (-O heading_fit_points: fewer cost less, and
        # move the search's start by a fraction of a degree: its rival peaks, which the confidence
        # weighs, move with it)
        "heading": {"fit": True, "min_length_px": 20},
        # LineLevelling's defaults: the field's lines meet at right angles (-O levelling_theta_deg=1
        # finds the segments in 1° Hough steps, 0.15-0.3 ms less: on the benches as good, but the
        # second look of test_locate's tilted camera then ends 23 cm off instead of under 10)
        "levelling": {},
        "tracking_downsample": 2,  # tracked frames: the extractor on the half-size image,
        # while that keeps 320 columns: a QVGA frame (a NAO V4's 320 × 240) halved leaves a far line a
        # pixel wide or less, and its tracked polishes slid 25-40 cm along the walk
        # (`mapmatch bench --plugin soccer_field --real ../shared/data/robocup_dnt2013`, triwalk)
        "tracking_min_width": 320,
        # ... with these of the extractor's options changed: a polish from the predicted pose
        # gains nothing from the per-block carpet
        "tracking_extractor": {"carpet_blocks": None},
        "settings": {"mode": "nearest", "refine": True, "heading_sweep_deg": 20.0, "heading_step_deg": 2.0,
                     "attitude_tolerance_m": 0.15, "hypotheses": 3, "hypothesis_separation_m": 0.5,
                     # a view under 1.5 m (a NAO bottom camera's metre of carpet) fits dozens of places
                     # of the coarse search alike; its own place was among the 3 polished peaks in 35.5 %
                     # of the bottom camera's solvable frames, among 24 in 62.4 % (seed 0; 48: the same),
                     # and with 400 particles in 76.0 % (100: 69.5 %, 200: 72.8 %; every lattice point
                     # of the map: 77.1 %)
                     "small_view_m": 1.5, "small_view_hypotheses": 24, "small_view_swarm": (400, 29),
                     "refine_method": "least_squares", "refine_scales_m": (0.15, 0.04),
                     "refine_heading_deg": 8.0, "refine_rounds": 6, "refine_drop": 0.1,
                     # the swarm's peak may be the wrong one of two junctions of one shape 0.9 m apart
                     # on a goal line (integrity seed 2: 4 of its 10 wrong ordinary answers, one of
                     # them confident; they scored 0.76-0.955, the truth polished 0.974-0.989)
                     "refine_neighbour_m": 0.9, "refine_neighbour_below": 0.96,
                     "refine_points": 200, "coverage_weight": 0.5, "coverage_spacing_m": 0.15,
                     "coarse_max_d": 30.0, "refine_cell_m": 0.01,
                     "retry_below": 0.9, "retry_attitude_deg": (1.5, 0.0), "retry_swarm": (25, 12),
                     "attitude_weight": 0.05, "camera_check_sigma": (6.0, 3.0, 0.3),
                     # the check's polish moved no confident answer of a camera as told more than 1.6 cm
                     # (integrity seed 3) or 6.7 cm (the default bench's walking robot); of a camera
                     # mounted 10-30 % off it moved 10 of 18 by 9-17 cm for a gain under 0.02, to a
                     # height 10-22 % off; a level camera's sway (nao-v6-top, 1-1.6°) moves answers 9-20 cm
                     # to the true tilt and roll, which the priors allow (2 σ: 3°, 3°, 6 %)
                     "camera_check_shift_m": 0.08,
                     # a tracker's search: a line heading 3° off the compass is polished from both
                     "refine_prior_heading_deg": 3.0},
        # no early stop (-O swarm_patience): the swarm's best is pinned after a few rounds, but its
        # other groups are still finding the rival peaks whose margin the confidence reads (a camera
        # mounted 15 cm lower than told went confident when the swarm stopped 5 rounds after its
        # best last improved)
        "optimisers": {"pso": {"boundary": "reflect", "coarse_iterations": 11, "iterations": 29, "neighbours": 5,
                                "init": "latin"}},
        # a camera that looks nearly level (a NAO's top camera, 5° down: 1° of tilt moves the ground
        # point of its optical axis 1.0 m; the default camera's 0.04 m, a KidSize lens's 0.06 m) sees
        # far lines that its unannounced tilt and roll move by tens of centimetres, and it sees too few
        # lines at right angles to level them: its second looks run at the attitudes 1° apart (the sway
        # of a head camera, 1-σ) around camera.json's, also after a sure search that scores under 0.93
        # (8 % of the right first answers on the nao-v6-top bench, 94 % of the wrong ones); the 5 × 5
        # lattice's outer ring (±2°) only while no look scored that
        "level_camera_m_per_deg": 0.25,
        "level_camera": {"retry_attitude_lattice_deg": 1.0, "retry_attitude_rings": 2, "retry_score_below": 0.93},
    },
    "paper": {
        "map": {"search_margin_m": 0.0},
        "extractor": {},
        "rectifier": {},
        "heading": {},
        "levelling": None,
        "tracking_downsample": None,
        "tracking_min_width": 0,
        "tracking_extractor": {},
        "settings": {"mode": "nearest"},
        "optimisers": {},
        "level_camera_m_per_deg": None,
        "level_camera": {},
    },
}

DEFAULT_CAMERA = {
    "width": 640, "height": 480, "fx": 320.0, "fy": 320.0, "cx": 319.5, "cy": 239.5,
    "dist": [0.0, 0.0, 0.0, 0.0, 0.0], "height_m": 0.60, "tilt_deg": 30.0, "roll_deg": 0.0,
}


def default_camera() -> Camera:
    """The conventions' example camera: 640 × 480, fx = fy = 320, 0.6 m high, 30° tilt."""
    return Camera.from_dict(DEFAULT_CAMERA)


def build_matcher(
    camera: Camera,
    *,
    preset: str = "default",
    optimiser: str = "pso",
    make_optimiser: Callable[..., Any],
    field: Any = "spl",
    cache: MapCache | None = None,
    extractor: Any = None,
    range_m: float | None = None,
    attitude_lattice_deg: float | None = None,
    swarm_patience: int | None = None,
    heading_fit_points: int | None = None,
    levelling_theta_deg: float | None = None,
    **extractor_options: Any,
) -> Matcher:
    """A matcher for a soccer field.

    Parameters
    ----------
    camera : Camera
        The robot's camera.
    preset : {"default", "paper"}, keyword-only
        ``"paper"`` is §3 exactly; ``"default"`` adds the measured refinements.
    optimiser : str, keyword-only
        Name of the optimiser ``make_optimiser`` builds (selects the preset's options for it).
    make_optimiser : callable, keyword-only
        ``make_optimiser(**options) -> Optimiser``.
    field : str, path, mapping or FieldModel, keyword-only
        Field model: ``"spl"`` (today's 9 × 6 m), ``"spl2013"`` (6 × 4 m), ``"kidsize"``, or a
        ``field.toml`` / ``field.json`` of dimensions (:func:`~mapmatch_soccer_field.field.load_field`).
    cache : MapCache or None, keyword-only
        Where the field's grids are cached on disk (None: built every time).
    extractor : mapping, path or None, keyword-only
        Line extractor options (:func:`~mapmatch_soccer_field.extract.describe_options`) as a
        mapping or a TOML / JSON file of them, over the preset's.
    range_m : float or None, keyword-only
        How far from the camera line pixels are used, metres (the rectifier's range and the
        search's radius; the extractor tests rows half a metre beyond). None: the preset's
        4.5 m (the paper's), or for the default preset :func:`camera_range_m`.
    attitude_lattice_deg : float or None, keyword-only
        Spacing of the attitudes (Δtilt, Δroll: a lattice around camera.json's, the preset's
        rings of it) at which a frame without an attitude reading gets its second looks,
        degrees in [0, 10]; 0: one second look only, for an unsure search. None: the preset's
        (1°, 2 rings), for a camera that looks nearly level (:func:`axis_shift_m_per_deg` at
        least ``level_camera_m_per_deg``, 0.25 m), else 0.
    swarm_patience : int or None, keyword-only
        The ``pso`` optimiser stops after this many rounds on the real objective without a
        better best (0: never; None: the preset's, never). Fewer evaluations, but fewer of the
        rival peaks the confidence weighs are found.
    heading_fit_points : int or None, keyword-only
        The line heading's robust fit reads at most this many points (None: the preset's,
        1500; :class:`~mapmatch.heading.HoughHeading`'s ``fit_points``).
    levelling_theta_deg : float or None, keyword-only
        Angle step of the levelling's Hough transform, degrees (None: the preset's, 0.5°;
        :class:`~mapmatch.levelling.LineLevelling`'s ``hough_theta_deg``).
    **extractor_options
        Line extractor options one by one, over ``extractor``'s (the paper preset takes
        them too: they then replace its colour test's thresholds).

    Raises
    ------
    PluginError
        On an unknown preset.
    MapmatchError
        On an unknown extractor option or a value outside its declaration, or a bad field.
    """
    if preset not in PRESETS:
        raise PluginError(f"unknown preset '{preset}'; valid: {', '.join(PRESETS)}")
    p = PRESETS[preset]
    user = {**extractor_file(extractor), **extractor_options}
    if user:
        p = {**p, "extractor": {**p["extractor"], **user}}
    model = field_model(field)
    reach = _range(camera, range_m, p)
    p = _level_camera(camera, attitude_lattice_deg, p)
    p = _search_options(p, optimiser, swarm_patience, heading_fit_points, levelling_theta_deg)
    if reach != _PAPER_RANGE_M:
        p = {**p, "settings": {**p["settings"], "radius_m": reach},
             "extractor": {**p["extractor"], "run_range_m": reach + 0.5} if p["extractor"].get("between_green")
             else p["extractor"]}
    return Matcher(
        camera=camera,
        map_source=FieldMap(model, **p["map"]),
        extractor=_extractor(camera, p),
        tracking_extractor=_tracking_extractor(camera, p),
        rectifier=GroundRectifier(max_range_m=reach, **p["rectifier"]),
        heading=HoughHeading(symmetry_deg=90.0, radius_m=reach, **p["heading"]),  # the lines meet at right angles
        optimiser=make_optimiser(**p["optimisers"].get(optimiser, {})),
        settings=MatchSettings(**p["settings"]),
        levelling=None if p["levelling"] is None else LineLevelling(**p["levelling"]),
        calibration=PAPER_CALIBRATION if preset == "paper" else CALIBRATION,
        cache=cache,
    )


_PAPER_RANGE_M = 4.5


def _search_options(preset: dict[str, Any], optimiser: str, patience: int | None,
                    fit_points: int | None, theta_deg: float | None) -> dict[str, Any]:
    """The preset with the caller's ``swarm_patience``, ``heading_fit_points`` and
    ``levelling_theta_deg`` (None: kept).

    Raises
    ------
    MapmatchError
        On a patience that is not a non-negative integer, or one given to another optimiser
        than ``pso``; on a Hough step for a preset without levelling.
    """
    if patience is not None:
        check_value("soccer_field", "swarm_patience", patience,
                    Param(int, low=0, high=10_000, doc="rounds without a better best before the swarm stops"))
        if optimiser != "pso":
            raise MapmatchError(f"swarm_patience applies to the pso optimiser, not {optimiser!r}")
        opts = dict(preset["optimisers"].get("pso", {}))
        opts["patience"] = int(patience) or None
        preset = {**preset, "optimisers": {**preset["optimisers"], "pso": opts}}
    if fit_points is not None:
        preset = {**preset, "heading": {**preset["heading"], "fit_points": fit_points}}
    if theta_deg is not None:
        if preset["levelling"] is None:
            raise MapmatchError("levelling_theta_deg: this preset does not level the camera")
        preset = {**preset, "levelling": {**preset["levelling"], "hough_theta_deg": theta_deg}}
    return preset


def camera_range_m(camera: Camera) -> float:
    """How far a camera's line pixels are used, metres: the paper's 4.5 m for the bench's
    camera (0.6 m high, fy 320), farther for one that resolves far lines as well there.

    A row of pixels spans ``d² / (h · fy)`` of ground at distance ``d``; the range keeps that
    span at the bench camera's at 4.5 m: ``4.5 · √(h · fy / 192)``, never below 4.5 m and at
    most 8 m. A NAO's top camera (0.45 m, fy 598) reaches 5.3 m.
    """
    return float(min(8.0, _PAPER_RANGE_M * max(1.0, math.sqrt(camera.height_m * camera.fy / 192.0))))


def axis_shift_m_per_deg(camera: Camera) -> float:
    """How far one degree of tilt moves the ground point of the camera's optical axis, metres
    (``(h² + d²) / h`` per radian, ``d = h / tan(tilt)``; infinite for a camera looking at
    or above the horizon). A NAO's top camera (0.45 m, 5° down): 1.03 m; the bench's default
    camera (0.6 m, 30° down): 0.04 m."""
    tilt = math.radians(camera.tilt_deg)
    if tilt <= 0.0:
        return math.inf
    d = camera.height_m / math.tan(tilt)
    return float(tilt_sensitivity_m_per_deg(np.array([[d, 0.0]]), camera.height_m)[0])


def _level_camera(camera: Camera, lattice_deg: float | None, preset: dict[str, Any]) -> dict[str, Any]:
    """``preset`` with its ``level_camera`` settings for a camera that looks nearly level, or
    with the lattice ``lattice_deg`` asked for (0: none)."""
    if lattice_deg is not None:
        if isinstance(lattice_deg, bool) or not isinstance(lattice_deg, (int, float)) or not 0.0 <= lattice_deg <= 10.0:
            raise MapmatchError(f"attitude_lattice_deg must be a number of degrees in [0, 10], got {lattice_deg!r}")
        if lattice_deg == 0.0:
            return preset
        level = {**preset.get("level_camera", {}), "retry_attitude_lattice_deg": float(lattice_deg)}
        return {**preset, "settings": {**preset["settings"], **level}}
    limit = preset.get("level_camera_m_per_deg")
    if limit is None or axis_shift_m_per_deg(camera) < limit:
        return preset
    return {**preset, "settings": {**preset["settings"], **preset["level_camera"]}}


def _range(camera: Camera, range_m: float | None, preset: dict[str, Any]) -> float:
    if range_m is not None:
        if isinstance(range_m, bool) or not isinstance(range_m, (int, float)) or not 1.0 <= range_m <= 20.0:
            raise MapmatchError(f"range_m must be a number of metres in [1, 20], got {range_m!r}")
        return float(range_m)
    return camera_range_m(camera) if preset.get("camera_range") else _PAPER_RANGE_M


def _extractor(camera: Camera, preset: dict[str, Any], *, tracking: bool = False) -> LineExtractor:
    """The preset's extractor: the paper's colour test, or with ``between_green`` the plugin's
    line test for ``camera`` (the preset's other extractor options go to it, and for the
    tracked frames' look those of ``tracking_extractor`` over them)."""
    opts = dict(preset["extractor"])
    if tracking:
        opts.update(preset.get("tracking_extractor", {}))
    if not opts.pop("between_green", False):
        return LineExtractor(**opts)
    return LineExtractor.for_camera(camera, **opts)


def _tracking_extractor(camera: Camera, preset: dict[str, Any]) -> Downsampled | None:
    """The preset's extractor on the shrunk image for tracked frames (None when the preset
    has none, the image size is not a multiple of the factor, or the shrunk image would be
    narrower than the preset's ``tracking_min_width``)."""
    k = preset.get("tracking_downsample")
    if not k or camera.width % k or camera.height % k or camera.width // k < preset.get("tracking_min_width", 0):
        return None
    # pixel sizes count pixels of the image the extractor sees: the shrunk one's are k times fewer
    px = {n for n, spec in fields_of(LineExtractor).items() if spec.unit == "px"}
    small = {**preset, "extractor": {key: (max(1, round(v / k)) if isinstance(v, int) else v / k)
                                          if key in px and isinstance(v, (int, float)) and v and key != "run_step"
                                          else v for key, v in preset["extractor"].items()}}
    return Downsampled(_extractor(camera.scaled(k), small, tracking=True), factor=k)


def extractor_file(spec: Any) -> dict[str, Any]:
    """Line extractor options from a mapping or a TOML / JSON file of them (None: none).

    Raises
    ------
    MapmatchError
        When the file cannot be read or parsed, or it does not hold a table.
    """
    if spec is None:
        return {}
    if isinstance(spec, dict):
        data = dict(spec)
    elif not isinstance(spec, (str, os.PathLike)):
        raise MapmatchError(f"extractor must be a table of options or the path of a TOML / JSON file of them, "
                            f"got {type(spec).__name__}")
    else:
        path = Path(spec)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise MapmatchError(f"cannot read extractor options {str(spec)!r}: {exc}") from None
        data = parse_table(text, json_format=path.suffix.lower() == ".json", what=f"extractor options {path}")
        if not isinstance(data, dict):
            raise MapmatchError(f"extractor options {path} must hold a table of options")
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}


def render(camera: Any, *, x: float, y: float, heading_deg: float, rng: Any = None,
           field: Any = "spl", extractor: Any = None, **scene: Any) -> np.ndarray:
    """Render a camera frame of the field (BGR uint8); ``scene`` options go to
    :class:`~mapmatch_soccer_field.sim.Scene` (the locator's extractor options, which the
    command line passes to every command alike, are not the renderer's and are left out)."""
    from .sim import Scene, render_frame

    scene = {k: v for k, v in scene.items() if k not in _EXTRACTOR_OPTIONS}
    return render_frame(field_model(field), load_camera(camera), x=x, y=y, heading_deg=heading_deg,
                        scene=Scene(**scene) if scene else None, rng=rng)


SAMPLE_POSE = (1.85, -1.10, 35.0)
SAMPLE_PRIOR_ERROR_DEG = 8.0


def sample(*, rng: Any = 0, field: Any = "spl", **options: Any) -> SampleFrame:
    """The built-in demo frame: a fixed pose with a compass prior 8° off (``options``, the
    locator's, are handed on to it)."""
    cam = default_camera()
    x, y, h = SAMPLE_POSE

    def build() -> dict[str, np.ndarray]:
        return {"image": render(cam, x=x, y=y, heading_deg=h, rng=rng, field=field)}

    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and isinstance(field, str):
        # the same seed renders the same frame: keep it with the cached maps, so the
        # README's one-shot demo does not spend a second rendering it again
        here = Path(__file__).parent
        code = [__file__, str(here / "field.py"), *(str(f) for f in sorted((here / "sim").glob("*.py")))]
        img = MapCache(quiet=True).arrays({"demo_frame": "soccer_field", "pose": [x, y, h], "rng": int(rng), "field": field},
                                build, code=code)["image"]
    else:
        img = build()["image"]
    return SampleFrame(img, cam, x, y, h, h + SAMPLE_PRIOR_ERROR_DEG, {"field": field, **options})


def _bench(argv: list[str]) -> int:
    """``mapmatch bench --plugin soccer_field ARGV``; imported only when a bench runs."""
    from .bench import main

    return main(argv)


_EXTRACTOR_OPTIONS = {n for n in fields_of(LineExtractor) if n != "runs"} | {"extractor"}

# the plugin's options (Locator keywords, -O KEY=VALUE): the field, and every declared option of
# the line extractor with its unit and valid values
OPTIONS: dict[str, str] = {
    "field": "field model: spl (today's 9 × 6 m, default), spl2013 (6 × 4 m), kidsize, or a field.toml / .json",
    "extractor": "line extractor options: a TOML / JSON file (or a mapping) of the options below",
    "attitude_lattice_deg": "spacing of the attitudes around camera.json's (a 5 × 5 lattice, its outer ring only "
                            "while no look fits) at which a frame without an attitude reading gets second looks, "
                            "deg in [0, 10] (0: one second look for an unsure search; default: 1 for a camera "
                            "looking nearly level, whose optical axis meets the ground where 1° of tilt moves it "
                            "0.25 m or more, else 0)",
    "swarm_patience": "the pso optimiser stops after this many rounds on the real objective without a better "
                      "best, an integer in [0, 10000] (0 and the presets: never; fewer evaluations, fewer rival "
                      "peaks found for the confidence)",
    "heading_fit_points": "the line heading's robust fit reads at most this many points, an integer in "
                          "[5, 1000000] (presets: 1500)",
    "levelling_theta_deg": "angle step of the levelling's Hough transform, deg in [0.05, 10] (default preset: "
                           "0.5; the paper preset does not level)",
    "range_m": "how far from the camera line pixels are used, m in [1, 20] (default: 4.5, farther for a camera "
               "that resolves far lines well: 4.5·√(height·fy / 192), at most 8)",
    **{d["name"]: f"line extractor: {d['doc']} ({d['valid']}; preset default {d['default']!r})"
       for d in describe(LineExtractor)},
}


@hookimpl
def mapmatch_maps():
    yield MapPlugin(
        name="soccer_field",
        summary="RoboCup field lines (SPL / KidSize), the paper's method",
        matcher=build_matcher,
        default_camera=default_camera,
        render=render,
        sample=sample,
        presets=tuple(PRESETS),
        options=OPTIONS,
        bench=_bench,
        tracker=TRACKER,
        map_cache=True,
    )
