"""A procedural orthophoto-like demo map: fields, a road grid, farm tracks and lakes.

Two *seasons* of one layout share the roads, field boundaries and lake shapes but
differ in crop colours, lake colour (dark one summer, green the next: contrast reverses),
lake size and lighting — the kind of change real epochs show, so the built-in demo
matches one season's view against the other season's map.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from ..georef import GeoRaster
from ..mapframe import MapFrame

__all__ = ["demo_map", "DEMO_CRS", "DEMO_ORIGIN"]

DEMO_CRS = "EPSG:26914"  # NAD83 / UTM 14N, the NAIP area's zone (North Dakota)
DEMO_ORIGIN = (480_000.0, 5_210_000.0)  # west, north edge, metres
_SIZE = (720, 900)  # rows, cols at 5 m: 4.5 × 3.6 km


def demo_map(*, season: int = 0, layout_seed: int = 7, cell_m: float = 5.0) -> GeoRaster:
    """The demo orthophoto.

    Parameters
    ----------
    season : int, keyword-only
        Which summer (0, 1, ...): colours, lake levels and lighting change, layout does not.
    layout_seed : int, keyword-only
        Seed of the layout (roads, fields, lakes).
    cell_m : float, keyword-only
        Pixel size, metres (the layout is defined in metres).

    Returns
    -------
    GeoRaster
        R, G, B bands (0–255) in EPSG:26914.
    """
    from pyproj import CRS

    lay = np.random.default_rng(layout_seed)
    sea = np.random.default_rng([layout_seed, 1000 + season])
    rows, cols = (int(round(n * 5.0 / cell_m)) for n in _SIZE)
    img = _fields(lay, sea, rows, cols, cell_m)
    _lakes(lay, sea, img, cell_m, season)
    _roads(lay, img, cell_m)
    img = _lighting(sea, img)
    data = np.clip(img, 0, 255).astype(np.uint8)
    valid = np.ones((rows, cols), bool)
    crs = CRS.from_user_input(DEMO_CRS)
    frame = MapFrame("map", crs, crs, "map CRS (EPSG:26914, projected, metres)")
    return GeoRaster(data, valid, float(cell_m), DEMO_ORIGIN[0], DEMO_ORIGIN[1], frame, f"demo(season={season})",
                     {"bands": [1, 2, 3], "frame": frame.reason, "native_cell_m": float(cell_m)})


_CROPS = np.array([[96, 128, 60], [120, 150, 70], [170, 160, 110], [190, 175, 130], [80, 110, 55],
                   [150, 120, 85], [110, 140, 90], [200, 190, 150]], float)


def _fields(lay, sea, rows: int, cols: int, cell: float) -> np.ndarray:
    """Quarter-section fields split at random, each a crop colour with row texture."""
    img = np.zeros((rows, cols, 3), np.float32)
    step = 800.0 / cell  # quarter sections of 800 m
    yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float32)
    for r0 in np.arange(0, rows, step):
        for c0 in np.arange(0, cols, step):
            for (a0, a1, b0, b1) in _split(lay, r0, min(r0 + step, rows), c0, min(c0 + step, cols)):
                colour = _CROPS[sea.integers(len(_CROPS))] + sea.normal(0, 8, 3)
                ang = lay.uniform(0, np.pi)
                period = sea.uniform(2.5, 6.0)
                sl = (slice(int(a0), int(a1)), slice(int(b0), int(b1)))
                tex = np.sin((xx[sl] * np.cos(ang) + yy[sl] * np.sin(ang)) * (2 * np.pi / period))
                img[sl] = colour + sea.uniform(2, 8) * tex[..., None]
    noise = cv2.GaussianBlur(sea.normal(0, 10, (rows, cols)).astype(np.float32), (0, 0), 3)
    return img + noise[..., None]


def _split(lay, r0, r1, c0, c1):
    """A quarter section as one field, two halves or four quarters."""
    k = lay.integers(3)
    rm, cm = (r0 + r1) / 2, (c0 + c1) / 2
    if k == 0:
        return [(r0, r1, c0, c1)]
    if k == 1:
        return [(r0, rm, c0, c1), (rm, r1, c0, c1)] if lay.random() < 0.5 else [(r0, r1, c0, cm), (r0, r1, cm, c1)]
    return [(r0, rm, c0, cm), (r0, rm, cm, c1), (rm, r1, c0, cm), (rm, r1, cm, c1)]


def _lakes(lay, sea, img: np.ndarray, cell: float, season: int) -> None:
    """Blob lakes; their level and colour change with the season."""
    rows, cols = img.shape[:2]
    dark = np.array([40, 60, 55], float)
    green = np.array([90, 130, 80], float)
    for _ in range(26):
        cy, cx = lay.uniform(0, rows), lay.uniform(0, cols)
        r = lay.uniform(40, 220) / cell
        k = lay.integers(3, 6)
        ph = lay.uniform(0, 2 * np.pi, k)
        amp = lay.uniform(0.1, 0.3, k)
        level = 1.0 + 0.12 * (sea.random() - 0.5)
        colour = dark if (sea.random() < 0.6) else green
        tint = sea.normal(0, 4, 3)
        # only the lake's bounding box: the shape never reaches beyond 2 r
        r0, r1 = max(0, int(cy - 2 * r)), min(rows, int(cy + 2 * r) + 1)
        c0, c1 = max(0, int(cx - 2 * r)), min(cols, int(cx + 2 * r) + 1)
        if r0 >= r1 or c0 >= c1:
            continue
        yy, xx = np.mgrid[r0:r1, c0:c1].astype(np.float32)
        ang = np.arctan2(yy - cy, xx - cx)
        rad = r * (1 + sum(a * np.sin((i + 2) * ang + p) for i, (a, p) in enumerate(zip(amp, ph))))
        inside = np.hypot(yy - cy, xx - cx) < rad * level
        img[r0:r1, c0:c1][inside] = colour + tint


def _roads(lay, img: np.ndarray, cell: float) -> None:
    """Section-line gravel roads every 1.6 km, a few farm tracks and farmsteads."""
    rows, cols = img.shape[:2]
    grey = (175, 170, 160)
    w = max(1, int(round(8.0 / cell)))
    off_r, off_c = lay.uniform(0, 1600 / cell, 2)
    for r in np.arange(off_r, rows, 1600 / cell):
        cv2.line(img, (0, int(r)), (cols - 1, int(r)), grey, w)
    for c in np.arange(off_c, cols, 1600 / cell):
        cv2.line(img, (int(c), 0), (int(c), rows - 1), grey, w)
    for _ in range(30):
        p0 = (int(lay.uniform(0, cols)), int(lay.uniform(0, rows)))
        p1 = (int(p0[0] + lay.uniform(-150, 150)), int(p0[1] + lay.uniform(-150, 150)))
        cv2.line(img, p0, p1, (150, 140, 120), 1)
        s = int(40 / cell)
        cv2.rectangle(img, (p1[0] - s, p1[1] - s), (p1[0] + s, p1[1] + s), (200, 200, 195), -1)


def _lighting(sea, img: np.ndarray) -> np.ndarray:
    """A season's exposure, colour balance and haze."""
    gain = sea.uniform(0.85, 1.15) * (1 + sea.normal(0, 0.05, 3))
    haze = sea.uniform(0, 20)
    return img * gain + haze


def demo_options(options: dict[str, Any]) -> bool:
    """Whether the options ask for the built-in demo map (no map, or ``map="demo"``)."""
    m = options.get("map")
    return m is None or m == "demo"
