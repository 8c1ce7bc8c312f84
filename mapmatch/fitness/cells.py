"""The search matrix ``p`` and the fitness of equations (9)–(11).

``f(x, y) = Σ p(i, j) · w(x + i, y + j) / Σ p(i, j)``: the mean weight of the map
under the observed feature points when the camera stands at ``(x, y)``. Points that
fall outside the map see ``grid.outside`` (−1).

Two evaluation modes share one objective:

* ``"nearest"`` — the paper: top-view points rasterised to a binary ``p`` on the map's
  cells, placements rounded to the nearest cell;
* ``"linear"`` — sub-cell: exact point offsets, ``w`` interpolated bilinearly at
  continuous placements (and optionally a heading per candidate).
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from ..errors import MapError, MapmatchError, NoFeaturesError
from ..grid import MapGrid
from . import _kernels as kernels

__all__ = ["SearchMatrix", "search_matrix", "Fitness", "bilinear"]


def _rotate(points: np.ndarray, heading_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    return points @ np.array([[c, s], [-s, c]])


@dataclass(frozen=True)
class SearchMatrix:
    """The paper's binary search matrix ``p``, centred on the camera's ground point.

    Attributes
    ----------
    p : ndarray of uint8, shape (2R + 1, 2R + 1)
        1 on cells holding an observed feature point; rows grow with +y and columns with
        +x of the map frame (the same orientation as ``MapGrid.weights``).
    radius_cells : int
        ``R``: the matrix covers ±R cells around the camera.
    """

    p: np.ndarray
    radius_cells: int

    def cells(self) -> tuple[np.ndarray, np.ndarray]:
        """:attr:`offsets` and :attr:`values` (computed once; treat them as read-only)."""
        return self._cells

    @functools.cached_property
    def _cells(self) -> tuple[np.ndarray, np.ndarray]:
        # a bool mask's flat non-zeros: ~15× faster than np.nonzero of a float32 p
        flat = np.flatnonzero(self.p != 0)
        rows, cols = np.divmod(flat, self.p.shape[1])
        off, val = np.column_stack([cols, rows]) - self.radius_cells, self.p.ravel()[flat].astype(np.float64)
        off.setflags(write=False)
        val.setflags(write=False)
        return off, val

    @property
    def offsets(self) -> np.ndarray:
        """``(dcol, drow)`` of the non-zero cells relative to the centre, shape (k, 2), int."""
        return self.cells()[0]

    @property
    def values(self) -> np.ndarray:
        """``p`` at :attr:`offsets`, shape (k,) (all 1 for the paper's binary ``p``)."""
        return self.cells()[1]

    @property
    def count(self) -> int:
        """The number of non-zero cells."""
        return len(self._cells[1])

    @property
    def total(self) -> float:
        """``ns`` of equation (10): ``Σ p``."""
        return float(self.p.sum(dtype=np.float64))


def search_matrix(
    points: np.ndarray,
    *,
    cell_m: float,
    heading_deg: float,
    radius_m: float = 4.5,
    weights: np.ndarray | None = None,
) -> SearchMatrix:
    """Rasterise top-view points into the paper's search matrix ``p``.

    Parameters
    ----------
    points : ndarray, shape (m, 2)
        Feature points on the ground in the camera's ground frame (+x forward, +y left),
        metres.
    cell_m : float, keyword-only
        Cell size of the map, metres.
    heading_deg : float, keyword-only
        Camera heading: rotates the points into the map frame.
    radius_m : float, keyword-only
        Half-size of ``p`` (the paper: 4.5 m, i.e. 180 × 180 cells at 5 cm).
    weights : ndarray, shape (m,), optional, keyword-only
        Per-point weights in (0, 1]; a cell takes the largest weight of its points.
        ``None`` gives the paper's binary ``p``.

    Returns
    -------
    SearchMatrix
    """
    R = int(round(radius_m / cell_m))
    off = np.rint(_rotate(np.asarray(points, float).reshape(-1, 2), heading_deg) / cell_m)
    # column by column and flat indices: reductions over, and boolean indexing of, rows of
    # two are ~10× slower, and ufunc.at has a fast path for one flat index array
    keep = (np.abs(off[:, 0]) <= R) & (np.abs(off[:, 1]) <= R)
    flat = ((off[:, 1] + R) * (2 * R + 1) + (off[:, 0] + R)).astype(np.int64)[keep]
    if weights is None:
        p = np.zeros((2 * R + 1) ** 2, dtype=np.uint8)
        p[flat] = 1
    else:
        p = np.zeros((2 * R + 1) ** 2, dtype=np.float32)
        np.maximum.at(p, flat, np.asarray(weights, np.float32)[keep])
    return SearchMatrix(p.reshape(2 * R + 1, 2 * R + 1), R)


def _thinned(m: SearchMatrix, max_cells: int | None) -> SearchMatrix:
    """``m`` with at most ``max_cells`` of its non-zero cells, evenly spread in row-major order."""
    if max_cells is None or m.count <= max_cells:
        return m
    flat = np.flatnonzero(m.p)
    keep = flat[np.linspace(0, len(flat) - 1, max_cells).astype(np.int64)]
    p = np.zeros_like(m.p).reshape(-1)
    p[keep] = m.p.reshape(-1)[keep]
    return SearchMatrix(p.reshape(m.p.shape), m.radius_cells)


class Fitness:
    """Vectorised objective of equations (9)–(11) for candidate camera poses.

    Parameters
    ----------
    grid : MapGrid
        The map and its weight matrix ``w``.
    points : ndarray, shape (m, 2)
        Observed feature points in the camera's ground frame, metres.
    heading_deg : float, sequence of float, or None, keyword-only
        A fixed heading (candidates are ``(x, y)``); several candidate headings
        (``"nearest"`` mode: candidates are ``(x, y, heading)`` with the heading snapped to
        the nearest candidate); or ``None`` (``"linear"`` mode: any heading).
    mode : {"nearest", "linear"}, keyword-only
        ``"nearest"`` is the paper (``p`` on map cells, placements on cells);
        ``"linear"`` uses exact offsets and bilinear ``w``.
    radius_m : float, keyword-only
        Points farther than this from the camera are ignored (the paper: 4.5 m).
    point_weights : ndarray, shape (m,), optional, keyword-only
        Per-point weights (default: all 1, the paper's binary ``p``).
    scale : bool, keyword-only
        If true (``"linear"`` mode with free heading only), candidates carry a fourth
        column: a scale factor applied to the point offsets (altitude error).
    max_cells : int, optional, keyword-only
        ``"nearest"`` mode: keep at most this many cells of each search matrix, evenly
        spread over its rows (each evaluation reads one map cell per kept cell, so this
        bounds its cost). ``None`` keeps all (the paper).

    Raises
    ------
    NoFeaturesError
        When no point lies within ``radius_m``.
    """

    def __init__(
        self,
        grid: MapGrid,
        points: np.ndarray,
        *,
        heading_deg: float | Sequence[float] | None,
        mode: str = "nearest",
        radius_m: float = 4.5,
        point_weights: np.ndarray | None = None,
        scale: bool = False,
        max_cells: int | None = None,
    ) -> None:
        if mode not in ("nearest", "linear"):
            raise MapmatchError(f"mode must be 'nearest' or 'linear', got {mode!r}")
        if heading_deg is None and mode != "linear":
            raise MapmatchError("a free heading needs mode='linear'")
        self.grid = grid
        self.mode = mode
        self.scale = bool(scale)
        if not (np.isfinite(radius_m) and radius_m > 0) or radius_m / grid.cell_m > 20000:
            raise MapError(f"search radius {radius_m} is not a positive size of at most 20 000 cells")
        self.radius_cells = int(math.ceil(radius_m / grid.cell_m))
        pts = np.asarray(points, float).reshape(-1, 2)
        near = pts[:, 0] * pts[:, 0] + pts[:, 1] * pts[:, 1] <= radius_m * radius_m
        if not near.any():
            raise NoFeaturesError(f"no feature point within {radius_m:g} m of the camera")
        wts = None if point_weights is None else np.asarray(point_weights, float).reshape(-1)[near]
        pts = np.compress(near, pts, axis=0)  # boolean row indexing is ~10× slower
        self._pad = self.radius_cells + 2
        self._w = grid.padded(self._pad)
        self._wflat = self._w.ravel()
        self.headings = None if heading_deg is None else np.atleast_1d(np.asarray(heading_deg, float))
        self.heading_deg = None if self.headings is None or len(self.headings) > 1 else float(self.headings[0])
        if max_cells is not None and not (isinstance(max_cells, (int, np.integer)) and max_cells >= 1):
            raise MapmatchError(f"max_cells must be None or a positive integer, got {max_cells!r}")
        if mode == "nearest":
            self._init_nearest(pts, wts, radius_m, max_cells)
        else:
            self._init_linear(pts, wts)
        self.evaluations = 0

    def _init_nearest(self, pts: np.ndarray, wts: np.ndarray | None, radius_m: float, max_cells: int | None) -> None:
        self.matrices = [_thinned(search_matrix(pts, cell_m=self.grid.cell_m, heading_deg=float(h),
                                                radius_m=radius_m, weights=wts), max_cells) for h in self.headings]
        self.matrix = self.matrices[0]
        k = max(m.count for m in self.matrices)
        row = self._w.shape[1]
        self._flat_off = np.zeros((len(self.matrices), k), np.int64)
        self._off_w = np.zeros((len(self.matrices), k))  # zero weight pads short rows
        for i, m in enumerate(self.matrices):
            off, val = m.cells()
            self._flat_off[i, : len(off)] = off[:, 1] * row + off[:, 0]
            self._off_w[i, : len(off)] = val / m.total
        self.n_points = self.matrix.count
        self._uniform = len(self.matrices) == 1 and self._off_w[0].min() == self._off_w[0].max()
        # the cells a candidate's base cell may be for every read to stay inside ``w``
        self._base_range = (-int(self._flat_off.min()), self._wflat.size - 1 - int(self._flat_off.max()))

    def _init_linear(self, pts: np.ndarray, wts: np.ndarray | None) -> None:
        self.matrix = None
        self._pts = pts / self.grid.cell_m  # in cells, camera frame
        self._pw = None if wts is None else wts / wts.sum()
        if self.heading_deg is not None:
            self._off = _rotate(self._pts, self.heading_deg)
        self.n_points = len(pts)

    def on(self, grid: MapGrid) -> "Fitness":
        """The same points and placements scored on another ``w`` of the same geometry.

        The search matrices are shared, not rebuilt: e.g. eq. (8) with a larger ``max_d``
        (:meth:`~mapmatch.grid.MapGrid.reweighted`) as a smoother version of this fitness.

        Raises
        ------
        MapError
            When ``grid`` has another cell size, origin or shape.
        """
        if (grid.cell_m, tuple(grid.origin), grid.shape) != (self.grid.cell_m, tuple(self.grid.origin), self.grid.shape):
            raise MapError("Fitness.on needs a grid with the same cells, origin and shape")
        other = copy.copy(self)
        other.grid = grid
        other._w = grid.padded(self._pad)
        other._wflat = other._w.ravel()
        other.evaluations = 0
        return other

    @property
    def dims(self) -> int:
        """Number of columns of a candidate: 2 (x, y), 3 (+ heading) or 4 (+ scale)."""
        if self.heading_deg is not None:
            return 2
        return 4 if self.scale else 3

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Fitness of candidate poses.

        Parameters
        ----------
        X : ndarray, shape (n, dims)
            Candidates ``(x, y[, heading_deg[, scale]])`` in metres / degrees.

        Returns
        -------
        f : ndarray of float64, shape (n,)
            Equation (11), in [−1, 1].
        """
        X = np.atleast_2d(np.asarray(X, float))
        self.evaluations += len(X)
        if self.mode == "nearest":
            return self.score_cells(self.flat_cells(X), self._heading_index(X))
        cr = self.grid.world_to_cell(X[:, :2]) + self._pad
        if self.heading_deg is None:
            off = self._rotated(X)
        else:
            off = self._off[None, :, :]
        return self._linear(cr[:, None, :] + off)

    # -------------------------------------------------------------- internals
    def _heading_index(self, X: np.ndarray) -> np.ndarray:
        if len(self.headings) == 1:
            return np.zeros(len(X), np.int64)
        d = np.abs(((X[:, 2:3] - self.headings[None, :]) + 180.0) % 360.0 - 180.0)
        return np.argmin(d, axis=1)

    @property
    def pad(self) -> int:
        """Cells of padding around the grid in the ``w`` that :meth:`flat_cells` indexes."""
        return self._pad

    @property
    def padded_shape(self) -> tuple[int, int]:
        """Shape of the padded ``w`` that :meth:`flat_cells` indexes."""
        return self._w.shape  # type: ignore[return-value]

    def flat_cells(self, X: np.ndarray) -> np.ndarray:
        """Flat indices into the padded ``w`` of the cells holding candidates ``(x, y, ...)``.

        Candidates off the search area are moved to the nearest cell whose whole search
        matrix lies inside the padding. Rasters of :attr:`padded_shape` (the negative
        evidence's) can be read at the same indices.

        Returns
        -------
        ndarray of int64, shape (n,)
        """
        return self.grid.flat_index(np.atleast_2d(X)[:, :2], pad=self._pad)

    def score_cells(self, base: np.ndarray, hidx: np.ndarray | None = None) -> np.ndarray:
        """Equation (11) (``"nearest"`` mode) with the camera on the cells :meth:`flat_cells` gave.

        Parameters
        ----------
        base : ndarray of int64, shape (n,)
            Flat cell indices.
        hidx : ndarray of int, shape (n,), optional
            Index of each candidate's heading in :attr:`headings` (default: the first).
        """
        base = np.asarray(base, np.int64).reshape(-1)
        if base.size and not (self._base_range[0] <= base.min() and base.max() <= self._base_range[1]):
            raise MapError("score_cells: a base cell's search matrix reaches outside the padded map")
        if len(self.matrices) == 1 or hidx is None:
            hidx = np.zeros(len(base), np.int64)
        return kernels.cell_scores(self._wflat, base, self._flat_off, self._off_w, np.asarray(hidx, np.int64),
                                   self._uniform)

    def _cell_terms(self) -> tuple:
        """What the C kernel reads of a one-heading ``"nearest"``
        fitness: the grid's geometry, ``w`` and the search matrix's offsets and weights."""
        g = self.grid
        geo = np.array([g.origin[0], g.origin[1], g.cell_m, g.shape[0], g.shape[1], self._pad], float)
        return geo, self._wflat, self._flat_off[0], self._off_w[0], self._uniform

    def _rotated(self, X: np.ndarray) -> np.ndarray:
        a = np.radians(X[:, 2])
        c, s = np.cos(a)[:, None], np.sin(a)[:, None]
        px, py = self._pts[None, :, 0], self._pts[None, :, 1]
        if self.scale:
            k = X[:, 3][:, None]
            px, py = px * k, py * k
        return np.stack([c * px - s * py, s * px + c * py], axis=-1)

    def _linear(self, q: np.ndarray) -> np.ndarray:
        vals = bilinear(self._w, q)
        if self._pw is None:
            return vals.mean(axis=-1, dtype=np.float64)
        return vals.astype(np.float64) @ self._pw

    def dense(self) -> np.ndarray:
        """Equation (11) at every cell of the grid at once (``"nearest"`` mode).

        Uses dense correlation (``cv2.matchTemplate``) of the padded ``w`` with ``p``.

        Returns
        -------
        f : ndarray of float64, shape (rows, cols), or (headings, rows, cols)
            ``f`` for the camera at each cell centre (per candidate heading when several).
        """
        if self.matrix is None:
            raise MapmatchError("dense() needs mode='nearest'")
        R = self.matrix.radius_cells
        extra = self._pad - R
        w = self._w[extra:-extra, extra:-extra] if extra else self._w
        out = np.stack([cv2.matchTemplate(w, m.p.astype(np.float32), cv2.TM_CCORR).astype(np.float64) / m.total
                        for m in self.matrices])
        self.evaluations += out.size
        return out[0] if len(self.matrices) == 1 else out


def bilinear(w: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Bilinear samples of a 2-D array at continuous ``(col, row)`` positions.

    Parameters
    ----------
    w : ndarray, shape (rows, cols)
        Values at integer positions (float32).
    q : ndarray, shape (..., 2)
        Positions; clamped to the array (callers pad it so that clamping is harmless).

    Returns
    -------
    v : ndarray of float32, shape (...)
    """
    v00, v01, v10, v11, fx, fy = _corners(w, q)
    top = v00 * (1 - fx) + v01 * fx
    bot = v10 * (1 - fx) + v11 * fx
    return top * (1 - fy) + bot * fy


def _corners(w: np.ndarray, q: np.ndarray):
    """The four neighbours of each position and its fractional offsets (float32)."""
    h, wd = w.shape
    flat = w.ravel()
    qx = np.minimum(np.maximum(q[..., 0], 0.0), wd - 1.001)  # np.clip's result, less overhead
    qy = np.minimum(np.maximum(q[..., 1], 0.0), h - 1.001)
    x0 = qx.astype(np.int64)
    y0 = qy.astype(np.int64)
    fx = (qx - x0).astype(np.float32)
    fy = (qy - y0).astype(np.float32)
    i = y0 * wd + x0
    return flat[i], flat[i + 1], flat[i + wd], flat[i + wd + 1], fx, fy
