"""The ``soccer_field`` map plugin: the paper's pipeline on a RoboCup field."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from mapmatch.cache import MapCache
from mapmatch.geometry import Camera, load_camera
from mapmatch.features import Downsampled
from mapmatch.errors import PluginError
from mapmatch.heading import HoughHeading
from mapmatch.levelling import LineLevelling
from mapmatch.matcher import Matcher, MatchSettings
from mapmatch.plugins import MapPlugin, SampleFrame, hookimpl
from mapmatch.features import GroundRectifier

from .extract import LineExtractor
from .field import field_model
from .mapsource import FieldMap
from .tuning import CALIBRATION, PAPER_CALIBRATION, TRACKER

__all__ = ["build_matcher", "default_camera", "render", "sample", "PRESETS"]

# Each preset: map, rectifier, heading and search settings, and options per optimiser.
PRESETS: dict[str, dict[str, Any]] = {
    "default": {
        "map": {"search_margin_m": 0.3, "goal_frame": True},
        # a block of carpet far brighter than the image's (seen through a goal's net, a sunlit
        # patch) is judged against itself: its brightest texture is not paint
        "extractor": {"between_green": True, "carpet_blocks": 16},
        "rectifier": {"max_feature_width_m": 0.15},
        "heading": {"fit": True, "min_length_px": 20},
        "levelling": {},  # LineLevelling's defaults: the field's lines meet at right angles
        "tracking_downsample": 2,  # tracked frames: the extractor on the half-size image
        # ... with these of the extractor's options changed: a polish from the predicted pose
        # gains nothing from the per-block carpet
        "tracking_extractor": {"carpet_blocks": None},
        "settings": {"mode": "nearest", "refine": True, "heading_sweep_deg": 20.0, "heading_step_deg": 2.0,
                     "attitude_tolerance_m": 0.15, "hypotheses": 3, "hypothesis_separation_m": 0.5,
                     "refine_method": "least_squares", "refine_scales_m": (0.15, 0.04),
                     "refine_heading_deg": 8.0, "refine_rounds": 6, "refine_drop": 0.1,
                     "refine_points": 200, "coverage_weight": 0.5, "coverage_spacing_m": 0.15,
                     "coarse_max_d": 30.0, "refine_cell_m": 0.01,
                     "retry_below": 0.9, "retry_attitude_deg": (1.5, 0.0), "retry_swarm": (25, 12),
                     "attitude_weight": 0.05},
        "optimisers": {"pso": {"boundary": "reflect", "coarse_iterations": 11, "iterations": 29, "neighbours": 5,
                                "init": "latin"}},
    },
    "paper": {
        "map": {"search_margin_m": 0.0},
        "extractor": {},
        "rectifier": {},
        "heading": {},
        "levelling": None,
        "tracking_downsample": None,
        "tracking_extractor": {},
        "settings": {"mode": "nearest"},
        "optimisers": {},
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
    field: str = "spl",
    cache: MapCache | None = None,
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
    field : {"spl", "kidsize"}, keyword-only
        Field model.
    cache : MapCache or None, keyword-only
        Where the field's grids are cached on disk (None: built every time).
    """
    if preset not in PRESETS:
        raise PluginError(f"unknown preset '{preset}'; valid: {', '.join(PRESETS)}")
    p = PRESETS[preset]
    model = field_model(field)
    return Matcher(
        camera=camera,
        map_source=FieldMap(model, **p["map"]),
        extractor=_extractor(camera, p),
        tracking_extractor=_tracking_extractor(camera, p),
        rectifier=GroundRectifier(max_range_m=4.5, **p["rectifier"]),
        heading=HoughHeading(symmetry_deg=90.0, **p["heading"]),  # the field's lines meet at right angles
        optimiser=make_optimiser(**p["optimisers"].get(optimiser, {})),
        settings=MatchSettings(**p["settings"]),
        levelling=None if p["levelling"] is None else LineLevelling(**p["levelling"]),
        calibration=PAPER_CALIBRATION if preset == "paper" else CALIBRATION,
        cache=cache,
    )


def _extractor(camera: Camera, preset: dict[str, Any], *, tracking: bool = False) -> LineExtractor:
    """The preset's extractor: the paper's colour test, or with ``between_green`` the plugin's
    line test for ``camera`` (the preset's other extractor options go to it, and for the
    tracked frames' look those of ``tracking_extractor`` over them)."""
    opts = dict(preset["extractor"])
    if tracking:
        opts.update(preset.get("tracking_extractor", {}))
    if not opts.pop("between_green", False):
        return LineExtractor()
    return LineExtractor.for_camera(camera, **opts)


def _tracking_extractor(camera: Camera, preset: dict[str, Any]) -> Downsampled | None:
    """The preset's extractor on the shrunk image for tracked frames (None when the preset
    has none or the image size is not a multiple of the factor)."""
    k = preset.get("tracking_downsample")
    if not k or camera.width % k or camera.height % k:
        return None
    return Downsampled(_extractor(camera.scaled(k), preset, tracking=True), factor=k)


def render(camera: Any, *, x: float, y: float, heading_deg: float, rng: Any = None,
           field: str = "spl", **scene: Any) -> np.ndarray:
    """Render a camera frame of the field (BGR uint8); ``scene`` options go to
    :class:`~mapmatch_soccer_field.sim.Scene`."""
    from .sim import Scene, render_frame

    return render_frame(field_model(field), load_camera(camera), x=x, y=y, heading_deg=heading_deg,
                        scene=Scene(**scene) if scene else None, rng=rng)


SAMPLE_POSE = (1.85, -1.10, 35.0)
SAMPLE_PRIOR_ERROR_DEG = 8.0


def sample(*, rng: Any = 0, field: str = "spl") -> SampleFrame:
    """The built-in demo frame: a fixed pose with a compass prior 8° off."""
    cam = default_camera()
    x, y, h = SAMPLE_POSE

    def build() -> dict[str, np.ndarray]:
        return {"image": render(cam, x=x, y=y, heading_deg=h, rng=rng, field=field)}

    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        # the same seed renders the same frame: keep it with the cached maps, so the
        # README's one-shot demo does not spend a second rendering it again
        here = Path(__file__).parent
        code = [__file__, str(here / "field.py"), *(str(f) for f in sorted((here / "sim").glob("*.py")))]
        img = MapCache(quiet=True).arrays({"demo_frame": "soccer_field", "pose": [x, y, h], "rng": int(rng), "field": field},
                                build, code=code)["image"]
    else:
        img = build()["image"]
    return SampleFrame(img, cam, x, y, h, h + SAMPLE_PRIOR_ERROR_DEG, {"field": field})


def _bench(argv: list[str]) -> int:
    """``mapmatch bench --plugin soccer_field ARGV``; imported only when a bench runs."""
    from .bench import main

    return main(argv)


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
        options={"field": "field model: spl (default) or kidsize"},
        bench=_bench,
        tracker=TRACKER,
        map_cache=True,
    )
