"""A third mapmatch map plugin, built in ``docs/writing-a-plugin.md``: a line map from a PNG.

The map is a picture of dark lines on a light floor (a warehouse's floor tape, a floor
plan's walls painted as lines): one pixel = one ``cell_m`` square. The camera sees the
same dark lines on the light floor. ``tests/test_tutorial.py`` runs this file.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from mapmatch.geometry import Camera, load_camera
from mapmatch.errors import MapError, NoFeaturesError
from mapmatch.grid import MapGrid
from mapmatch.heading import HoughHeading
from mapmatch.imageio import read_image
from mapmatch.contracts import FeaturePixels
from mapmatch.matcher import Matcher, MatchSettings
from mapmatch.plugins import MapPlugin, hookimpl
from mapmatch.features import GroundRectifier

CAMERA = {"width": 320, "height": 240, "fx": 200.0, "fy": 200.0, "cx": 159.5, "cy": 119.5,
          "height_m": 1.0, "tilt_deg": 40.0}


# --- 1. the map source: PNG → feature raster → MapGrid (eq. 8) -------------------------
@dataclass(frozen=True)
class PngLineMap:
    """Dark pixels of a PNG are the map's features; row 0 is the far (+y) edge.

    Parameters
    ----------
    path : str or Path
        The PNG.
    cell_m : float
        Size of one pixel on the ground, metres.
    threshold : int
        Grey level (0–255) below which a pixel is a line.
    """

    path: str | Path
    cell_m: float = 0.05
    threshold: int = 128

    def grid(self) -> MapGrid:
        return self._grid

    @cached_property
    def _grid(self) -> MapGrid:  # built once, however many locates follow
        img = read_image(self.path)
        grey = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        lines = np.flipud(grey < self.threshold)  # MapGrid rows grow with +y
        if not lines.any():
            raise MapError(f"{self.path}: no pixel darker than {self.threshold}")
        return MapGrid.from_features(lines, cell_m=self.cell_m, origin=(0.0, 0.0),
                                     meta={"map": "floorplan", "path": str(self.path)})


# --- 2. the feature extractor: image → pixels of dark lines ----------------------------
@dataclass(frozen=True)
class DarkLineExtractor:
    """Pixels clearly darker than the floor around them (the floor's median grey)."""

    delta: int = 60

    def extract(self, image: np.ndarray) -> FeaturePixels:
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        floor = float(np.median(grey))
        mask = grey < floor - self.delta
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            raise NoFeaturesError("no dark line pixels in the image")
        return FeaturePixels(np.column_stack([cols, rows]).astype(float), mask)


# --- 3. the matcher: compose map, extractor, rectifier, heading, optimiser -------------
def build_matcher(camera: Camera, *, preset: str = "default", optimiser: str = "pso",
                  make_optimiser: Callable[..., Any], map: str, cell_m: float = 0.05) -> Matcher:
    """A matcher for a PNG line map (the ``matcher`` of the :class:`MapPlugin`)."""
    return Matcher(
        camera=camera,
        map_source=PngLineMap(map, cell_m=cell_m),
        extractor=DarkLineExtractor(),
        rectifier=GroundRectifier(max_range_m=4.0),  # the core's IPM, as is
        heading=HoughHeading(min_length_px=20, symmetry_deg=90.0),  # walls meet at 90°
        optimiser=make_optimiser(boundary="reflect"),
        settings=MatchSettings(hypotheses=2, refine=True, max_points=1500, radius_m=4.0),
    )


# --- 4. a renderer, so that the plugin can be tested without a camera ------------------
def render(camera: Any, *, x: float, y: float, heading_deg: float, rng: Any = None,
           map: str, cell_m: float = 0.05) -> np.ndarray:
    """The camera's view of the PNG floor (BGR uint8), with sensor noise from ``rng``."""
    cam = load_camera(camera)
    grid = PngLineMap(map, cell_m=cell_m).grid()
    vv, uu = np.mgrid[0:cam.height, 0:cam.width]
    uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    ground, ok = cam.pixels_to_ground(uv, heading_deg=heading_deg)
    cr = np.rint(grid.world_to_cell(ground[ok] + [x, y])).astype(np.int64)
    rows, cols = grid.shape
    inside = (cr[:, 0] >= 0) & (cr[:, 0] < cols) & (cr[:, 1] >= 0) & (cr[:, 1] < rows)
    line = np.zeros(len(cr), bool)
    line[inside] = grid.features[cr[inside, 1], cr[inside, 0]]
    grey = np.full(len(uv), 90.0)  # the wall above the horizon
    grey[ok] = np.where(line, 40.0, 200.0)
    grey += np.random.default_rng(rng).normal(0.0, 4.0, grey.shape)
    img = np.clip(grey, 0, 255).astype(np.uint8).reshape(cam.height, cam.width)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def draw_demo_plan(path: str | Path) -> Path:
    """Write a 10 × 8 m demo plan at 5 cm (200 × 160 px): rooms, a corridor, no symmetry."""
    img = np.full((160, 200), 255, np.uint8)
    cv2.rectangle(img, (0, 0), (199, 159), 0, 2)          # outer walls
    cv2.line(img, (70, 0), (70, 100), 0, 2)               # a room on the left
    cv2.line(img, (0, 100), (120, 100), 0, 2)             # the corridor's wall
    cv2.rectangle(img, (130, 20), (180, 60), 0, 2)        # a store room
    cv2.line(img, (150, 100), (150, 159), 0, 2)           # a short wall
    cv2.circle(img, (40, 130), 12, 0, 2)                  # a round pillar
    cv2.imwrite(str(path), img)
    return Path(path)


# --- 5. the registration: one hook ------------------------------------------------------
@hookimpl
def mapmatch_maps():
    yield MapPlugin(
        name="floorplan",
        summary="dark lines of a PNG floor plan (tutorial plugin)",
        matcher=build_matcher,
        default_camera=lambda: Camera.from_dict(CAMERA),
        render=render,
        options={"map": "PNG of dark lines on white", "cell_m": "metres per pixel (default 0.05)"},
    )
