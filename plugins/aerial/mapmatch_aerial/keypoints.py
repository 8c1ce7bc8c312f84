"""Local features (SIFT) of the map and of the camera's top view, for the fine stage.

Both sides are ground rasters at the same working cell (the map north-up, the top view in
the camera's ground frame), so a keypoint's scale means the same size on the ground on both
sides and SIFT's rotation invariance absorbs the unknown heading. What makes real photos
match a map built by another sensor or from a point cloud:

* **luminance, band order free**: the mean of the three bands (RGB map, BGR camera);
* **local contrast** (CLAHE): shadows, haze and another sensor's response change contrast
  locally; equalising it in tiles lets the same corners pass SIFT's contrast threshold;
* **no data filled smoothly**: holes and the view's border are filled with the blurred
  surrounding values and masked (eroded), so no keypoint and no descriptor sees an artificial
  data edge.

The map's keypoints are found once per map tile, lazily (only tiles a search needs) and kept
(:class:`MapKeypoints`); a view's keypoints once per frame.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any, Callable

import cv2
import numpy as np

from mapmatch.params import param, validate

__all__ = ["KeypointSettings", "Keypoints", "detect", "MapKeypoints"]


@dataclass(frozen=True)
class KeypointSettings:
    """How keypoints are found (the same on the map and on the view)."""

    view_features: int = param(2000, int, low=16, high=1_000_000, doc="the strongest keypoints kept per view")
    tile_features: int = param(6000, int, low=16, high=1_000_000,
                                doc="the strongest keypoints kept per 1024-cell map tile")
    contrast: float = param(0.02, float, low=0.0, low_open=True, high=1.0,
                            doc="SIFT contrast threshold (lower finds more keypoints in dull areas)")
    clahe: float = param(2.0, float, low=0.0, high=40.0, doc="CLAHE clip limit on the luminance (0: off)")
    erode: int = param(4, int, "cells", low=0, high=64, doc="keypoints this close to missing data are dropped")
    tile: int = param(1024, int, "cells", low=128, high=8192, doc="side of a map tile (features found per tile)")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Keypoints:
    """Keypoints of a raster.

    Attributes
    ----------
    xy : ndarray, shape (n, 2)
        Positions: raster ``(col, row)`` from :func:`detect`; ground or map metres once placed.
    desc : ndarray of float32, shape (n, 128)
        SIFT descriptors.
    size : ndarray, shape (n,)
        Keypoint diameters, cells.
    angle : ndarray, shape (n,)
        Keypoint orientations, degrees (OpenCV's: clockwise in the raster).
    """

    xy: np.ndarray
    desc: np.ndarray
    size: np.ndarray
    angle: np.ndarray

    def __len__(self) -> int:
        return len(self.xy)

    def take(self, k: np.ndarray) -> "Keypoints":
        """The keypoints at indices or mask ``k``."""
        return Keypoints(self.xy[k], self.desc[k], self.size[k], self.angle[k])

    def placed(self, xy: np.ndarray) -> "Keypoints":
        """The same keypoints at other positions ``xy`` (n, 2)."""
        return Keypoints(np.asarray(xy, float), self.desc, self.size, self.angle)

    @staticmethod
    def empty() -> "Keypoints":
        """No keypoints."""
        return Keypoints(np.zeros((0, 2)), np.zeros((0, 128), np.float32), np.zeros(0), np.zeros(0))

    @staticmethod
    def concat(parts: list["Keypoints"]) -> "Keypoints":
        """All keypoints of ``parts``."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return Keypoints.empty()
        return Keypoints(np.concatenate([p.xy for p in parts]), np.concatenate([p.desc for p in parts]),
                         np.concatenate([p.size for p in parts]), np.concatenate([p.angle for p in parts]))


def luminance(data: np.ndarray, valid: np.ndarray, *, clahe: float = 2.0) -> np.ndarray:
    """The raster's luminance as uint8 with missing cells filled smoothly, shape (rows, cols).

    Parameters
    ----------
    data : ndarray, shape (rows, cols[, bands])
        Values in any unit (NaN where missing); the first three bands are averaged and the
        0.5–99.5 % range of the valid cells stretched to 0–255 (a 16-bit or reflectance map
        and an 8-bit photo meet on one scale).
    valid : ndarray of bool, shape (rows, cols)
    clahe : float, keyword-only
        CLAHE clip limit (0: none).
    """
    d = np.asarray(data, np.float32)
    g = d[..., :3].mean(axis=2) if d.ndim == 3 else d
    ok = np.asarray(valid, bool) & np.isfinite(g)
    if not ok.any():
        return np.zeros(g.shape, np.uint8)
    lo, hi = np.percentile(g[ok], [0.5, 99.5])
    g = np.where(ok, (g - lo) * (255.0 / max(float(hi - lo), 1e-6)), 0.0).astype(np.float32)
    if not ok.all():
        # normalised convolution: holes take the blurred values around them
        w = ok.astype(np.float32)
        num = cv2.GaussianBlur(g, (0, 0), 6.0)
        den = cv2.GaussianBlur(w, (0, 0), 6.0)
        fill = float(g[ok].mean())
        g = np.where(ok, g, np.where(den > 1e-3, num / np.maximum(den, 1e-3), fill))
    out = np.clip(g + 0.5, 0, 255).astype(np.uint8)
    if clahe > 0:
        out = cv2.createCLAHE(clipLimit=float(clahe), tileGridSize=(8, 8)).apply(out)
    return out


def detect(data: np.ndarray, valid: np.ndarray, settings: KeypointSettings, *, limit: int) -> Keypoints:
    """SIFT keypoints of a raster, at most ``limit`` (the strongest), positions ``(col, row)``.

    Parameters
    ----------
    data : ndarray, shape (rows, cols[, bands])
        Values on a 0–255 scale, NaN where missing.
    valid : ndarray of bool, shape (rows, cols)
    settings : KeypointSettings
    limit : int, keyword-only
    """
    ok = np.asarray(valid, bool)
    if ok.sum() < 64:
        return Keypoints.empty()
    gray = luminance(data, ok, clahe=settings.clahe)
    mask = ok.astype(np.uint8) * 255
    if settings.erode > 0:
        k = 2 * settings.erode + 1
        mask = cv2.erode(mask, np.ones((k, k), np.uint8), borderValue=0)
    sift = cv2.SIFT_create(nfeatures=int(limit), contrastThreshold=float(settings.contrast))
    kps, desc = sift.detectAndCompute(gray, mask)
    if desc is None or not kps:
        return Keypoints.empty()
    xy = np.array([k.pt for k in kps], float)
    size = np.array([k.size for k in kps], float)
    angle = np.array([k.angle for k in kps], float)
    return Keypoints(xy, desc.astype(np.float32), size, angle)


class MapKeypoints:
    """The map's keypoints in map metres, found per tile on first use and kept.

    Parameters
    ----------
    data : ndarray, shape (rows, cols, bands)
        The map raster at the working cell, north-up (row 0 at the north).
    valid : ndarray of bool, shape (rows, cols)
    left, top, cell_m : float
        The raster's west and north edges and its cell, metres.
    settings : KeypointSettings
    cached : callable or None
        ``cached(part, build)``: read a tile's arrays back from a cache or build and store them
        (:meth:`~mapmatch_aerial.mapsource.OrthoMap.cached_arrays`); None: memory only.

    Notes
    -----
    Thread-safe: tiles are built under a lock (once), then only read.
    """

    MARGIN = 48  # cells read around a tile: SIFT's scale space sees past the tile's edge

    def __init__(self, data: np.ndarray, valid: np.ndarray, *, left: float, top: float, cell_m: float,
                 settings: KeypointSettings,
                 cached: Callable[[dict[str, Any], Callable[[], dict[str, np.ndarray]]], dict[str, np.ndarray]]
                 | None = None) -> None:
        self.data, self.valid = data, valid
        self.left, self.top, self.cell_m = float(left), float(top), float(cell_m)
        self.settings = settings
        self._cached = cached
        self._tiles: dict[tuple[int, int], Keypoints] = {}
        self._lock = threading.Lock()

    @property
    def bounds(self) -> np.ndarray:
        """``[[xmin, xmax], [ymin, ymax]]`` of the raster, metres."""
        rows, cols = self.valid.shape
        return np.array([[self.left, self.left + cols * self.cell_m], [self.top - rows * self.cell_m, self.top]])

    def prepare(self, bounds: np.ndarray, *, max_tiles: int = 16) -> None:
        """Find the keypoints of the tiles under ``bounds`` now, when they are at most ``max_tiles``."""
        tiles = self._tiles_under(bounds)
        if len(tiles) <= max_tiles:
            for i, j in tiles:
                self._tile(i, j)

    def in_box(self, bounds: np.ndarray) -> Keypoints:
        """The keypoints inside ``[[xmin, xmax], [ymin, ymax]]`` (metres), positions in map metres."""
        b = np.asarray(bounds, float)
        kp = Keypoints.concat([self._tile(i, j) for i, j in self._tiles_under(b)])
        if not len(kp):
            return kp
        inside = ((kp.xy[:, 0] >= b[0, 0]) & (kp.xy[:, 0] <= b[0, 1]) & (kp.xy[:, 1] >= b[1, 0])
                  & (kp.xy[:, 1] <= b[1, 1]))
        return kp.take(inside)

    def is_valid(self, xy: np.ndarray) -> np.ndarray:
        """Whether map points ``xy`` (n, 2), metres, fall on map data, shape (n,)."""
        c = np.floor((np.asarray(xy, float)[:, 0] - self.left) / self.cell_m).astype(np.int64)
        r = np.floor((self.top - np.asarray(xy, float)[:, 1]) / self.cell_m).astype(np.int64)
        rows, cols = self.valid.shape
        inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
        out = np.zeros(len(c), bool)
        out[inside] = self.valid[r[inside], c[inside]]
        return out

    # ------------------------------------------------------------ internals
    def _tiles_under(self, bounds: np.ndarray) -> list[tuple[int, int]]:
        b = np.asarray(bounds, float)
        rows, cols = self.valid.shape
        t = self.settings.tile
        c0 = max(0, int(math.floor((b[0, 0] - self.left) / self.cell_m)) // t)
        c1 = min((cols - 1) // t, int(math.floor((b[0, 1] - self.left) / self.cell_m)) // t)
        r0 = max(0, int(math.floor((self.top - b[1, 1]) / self.cell_m)) // t)
        r1 = min((rows - 1) // t, int(math.floor((self.top - b[1, 0]) / self.cell_m)) // t)
        return [(i, j) for i in range(r0, r1 + 1) for j in range(c0, c1 + 1)]

    def _tile(self, i: int, j: int) -> Keypoints:
        key = (i, j)
        kp = self._tiles.get(key)
        if kp is not None:
            return kp
        with self._lock:
            kp = self._tiles.get(key)
            if kp is None:
                a = self._build(i, j) if self._cached is None else self._cached(
                    {"part": "keypoints", "tile": [i, j], "settings": _settings_key(self.settings)},
                    lambda: self._build(i, j))
                kp = Keypoints(a["xy"], a["desc"], a["size"], a["angle"])
                self._tiles[key] = kp
        return kp

    def _build(self, i: int, j: int) -> dict[str, np.ndarray]:
        t, m = self.settings.tile, self.MARGIN
        rows, cols = self.valid.shape
        r0, c0 = i * t, j * t
        r1, c1 = min(rows, r0 + t), min(cols, c0 + t)
        R0, C0, R1, C1 = max(0, r0 - m), max(0, c0 - m), min(rows, r1 + m), min(cols, c1 + m)
        kp = detect(self.data[R0:R1, C0:C1], self.valid[R0:R1, C0:C1], self.settings,
                    limit=self.settings.tile_features)
        if len(kp):
            col, row = kp.xy[:, 0] + C0, kp.xy[:, 1] + R0
            core = (col >= c0 - 0.5) & (col < c1 - 0.5) & (row >= r0 - 0.5) & (row < r1 - 0.5)
            kp = kp.take(core)
            col, row = col[core], row[core]
            xy = np.column_stack([self.left + (col + 0.5) * self.cell_m, self.top - (row + 0.5) * self.cell_m])
            kp = kp.placed(xy)
        return {"xy": kp.xy.astype(np.float64), "desc": kp.desc.astype(np.float32), "size": kp.size.astype(np.float64),
                "angle": kp.angle.astype(np.float64)}


def _settings_key(s: KeypointSettings) -> dict[str, Any]:
    return {"tile_features": s.tile_features, "contrast": s.contrast, "clahe": s.clahe, "erode": s.erode,
            "tile": s.tile}
