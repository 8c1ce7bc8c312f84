"""The map as a grid: feature cells, the distance-weighted matrix ``w`` (eq. 8) and its frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from .errors import MapError

__all__ = ["MapGrid", "eq8_weights", "distance_in_cells", "point_raster"]


def point_raster(points: np.ndarray, *, cell_m: float, radius_cells: int) -> tuple[np.ndarray, int]:
    """Top-view points rounded onto a raster centred on the camera.

    Parameters
    ----------
    points : ndarray, shape (m, 2)
        Ground points in the camera's ground frame, metres.
    cell_m : float, keyword-only
        Cell size, metres.
    radius_cells : int, keyword-only
        ``R``: the raster covers ±R cells (column = x forward, row = y left).

    Returns
    -------
    img : ndarray of uint8, shape (2R + 1, 2R + 1)
        255 on cells holding a point, 0 elsewhere.
    inside : int
        How many points fell on the raster.
    """
    R = int(radius_cells)
    idx = np.rint(np.asarray(points, float).reshape(-1, 2) / cell_m).astype(np.int64) + R
    keep = (idx[:, 0] >= 0) & (idx[:, 0] <= 2 * R) & (idx[:, 1] >= 0) & (idx[:, 1] <= 2 * R)
    img = np.zeros((2 * R + 1, 2 * R + 1), np.uint8)
    # flat indices: mixed boolean indexing (idx[keep, 1]) is several times slower
    img.reshape(-1)[(idx[:, 1] * (2 * R + 1) + idx[:, 0])[keep]] = 255
    return img, int(np.count_nonzero(keep))


def distance_in_cells(features: np.ndarray) -> np.ndarray:
    """Euclidean distance (in cells) from every cell to the nearest feature cell.

    Parameters
    ----------
    features : ndarray of bool, shape (rows, cols)
        True on feature (e.g. line) cells.

    Returns
    -------
    d : ndarray of float32, shape (rows, cols)
        0 on feature cells; ``inf`` everywhere when there is no feature cell.
    """
    feats = np.asarray(features, dtype=bool)
    if not feats.any():
        return np.full(feats.shape, np.inf, dtype=np.float32)
    # distanceTransform measures the distance to the nearest zero pixel.
    src = np.where(feats, 0, 255).astype(np.uint8)
    return cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def eq8_weights(d: np.ndarray, *, max_d: float = 10.0, power: float = 4.0) -> np.ndarray:
    """Equation (8): ``((max_d − d) / max_d) ** power`` for ``d ≤ max_d``, −1 beyond.

    Parameters
    ----------
    d : array_like
        Distance to the nearest feature, in cells.
    max_d : float, keyword-only
        The largest tolerated distance (the paper uses 10 cells).
    power : float, keyword-only
        Exponent (the paper uses 4).

    Returns
    -------
    w : ndarray of float32
        Weights in [−1, 1], same shape as ``d``.
    """
    d = np.asarray(d, dtype=np.float64)
    near = d <= max_d
    w = np.full(d.shape, -1.0)
    w[near] = ((max_d - d[near]) / max_d) ** power
    return w.astype(np.float32)


@dataclass(frozen=True)
class MapGrid:
    """A map rasterised on a regular grid of square cells.

    Row ``i`` and column ``j`` hold the cell whose centre is at world
    ``x = origin[0] + (j + 0.5) * cell_m``, ``y = origin[1] + (i + 0.5) * cell_m``
    (rows grow with +y, so for north-up rasters the rows are flipped).

    Attributes
    ----------
    features : ndarray of bool, shape (rows, cols)
        Feature (line / edge) cells.
    weights : ndarray of float32, shape (rows, cols)
        The weight matrix ``w`` of equation (8), in [−1, 1].
    cell_m : float
        Cell size in metres.
    origin : tuple of float
        World (x, y) of the outer corner of cell (0, 0), metres.
    search_bounds : ndarray, shape (2, 2)
        ``[[xmin, xmax], [ymin, ymax]]`` where the camera's ground point may be, metres.
    outside : float
        Weight seen by points that fall outside the grid (−1 in the paper).
    meta : dict
        Free-form description (map name, CRS, ...).
    optional : ndarray of bool, shape (rows, cols), or None
        Features that may or may not be there (a goal's ground frame): points on them fit
        as well as on ``features`` (``w`` and the polish's distances count them), but a
        frame that does not show them is not penalised (negative evidence only expects
        ``features``).
    """

    features: np.ndarray
    weights: np.ndarray
    cell_m: float
    origin: tuple[float, float]
    search_bounds: np.ndarray
    outside: float = -1.0
    meta: dict[str, Any] = field(default_factory=dict)
    optional: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.weights.ndim != 2 or self.weights.shape != self.features.shape:
            raise MapError(
                f"weights {self.weights.shape} and features {self.features.shape} must be equal 2-D shapes"
            )
        if self.weights.size == 0:
            raise MapError("map grid is empty")
        if not np.isfinite(self.weights).all():
            raise MapError("map weights must be finite")
        if not (len(self.origin) == 2 and all(isinstance(v, (int, float)) and np.isfinite(v) and abs(v) < 1e12
                                              for v in self.origin)):
            raise MapError(f"map origin must be two finite numbers of metres, got {self.origin!r}")
        sb = np.asarray(self.search_bounds, float)
        if sb.shape != (2, 2) or not np.isfinite(sb).all():
            raise MapError(f"search bounds must be [[xmin, xmax], [ymin, ymax]] of finite metres, got {sb.tolist()}")
        if not (np.isfinite(self.cell_m) and 1e-6 <= self.cell_m <= 1e7):
            raise MapError(f"cell size must be between 1e-6 and 1e7 (in map units), got {self.cell_m}")
        if self.optional is not None and self.optional.shape != self.features.shape:
            raise MapError(f"optional features {self.optional.shape} must match features {self.features.shape}")
        for a in (self.features, self.weights, self.optional):
            if a is not None:
                a.setflags(write=False)  # shared by threads: nobody may change it

    @property
    def support(self) -> np.ndarray:
        """``features`` and ``optional`` together: where a point fits, shape (rows, cols), bool."""
        return self.features if self.optional is None else self.features | self.optional

    @classmethod
    def from_features(
        cls,
        features: np.ndarray,
        *,
        cell_m: float,
        origin: tuple[float, float],
        search_bounds: np.ndarray | None = None,
        max_d: float = 10.0,
        power: float = 4.0,
        meta: dict[str, Any] | None = None,
        optional: np.ndarray | None = None,
    ) -> "MapGrid":
        """Build ``w`` from a binary feature raster by equation (8) (distances to ``features``
        or ``optional``, see :class:`MapGrid`)."""
        feats = np.ascontiguousarray(features, dtype=bool)
        opt = None if optional is None else np.ascontiguousarray(optional, dtype=bool)
        if feats.ndim != 2 or feats.size == 0:
            raise MapError(f"feature raster must be a non-empty 2-D array, got shape {feats.shape}")
        if not feats.any():
            raise MapError("feature raster has no feature cell")
        if not (np.isfinite(max_d) and max_d > 0 and np.isfinite(power) and power > 0):
            raise MapError(f"eq. 8 needs max_d > 0 and power > 0, got max_d={max_d}, power={power}")
        if search_bounds is not None:
            sb = np.asarray(search_bounds, dtype=float)
            if sb.size != 4 or not np.isfinite(sb).all():
                raise MapError(f"search_bounds must be [[xmin, xmax], [ymin, ymax]], got shape {sb.shape}")
        if opt is not None and opt.shape != feats.shape:
            raise MapError(f"optional features {opt.shape} must match features {feats.shape}")
        support = feats if opt is None else feats | opt
        w = eq8_weights(distance_in_cells(support), max_d=max_d, power=power)
        grid = cls(feats, w, float(cell_m), (float(origin[0]), float(origin[1])),
                   np.zeros((2, 2)), meta=dict(meta or {}), optional=opt)
        bounds = grid.extent if search_bounds is None else np.asarray(search_bounds, float)
        object.__setattr__(grid, "search_bounds", np.asarray(bounds, float).reshape(2, 2))
        return grid

    def reweighted(self, *, max_d: float, power: float = 4.0) -> "MapGrid":
        """The same map with ``w`` recomputed by equation (8) for another ``max_d`` (cached).

        A larger ``max_d`` gives wider basins of attraction: a graduated, coarse version of
        the fitness for the first iterations of an optimiser.
        """
        cache = self.__dict__.setdefault("_reweighted", {})
        key = (float(max_d), float(power))
        if key not in cache:
            w = eq8_weights(distance_in_cells(self.support), max_d=max_d, power=power)
            cache[key] = MapGrid(self.features, w, self.cell_m, self.origin, self.search_bounds,
                                 self.outside, dict(self.meta), self.optional)
        return cache[key]

    def padded(self, pad: int) -> np.ndarray:
        """``weights`` padded by ``pad`` cells of ``outside`` on every side (cached, read-only).

        Returns
        -------
        ndarray of float32, shape (rows + 2·pad, cols + 2·pad)
        """
        cache = self.__dict__.setdefault("_padded", {})
        if pad not in cache:  # two threads may both build it: harmless, same result
            a = np.pad(self.weights, pad, constant_values=self.outside).astype(np.float32)
            a.setflags(write=False)
            cache[pad] = a
        return cache[pad]

    def features_padded(self, pad: int, *, dilate: int = 0) -> np.ndarray:
        """``features`` (0 / 1) dilated by ``dilate`` cells and padded by ``pad`` cells of 0
        (nothing to see off the map); cached, read-only.

        Returns
        -------
        ndarray of float32, shape (rows + 2·pad, cols + 2·pad)
        """
        cache = self.__dict__.setdefault("_features_padded", {})
        key = (int(pad), int(dilate))
        if key not in cache:
            feats = self.features.astype(np.uint8)
            if dilate:
                feats = cv2.dilate(feats, np.ones((2 * dilate + 1, 2 * dilate + 1), np.uint8))
            a = np.pad(feats.astype(np.float32), pad)
            a.setflags(write=False)
            cache[key] = a
        return cache[key]

    def distance_padded(self, pad: int) -> np.ndarray:
        """Distance from every cell to the nearest cell of the features' centre lines,
        metres, padded by ``pad`` cells on every side (cached, read-only).

        The centre lines are the features' skeleton (``skimage.morphology.skeletonize``):
        on a painted line 5 cm wide every pose that keeps the points inside the paint is
        equally good by the distance to the paint, while the distance to its centre line has
        one minimum, with the paint's pixels spread evenly around it.

        Returns
        -------
        ndarray of float32, shape (rows + 2·pad, cols + 2·pad)
        """
        cache = self.__dict__.setdefault("_distance", {})
        if pad not in cache:
            from skimage.morphology import skeletonize

            feats = np.pad(skeletonize(self.support.copy()), pad, constant_values=False)
            a = (distance_in_cells(feats) * self.cell_m).astype(np.float32)
            a.setflags(write=False)
            cache[pad] = a
        return cache[pad]

    def flat_index(self, xy: np.ndarray, *, pad: int) -> np.ndarray:
        """Flat indices of the cells holding world points in a raster padded by ``pad`` cells.

        Points are rounded to the nearest cell, then moved to the nearest cell at least
        ``pad`` cells inside the padded raster, so that an offset of up to ``pad`` cells from
        it stays inside (candidates on the map are never moved).

        Parameters
        ----------
        xy : ndarray, shape (n, 2)
            World points, metres.
        pad : int, keyword-only
            Padding of the raster (shape ``(rows + 2·pad, cols + 2·pad)``).

        Returns
        -------
        ndarray of int64, shape (n,)
        """
        rows, cols = self.shape
        cr = np.rint(self.world_to_cell(xy)).astype(np.int64)
        # np.minimum / np.maximum on both columns at once: this runs once per swarm iteration
        cr = np.minimum(np.maximum(cr, 0), (cols - 1, rows - 1)) + pad
        return cr[:, 1] * (cols + 2 * pad) + cr[:, 0]

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return self.weights.shape  # type: ignore[return-value]

    @property
    def extent(self) -> np.ndarray:
        """``[[xmin, xmax], [ymin, ymax]]`` of the grid's outer edges, metres."""
        rows, cols = self.shape
        x0, y0 = self.origin
        return np.array([[x0, x0 + cols * self.cell_m], [y0, y0 + rows * self.cell_m]])

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Continuous ``(col, row)`` indices of world points (integers at cell centres), shape (n, 2)."""
        xy = np.asarray(xy, dtype=float)
        return (xy - np.asarray(self.origin)) / self.cell_m - 0.5

    def cell_to_world(self, cr: np.ndarray) -> np.ndarray:
        """World ``(x, y)`` of continuous ``(col, row)`` indices, shape (n, 2)."""
        cr = np.asarray(cr, dtype=float)
        return (cr + 0.5) * self.cell_m + np.asarray(self.origin)
