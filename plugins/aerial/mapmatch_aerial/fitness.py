"""The orientation-aware fitness (equations 9–11 with direction) on one pyramid level.

``f = Σ_k a_k · [w0(q_k) + cos 2φ_k · w1(q_k) + sin 2φ_k · w2(q_k)] / Σ_k a_k`` over the
camera's edge points ``k`` placed on the map at cell ``q_k`` with map-frame direction
``φ_k`` and weight ``a_k`` (see :func:`~mapmatch_aerial.features.orientation_weights`).
With ``beta = 0`` this is exactly the paper's mean of ``w`` under the points.

Two ways to evaluate it:

* :meth:`OrientedFitness.__call__` — candidates ``(x, y[, heading[, scale]])``, bilinear
  ``w`` at exact point positions (for PSO and local refinement);
* :meth:`LevelMap.dense` — every cell at once for one heading, by correlating three
  weight maps with three point rasters in the Fourier domain (the exhaustive scan).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mapmatch.errors import NoFeaturesError

from .features import OrientedWeights

__all__ = ["LevelMap", "ViewPoints", "OrientedFitness", "placed_scores", "map_fields"]


@dataclass(frozen=True)
class ViewPoints:
    """Edge points of the camera's top view.

    Attributes
    ----------
    xy : ndarray, shape (k, 2)
        Ground offsets from the camera's ground point, camera frame (+x forward, +y left), metres.
    theta : ndarray, shape (k,)
        Edge direction (gradient) in the camera frame, radians modulo π.
    weight : ndarray, shape (k,)
        Point weights (positive).
    """

    xy: np.ndarray
    theta: np.ndarray
    weight: np.ndarray

    def __len__(self) -> int:
        return len(self.xy)

    def subsample(self, n: int) -> "ViewPoints":
        """At most ``n`` points, evenly (deterministic)."""
        if len(self) <= n:
            return self
        k = np.linspace(0, len(self) - 1, n).astype(np.int64)
        return ViewPoints(self.xy[k], self.theta[k], self.weight[k])


class LevelMap:
    """One pyramid level of the map: the three oriented weight maps, padded for placements.

    Parameters
    ----------
    weights : OrientedWeights
        Rows grow with +y.
    cell_m : float
        Cell size, metres.
    origin : tuple of float
        Map ``(x, y)`` of the outer corner of cell (0, 0), metres.
    pad : int
        Cells of ``miss`` weight added on every side (views partly off the map).
    miss : float
        Weight outside the map.
    """

    def __init__(self, weights: OrientedWeights, *, cell_m: float, origin: tuple[float, float],
                 pad: int, miss: float = -1.0) -> None:
        self.cell_m = float(cell_m)
        self.origin = (float(origin[0]), float(origin[1]))
        self.pad = int(pad)
        self.miss = float(miss)
        self.shape = weights.w0.shape
        p = self.pad
        stack = weights.stack()
        self.padded = np.stack([
            cv2.copyMakeBorder(stack[0], p, p, p, p, cv2.BORDER_CONSTANT, value=miss),
            cv2.copyMakeBorder(stack[1], p, p, p, p, cv2.BORDER_CONSTANT, value=0.0),
            cv2.copyMakeBorder(stack[2], p, p, p, p, cv2.BORDER_CONSTANT, value=0.0),
        ]).astype(np.float32)
        self.padded.setflags(write=False)
        self.weights = weights
        self._flat = self.padded.reshape(3, -1)

    def world_to_padded(self, xy: np.ndarray) -> np.ndarray:
        """Continuous ``(col, row)`` in the padded maps of world points, shape (..., 2)."""
        return (np.asarray(xy, float) - self.origin) / self.cell_m - 0.5 + self.pad

    def padded_to_world(self, cr: np.ndarray) -> np.ndarray:
        """World ``(x, y)`` of padded ``(col, row)``, shape (..., 2)."""
        return (np.asarray(cr, float) - self.pad + 0.5) * self.cell_m + np.asarray(self.origin)

    # ------------------------------------------------------------ dense
    def templates(self, view: ViewPoints, heading_deg: float, scale: float = 1.0):
        """Point rasters for one heading: ``(T (3, h, w) float32, (dc0, dr0) int offsets)``."""
        a = math.radians(heading_deg)
        c, s = math.cos(a), math.sin(a)
        p = view.xy * (scale / self.cell_m)
        q = np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]])
        qi = np.rint(q).astype(np.int64)
        lo = qi.min(axis=0)
        hw = qi.max(axis=0) - lo + 1
        idx = (qi[:, 1] - lo[1]) * hw[0] + (qi[:, 0] - lo[0])
        phi = 2 * (view.theta + a)
        wt = view.weight / view.weight.sum()
        n = int(hw[0] * hw[1])
        T = np.stack([np.bincount(idx, wt, n), np.bincount(idx, wt * np.cos(phi), n),
                      np.bincount(idx, wt * np.sin(phi), n)]).reshape(3, hw[1], hw[0]).astype(np.float32)
        return T, (int(lo[0]), int(lo[1]))

    def dense(self, view: ViewPoints, heading_deg: float, box: tuple[int, int, int, int],
              scale: float = 1.0) -> np.ndarray:
        """Fitness with the camera at every cell of a box, for one heading (and scale).

        Only the map under the box and the camera's footprint is touched, so the cost
        follows the box, not the map (a prior window keeps it flat on large maps).

        Parameters
        ----------
        view : ViewPoints
        heading_deg : float
        box : tuple of int
            ``(col0, col1, row0, row1)``, inclusive, unpadded cells of the camera's ground point.
        scale : float

        Returns
        -------
        f : ndarray of float32, shape (row1 − row0 + 1, col1 − col0 + 1)
        """
        T, (dc0, dr0) = self.templates(view, heading_deg, scale)
        c0, c1, r0, r1 = box
        th, tw = T.shape[1:]
        p = self.pad
        out = None
        for k in range(3):
            crop = _crop(self.padded[k], r0 + dr0 + p, r1 + dr0 + th - 1 + p, c0 + dc0 + p,
                         c1 + dc0 + tw - 1 + p, self.miss if k == 0 else 0.0)
            r = cv2.matchTemplate(crop, T[k], cv2.TM_CCORR)
            out = r if out is None else out + r
        return out

    def cell_box(self, bounds: np.ndarray) -> tuple[int, int, int, int]:
        """Inclusive ``(col0, col1, row0, row1)`` of the cells whose centres lie in ``bounds`` (2, 2)."""
        b = np.asarray(bounds, float)
        lo = np.ceil((b[:, 0] - self.origin) / self.cell_m - 0.5 - 1e-9).astype(int)
        hi = np.floor((b[:, 1] - self.origin) / self.cell_m - 0.5 + 1e-9).astype(int)
        hi = np.maximum(hi, lo)
        return int(lo[0]), int(hi[0]), int(lo[1]), int(hi[1])

    def cell_centre(self, col: np.ndarray | float, row: np.ndarray | float) -> np.ndarray:
        """World ``(x, y)`` of unpadded cell centres, shape (..., 2)."""
        return np.stack([self.origin[0] + (np.asarray(col, float) + 0.5) * self.cell_m,
                         self.origin[1] + (np.asarray(row, float) + 0.5) * self.cell_m], axis=-1)


def _crop(a: np.ndarray, r0: int, r1: int, c0: int, c1: int, fill: float) -> np.ndarray:
    """``a[r0:r1+1, c0:c1+1]`` with ``fill`` where the range leaves ``a``."""
    h, w = a.shape
    out = np.full((r1 - r0 + 1, c1 - c0 + 1), fill, np.float32)
    rr0, rr1, cc0, cc1 = max(r0, 0), min(r1, h - 1), max(c0, 0), min(c1, w - 1)
    if rr0 <= rr1 and cc0 <= cc1:
        out[rr0 - r0:rr1 - r0 + 1, cc0 - c0:cc1 - c0 + 1] = a[rr0:rr1 + 1, cc0:cc1 + 1]
    return out


class OrientedFitness:
    """Vectorised fitness of candidate poses on one level (bilinear weights).

    Parameters
    ----------
    level : LevelMap
    view : ViewPoints
    heading_deg : float or None, keyword-only
        Fixed heading (candidates ``(x, y)``) or None (candidates carry the heading).
    scale : bool, keyword-only
        Candidates carry a fourth column, a scale factor of the point offsets
        (altitude error); needs ``heading_deg=None``.
    """

    def __init__(self, level: LevelMap, view: ViewPoints, *, heading_deg: float | None = None,
                 scale: bool = False) -> None:
        if len(view) == 0:
            raise NoFeaturesError("no edge point to match")
        self.level = level
        self.grid = None
        self.view = view
        self.heading_deg = heading_deg
        self.scale = bool(scale) and heading_deg is None
        self._p = view.xy / level.cell_m
        self._wt = (view.weight / view.weight.sum()).astype(np.float64)
        self.evaluations = 0

    @property
    def dims(self) -> int:
        """Columns of a candidate."""
        return 2 if self.heading_deg is not None else (4 if self.scale else 3)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Fitness of candidates ``X`` (n, dims): metres, degrees, scale; returns (n,)."""
        X = np.atleast_2d(np.asarray(X, float))
        self.evaluations += len(X)
        h = np.full(len(X), self.heading_deg) if self.heading_deg is not None else X[:, 2]
        k = X[:, 3] if self.scale else np.ones(len(X))
        return placed_scores(self.level, X[:, :2], h, self._p[None, :, :] * k[:, None, None], self.view.theta[None, :],
                             self._wt)


def placed_scores(level: LevelMap, xy: np.ndarray, heading_deg: np.ndarray, points: np.ndarray, theta: np.ndarray,
                  weight: np.ndarray) -> np.ndarray:
    """Equation (11) with direction of ``n`` placements of point sets on ``level``.

    Parameters
    ----------
    level : LevelMap
    xy : ndarray, shape (n, 2)
        Where each placement puts the view's origin (the camera's ground point), metres.
    heading_deg : ndarray, shape (n,)
        Each placement's heading, degrees.
    points : ndarray, shape (n, m, 2) or (1, m, 2)
        The points in the view's frame, in cells of ``level`` (one set per placement, or one
        for all).
    theta : ndarray, shape (n, m) or (1, m)
        Their edge directions in the view's frame, radians.
    weight : ndarray, shape (m,)
        Their weights, summing to 1.

    Returns
    -------
    ndarray, shape (n,)
    """
    a = np.radians(np.asarray(heading_deg, float))[:, None]
    c, s = np.cos(a), np.sin(a)
    px, py = points[..., 0], points[..., 1]
    base = level.world_to_padded(xy)
    qx = base[:, 0:1] + c * px - s * py
    qy = base[:, 1:2] + s * px + c * py
    phi = 2 * (theta + a)
    w0, w1, w2 = _bilinear(level, qx, qy)
    vals = w0 + np.cos(phi) * w1 + np.sin(phi) * w2
    return vals @ weight


def _bilinear(level: LevelMap, qx: np.ndarray, qy: np.ndarray) -> list[np.ndarray]:
    """The level's three weight maps, bilinear at padded cells ``(qx, qy)``."""
    _, h, w = level.padded.shape
    qx = np.clip(qx, 0.0, w - 1.001)
    qy = np.clip(qy, 0.0, h - 1.001)
    x0 = qx.astype(np.int64)
    y0 = qy.astype(np.int64)
    fx = qx - x0
    fy = qy - y0
    i = y0 * w + x0
    out = []
    for F in level._flat:
        top = F[i] * (1 - fx) + F[i + 1] * fx
        bot = F[i + w] * (1 - fx) + F[i + w + 1] * fx
        out.append(top * (1 - fy) + bot * fy)
    return out


def map_fields(level: LevelMap, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The level's three weight maps at world points, with their gradients and Hessians by
    central differences one cell wide (bilinear in between).

    Parameters
    ----------
    level : LevelMap
    xy : ndarray, shape (m, 2)
        Metres.

    Returns
    -------
    w : ndarray, shape (3, m)
    grad : ndarray, shape (3, m, 2)
        Per metre.
    hess : ndarray, shape (3, m, 2, 2)
        Per metre².
    """
    q = level.world_to_padded(xy)
    off = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], float)
    v = np.stack(_bilinear(level, q[None, :, 0] + off[:, 0:1], q[None, :, 1] + off[:, 1:2]))  # (3, 9, m)
    c = level.cell_m
    grad = np.stack([v[:, 1] - v[:, 2], v[:, 3] - v[:, 4]], axis=-1) / (2 * c)
    hxx = v[:, 1] - 2 * v[:, 0] + v[:, 2]
    hyy = v[:, 3] - 2 * v[:, 0] + v[:, 4]
    hxy = 0.25 * (v[:, 5] - v[:, 6] - v[:, 7] + v[:, 8])
    hess = np.stack([np.stack([hxx, hxy], -1), np.stack([hxy, hyy], -1)], -2) / (c * c)
    return v[:, 0], grad, hess
