"""Helpers for tests of mapmatch and of map plugins: the conventions' worked camera, the
shared data folder, and a small synthetic map plugin that needs nothing installed.

The synthetic plugin ``lines`` is a floor of light-grey carpet with white tape lines
(:data:`DEMO_SEGMENTS`: rooms of an 8 × 6 m floor, no symmetry), a camera that sees them,
and a plain renderer of that floor. It exercises the whole core — locate, trace, track,
the CLI — without the soccer or aerial plugin::

    from mapmatch import Locator
    from mapmatch.plugins import make_registry
    from mapmatch.testing import lines_plugin

    reg = make_registry(entry_points=False, plugins=[lines_plugin()])
    loc = Locator("lines", registry=reg)
"""

from __future__ import annotations

import os
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from .contracts import FeaturePixels
from .errors import NoFeaturesError
from .features import GroundRectifier
from .geometry import Camera, load_camera
from .grid import MapGrid
from .heading import HoughHeading
from .matcher import Matcher, MatchSettings
from .plugins import MapPlugin, SampleFrame, hookimpl

__all__ = ["WORKED_CAMERA", "shared_data", "DEMO_SEGMENTS", "LINES_CAMERA", "LineMap", "TapeExtractor",
           "render_lines", "lines_plugin", "camera_file"]

# The example camera of ``conventions.md`` (its worked projection values).
WORKED_CAMERA = {
    "width": 640, "height": 480, "fx": 320.0, "fy": 320.0, "cx": 319.5, "cy": 239.5,
    "height_m": 0.6, "tilt_deg": 30.0,
}


def shared_data(start: str | os.PathLike[str] | None = None) -> Path:
    """``shared/data`` beside the repository (``$MAPMATCH_DATA`` when set).

    Parameters
    ----------
    start : path, optional
        A file inside the repository (a test module's ``__file__``); the folder is looked
        for beside each of its parents. Default: this module.

    Returns
    -------
    Path
        The folder (it may not exist: tests skip with a reason then).
    """
    env = os.environ.get("MAPMATCH_DATA")
    if env:
        return Path(env)
    here = Path(start if start is not None else __file__).resolve()
    for parent in here.parents:
        cand = parent / "shared" / "data"
        if cand.is_dir():
            return cand
    return here.parents[-1] / "shared" / "data"


# Tape lines of the synthetic floor, ``(x0, y0, x1, y1)`` metres: the outer walls of an
# 8 × 6 m floor, rooms, a corridor, boxes, corners and stubs (no rotation maps it onto itself).
DEMO_SEGMENTS = np.array([
    [0.0, 0.0, 8.0, 0.0], [8.0, 0.0, 8.0, 6.0], [8.0, 6.0, 0.0, 6.0], [0.0, 6.0, 0.0, 0.0],
    [3.0, 6.0, 3.0, 3.5], [0.0, 3.5, 5.0, 3.5], [5.5, 1.0, 7.0, 1.0], [7.0, 1.0, 7.0, 2.5],
    [7.0, 2.5, 5.5, 2.5], [5.5, 2.5, 5.5, 1.0], [6.0, 3.5, 6.0, 6.0], [1.5, 0.0, 1.5, 1.2],
    [1.0, 1.8, 2.5, 1.8], [2.5, 1.8, 2.5, 2.6], [3.5, 0.0, 4.5, 1.5], [4.5, 1.5, 4.5, 2.5],
    [1.0, 4.5, 2.0, 4.5], [2.0, 4.5, 2.0, 5.2], [4.0, 4.2, 5.2, 4.2], [5.2, 4.2, 5.2, 5.4], [6.8, 4.2, 8.0, 4.2],
    [0.6, 2.6, 0.6, 3.0], [3.6, 2.4, 4.0, 2.4], [6.5, 5.2, 7.2, 5.2],
])

# A camera 0.8 m above the floor looking 35° down (320 × 240, fx = 200).
LINES_CAMERA = {"width": 320, "height": 240, "fx": 200.0, "fy": 200.0, "cx": 159.5, "cy": 119.5,
                "height_m": 0.8, "tilt_deg": 35.0, "roll_deg": 0.0}


@dataclass(frozen=True)
class LineMap:
    """A map of tape lines (``segments`` in metres, ``width_m`` wide) on a rectangular floor.

    Parameters
    ----------
    segments : tuple of (x0, y0, x1, y1)
        Each line's centre, metres.
    cell_m : float
        Grid cell, metres.
    width_m : float
        Width of the tape, metres.
    margin_m : float
        Floor beyond the lines' extent, metres.
    """

    segments: tuple[tuple[float, float, float, float], ...] = tuple(map(tuple, DEMO_SEGMENTS.tolist()))
    cell_m: float = 0.05
    width_m: float = 0.05
    margin_m: float = 0.5

    def grid(self) -> MapGrid:
        """The grid: cells whose centre lies within half the tape's width (plus half a cell,
        so that a line along a cell edge marks the cells on both sides) of a line."""
        seg = np.asarray(self.segments, float)
        lo = seg.reshape(-1, 2).min(axis=0) - self.margin_m
        hi = seg.reshape(-1, 2).max(axis=0) + self.margin_m
        cols, rows = (int(np.ceil(v)) for v in (hi - lo) / self.cell_m)
        cc, rr = np.meshgrid(np.arange(cols), np.arange(rows))
        xy = np.column_stack([cc.ravel(), rr.ravel()]).astype(float)
        xy = lo + (xy + 0.5) * self.cell_m
        d = segment_distance(xy, seg).reshape(rows, cols)
        lines = d <= self.width_m / 2 + self.cell_m / 2
        return MapGrid.from_features(lines, cell_m=self.cell_m, origin=(float(lo[0]), float(lo[1])),
                                     meta={"map": "lines"})

    def at_resolution(self, cell_m: float) -> LineMap:
        """The same lines on cells of ``cell_m`` metres."""
        return LineMap(self.segments, cell_m, self.width_m, self.margin_m)


def camera_file(folder: str | os.PathLike[str], plugin: str = "soccer_field") -> str:
    """Write ``plugin``'s default camera as a ``camera.json`` in a ``cameras`` folder inside
    ``folder`` (a stream of ``folder`` does not read it); its path.

    The command line takes a user's images only with a ``--camera``: tests of it that use
    the plugin's own frames pass this file.
    """
    import json

    from .plugins import make_registry

    cam = make_registry().map(plugin).default_camera()
    path = Path(folder) / "cameras" / f"{plugin}-camera.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(load_camera(cam).to_dict()), encoding="utf-8")
    return str(path)


def segment_distance(p: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance (metres) of each point (n, 2) from the nearest segment (k, 4)."""
    a, b = segments[:, None, :2], segments[:, None, 2:]
    ab = b - a
    t = np.clip(np.sum((p[None] - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-12), 0.0, 1.0)
    near = a + t[..., None] * ab
    return np.min(np.hypot(*(p[None] - near).transpose(2, 0, 1)), axis=0)


@dataclass(frozen=True)
class TapeExtractor:
    """Pixels clearly brighter than the floor (the image's median grey)."""

    delta: int = 50

    def extract(self, image: np.ndarray) -> FeaturePixels:
        """Tape pixels of a BGR image, shape (height, width, 3)."""
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        mask = grey > float(np.median(grey)) + self.delta
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            raise NoFeaturesError("no tape pixels in the image")
        return FeaturePixels(np.column_stack([cols, rows]).astype(float), mask)


def render_lines(camera: Any, *, x: float, y: float, heading_deg: float, rng: Any = None,
                 segments: np.ndarray = DEMO_SEGMENTS, width_m: float = 0.05, noise: float = 4.0) -> np.ndarray:
    """The camera's view of the tape floor (BGR uint8): tape 230, floor 110, above the horizon 40.

    Follows ``conventions.md`` independently of any matcher: each pixel's ray meets z = 0.
    """
    cam = load_camera(camera)
    vv, uu = np.mgrid[0:cam.height, 0:cam.width]
    uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    ground, ok = cam.pixels_to_ground(uv, heading_deg=heading_deg)
    grey = np.full(len(uv), 40.0)
    d = segment_distance(ground[ok] + [x, y], np.asarray(segments, float))
    grey[ok] = np.where(d <= width_m / 2, 230.0, 110.0)
    grey += np.random.default_rng(rng).normal(0.0, noise, grey.shape)
    img = np.clip(grey, 0, 255).astype(np.uint8).reshape(cam.height, cam.width)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _matcher(camera: Camera, *, preset: str = "default", optimiser: str = "pso",
             make_optimiser: Callable[..., Any]) -> Matcher:
    return Matcher(
        camera=camera, map_source=LineMap(), extractor=TapeExtractor(),
        rectifier=GroundRectifier(max_range_m=4.0), heading=HoughHeading(min_length_px=20, symmetry_deg=90.0),
        optimiser=make_optimiser(boundary="reflect"),
        settings=MatchSettings(hypotheses=2, refine=True, refine_method="least_squares", refine_cell_m=0.02,
                               max_points=1500, radius_m=4.0, refine_scales_m=(0.1, 0.03)),
    )


SAMPLE_POSE = (2.2, 1.6, 30.0)


def _sample(*, rng: Any = 0) -> SampleFrame:
    cam = Camera.from_dict(LINES_CAMERA)
    x, y, h = SAMPLE_POSE
    return SampleFrame(render_lines(cam, x=x, y=y, heading_deg=h, rng=rng), cam, x, y, h, h + 5.0)


def lines_plugin(name: str = "lines") -> Any:
    """A plugin object (for ``make_registry(plugins=[...])``) providing the synthetic map."""

    @hookimpl
    def mapmatch_maps():
        yield MapPlugin(name=name, summary="synthetic tape lines on a floor (tests)", matcher=_matcher,
                        default_camera=lambda: Camera.from_dict(LINES_CAMERA), render=render_lines, sample=_sample)

    return types.SimpleNamespace(mapmatch_maps=mapmatch_maps)
