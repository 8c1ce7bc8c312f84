"""The dense scan of one pyramid level in the Fourier domain: the map's spectrum once per
box, one template spectrum per heading and scale.

:meth:`~mapmatch_aerial.fitness.LevelMap.dense` correlates the three oriented weight maps
with a view's point rasters (``cv2.matchTemplate``: three correlations, each transforming
the map crop again). A search over many headings and scales (no compass, an uncertain
altitude) would transform the same map every time; :class:`SpectralScan` transforms once a
crop that holds every template it will place, then spends one forward transform per
channel of a template and one inverse per heading and scale. The values are those of
:meth:`LevelMap.dense` (the same sums, in float32). A large box is cut into tiles, so the
spectra stay bounded (about 100 MB at most) whatever the map.
"""

from __future__ import annotations

import math
from typing import Iterable

import cv2
import numpy as np

from .fitness import LevelMap, ViewPoints, _crop

__all__ = ["SpectralScan", "template_extent"]

# the largest box side scanned as one transform, cells (larger boxes are tiled)
_TILE = 768


def _cells(view: ViewPoints, heading_deg: float, scale: float, cell_m: float) -> np.ndarray:
    """The points' cell offsets ``(dcol, drow)`` from the camera's cell, shape (k, 2) int."""
    a = math.radians(heading_deg)
    c, s = math.cos(a), math.sin(a)
    p = view.xy * (scale / cell_m)
    return np.rint(np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]])).astype(np.int64)


def template_extent(view: ViewPoints, headings: Iterable[float], scales: Iterable[float],
                    cell_m: float) -> tuple[int, int, int, int]:
    """The cell offsets ``(col_lo, col_hi, row_lo, row_hi)`` that every template of ``view``
    at these headings and scales fits in (relative to the camera's cell)."""
    lo = np.array([np.iinfo(np.int64).max] * 2)
    hi = -lo
    for k in scales:
        for h in headings:
            q = _cells(view, float(h), float(k), cell_m)
            lo, hi = np.minimum(lo, q.min(axis=0)), np.maximum(hi, q.max(axis=0))
    return int(lo[0]), int(hi[0]), int(lo[1]), int(hi[1])


class SpectralScan:
    """Eq. (11) with direction for every cell of a box, at any heading and scale.

    Parameters
    ----------
    level : LevelMap
        The pyramid level.
    box : tuple of int
        ``(col0, col1, row0, row1)``, inclusive, unpadded cells of the camera's ground point.
    extent : tuple of int, keyword-only
        ``(col_lo, col_hi, row_lo, row_hi)``: every template placed lies within these cell
        offsets of the camera's cell (:func:`template_extent`); points beyond are left out.
    """

    def __init__(self, level: LevelMap, box: tuple[int, int, int, int], *,
                 extent: tuple[int, int, int, int]) -> None:
        self.level = level
        self.box = tuple(int(b) for b in box)
        self.extent = tuple(int(e) for e in extent)
        c0, c1, r0, r1 = self.box
        self.shape = (r1 - r0 + 1, c1 - c0 + 1)
        self._tiles = [_Tile(level, (a, min(a + _TILE - 1, c1), b, min(b + _TILE - 1, r1)), self.extent)
                       for b in range(r0, r1 + 1, _TILE) for a in range(c0, c1 + 1, _TILE)]

    def dense(self, view: ViewPoints, heading_deg: float, scale: float = 1.0) -> np.ndarray:
        """The fitness with the camera at every cell of the box, for one heading and scale.

        Parameters
        ----------
        view : ViewPoints
        heading_deg : float
        scale : float
            Factor on the points' offsets (an altitude error).

        Returns
        -------
        f : ndarray of float32, shape (row1 − row0 + 1, col1 − col0 + 1)
        """
        q = _cells(view, heading_deg, scale, self.level.cell_m)
        cl, ch, rl, rh = self.extent
        keep = (q[:, 0] >= cl) & (q[:, 0] <= ch) & (q[:, 1] >= rl) & (q[:, 1] <= rh)
        rows, cols = rh - rl + 1, ch - cl + 1
        idx = (q[keep, 1] - rl) * cols + (q[keep, 0] - cl)
        wt = view.weight[keep] / view.weight.sum()
        phi = 2 * (view.theta[keep] + math.radians(heading_deg))
        planes = [np.bincount(idx, v, rows * cols).reshape(rows, cols).astype(np.float32)
                  for v in (wt, wt * np.cos(phi), wt * np.sin(phi))]
        if len(self._tiles) == 1:
            return self._tiles[0].correlate(planes)
        out = np.empty(self.shape, np.float32)
        c0, _, r0, _ = self.box
        for t in self._tiles:
            a0, a1, b0, b1 = t.box
            out[b0 - r0:b1 - r0 + 1, a0 - c0:a1 - c0 + 1] = t.correlate(planes)
        return out


class _Tile:
    """One tile of a scan: the spectra of the map crop under it."""

    def __init__(self, level: LevelMap, box: tuple[int, int, int, int], extent: tuple[int, int, int, int]) -> None:
        self.box = box
        c0, c1, r0, r1 = box
        cl, ch, rl, rh = extent
        self.shape = (r1 - r0 + 1, c1 - c0 + 1)
        rows, cols = self.shape[0] + rh - rl, self.shape[1] + ch - cl
        self.size = (cv2.getOptimalDFTSize(rows), cv2.getOptimalDFTSize(cols))
        p = level.pad
        # real spectra in OpenCV's packed (CCS) layout: half the work of complex ones
        self.spectra = []
        for k in range(3):
            crop = np.zeros(self.size, np.float32)
            crop[:rows, :cols] = _crop(level.padded[k], r0 + rl + p, r1 + rh + p, c0 + cl + p, c1 + ch + p,
                                       level.miss if k == 0 else 0.0)
            self.spectra.append(cv2.dft(crop))
        # the template's buffer: every plane of a scan has the extent's shape, so the zeros
        # around it stay zeros (a scan is one search's, never shared between threads)
        self._buffer = np.zeros(self.size, np.float32)

    def correlate(self, planes: list[np.ndarray]) -> np.ndarray:
        """The three template planes correlated with the crop and summed, shape of the tile."""
        acc = None
        n = planes[0].shape[0]
        t = self._buffer
        for spectrum, plane in zip(self.spectra, planes):
            t[:plane.shape[0], :plane.shape[1]] = plane
            s = cv2.mulSpectrums(spectrum, cv2.dft(t, nonzeroRows=n), 0, conjB=True)
            if acc is None:
                acc = s
            else:
                cv2.add(acc, s, dst=acc)
        out = cv2.dft(acc, flags=cv2.DFT_INVERSE | cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE)
        return out[:self.shape[0], :self.shape[1]]
