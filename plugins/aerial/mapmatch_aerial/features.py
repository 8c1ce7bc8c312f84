"""Season-robust edges of orthophotos and rectified camera views, and the map's weights.

The same :class:`EdgeExtractor` runs on the map and on the camera's top view, at the
same working resolution, so both see structure at the same scale.

Why these choices (each measured, see ``docs/aerial.md``):

* **colour structure tensor** (Di Zenzo): the per-band gradient tensors are summed, so
  an edge counts whichever band carries it (green field beside brown field), its sign
  does not matter (a lake dark one summer and bright the next gives the same edge) and
  the band order does not matter (RGB or BGR renderers agree);
* **log intensities**: a change of exposure or haze multiplies the values; in log it
  only shifts them, and gradients ignore shifts;
* **adaptive thresholds**: the edge threshold is a quantile of the strengths inside
  the valid area, so a dull and a contrasty epoch give comparable edge densities;
* **orientation**: each edge keeps its direction (mod 180°); the fitness rewards a
  camera edge near a map edge *of the same direction* (see :func:`orientation_weights`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mapmatch.grid import eq8_weights

__all__ = ["EdgeExtractor", "EdgeField", "OrientedWeights", "orientation_weights"]


@dataclass(frozen=True)
class EdgeField:
    """Edges of a raster.

    Attributes
    ----------
    mask : ndarray of bool, shape (rows, cols)
        Edge cells (thin, after non-maximum suppression).
    theta : ndarray of float32, shape (rows, cols)
        Gradient direction in radians, modulo π, measured from +col towards +row.
    strength : ndarray of float32, shape (rows, cols)
        Edge strength (square root of the tensor's larger eigenvalue).
    """

    mask: np.ndarray
    theta: np.ndarray
    strength: np.ndarray

    def straightness(self, sigma: float = 3.0) -> np.ndarray:
        """How straight the edges are around each cell, in [0, 1], shape (rows, cols).

        The mean doubled-angle direction vector of the edge cells within ``sigma`` cells:
        1 on a straight road or field boundary, lower on a winding shoreline or in crop
        texture (directions that disagree cancel).
        """
        m = self.mask.astype(np.float32)
        c = cv2.GaussianBlur(m * np.cos(2 * self.theta), (0, 0), sigma)
        s = cv2.GaussianBlur(m * np.sin(2 * self.theta), (0, 0), sigma)
        n = cv2.GaussianBlur(m, (0, 0), sigma)
        return np.clip(np.hypot(c, s) / np.maximum(n, 1e-6), 0.0, 1.0).astype(np.float32)

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(col, row)`` (k, 2), direction (k,) and strength (k,) of the edge cells."""
        r, c = np.nonzero(self.mask)
        return np.column_stack([c, r]).astype(np.float64), self.theta[r, c], self.strength[r, c]


@dataclass(frozen=True)
class EdgeExtractor:
    """Thin edges from the colour structure tensor with image-adaptive thresholds.

    Parameters
    ----------
    sigma : float
        Gaussian pre-smoothing, cells.
    integrate : float
        Smoothing of the tensor, cells (0 = none).
    keep : float
        Fraction of valid cells whose strength passes the high threshold
        (the strongest ``keep`` of the cells seed edges).
    low_ratio : float
        Hysteresis: low threshold as a fraction of the high one.
    log : bool
        Work on ``log(1 + value)`` (multiplicative lighting changes become shifts).
    luminance : bool
        Use one luminance channel instead of the colour tensor (the plain baseline).
    border : int
        Drop edges within this many cells of missing data (the data edge is not an edge).
    normalise : float
        Divide the strength by its local mean over a Gaussian window of this many cells
        (0 = off), so a faint field boundary in a dull region competes with a bright
        shoreline elsewhere: thresholds adapt locally, not just to the whole image.
    """

    sigma: float = 1.0
    integrate: float = 1.0
    keep: float = 0.14
    low_ratio: float = 0.5
    log: bool = True
    luminance: bool = False
    border: int = 2
    normalise: float = 8.0

    def extract(self, raster: np.ndarray, valid: np.ndarray | None = None) -> EdgeField:
        """Edges of a raster.

        Parameters
        ----------
        raster : ndarray, shape (rows, cols) or (rows, cols, bands)
            Values (any scale); NaN counts as missing.
        valid : ndarray of bool, shape (rows, cols), optional
            Cells with data (default: the finite cells).

        Returns
        -------
        EdgeField
        """
        img = np.asarray(raster)
        if img.ndim == 2:
            img = img[..., None]
        if valid is not None:
            ok = np.asarray(valid, bool)
        elif img.dtype.kind == "f":
            ok = np.isfinite(img).all(axis=2)
        else:
            ok = np.ones(img.shape[:2], bool)
        chans = self._channels(img, ok)
        jxx, jxy, jyy = self._tensor(chans, ok)
        half_tr = (jxx + jyy) / 2
        disc = np.sqrt(((jxx - jyy) / 2) ** 2 + jxy ** 2)
        strength = np.sqrt(np.maximum(half_tr + disc, 0.0)).astype(np.float32)
        theta = (0.5 * np.arctan2(2 * jxy, jxx - jyy)) % math.pi
        inner = self._inner(ok)
        score = self._local(strength, ok)
        mask = self._thin(score, theta.astype(np.float32), inner)
        return EdgeField(mask, theta.astype(np.float32), strength)

    # -------------------------------------------------------------- stages
    def _channels(self, img: np.ndarray, ok: np.ndarray):
        """Each band as float32 in turn (never all bands as float at once)."""
        if self.luminance:
            yield self._prepare(img.astype(np.float32).mean(axis=2), ok)
            return
        for k in range(img.shape[2]):
            yield self._prepare(img[..., k].astype(np.float32), ok)

    def _prepare(self, x: np.ndarray, ok: np.ndarray) -> np.ndarray:
        x = np.maximum(np.where(ok, x, 0.0), 0.0)
        x = np.log1p(x) if self.log else x / 255.0
        # fill missing cells with the mean so that blurring does not invent a data edge
        # (edges near the data border are dropped anyway)
        fill = float(x[ok].mean()) if ok.any() else 0.0
        return np.where(ok, x, fill).astype(np.float32)

    def _tensor(self, chans, ok: np.ndarray):
        jxx = jxy = jyy = 0.0
        for c in chans:
            if self.sigma > 0:
                c = cv2.GaussianBlur(c, (0, 0), self.sigma)
            gx = cv2.Sobel(c, cv2.CV_32F, 1, 0, ksize=3) / 8.0
            gy = cv2.Sobel(c, cv2.CV_32F, 0, 1, ksize=3) / 8.0
            jxx, jxy, jyy = jxx + gx * gx, jxy + gx * gy, jyy + gy * gy
        if self.integrate > 0:
            jxx, jxy, jyy = (cv2.GaussianBlur(j, (0, 0), self.integrate) for j in (jxx, jxy, jyy))
        return jxx, jxy, jyy

    def _local(self, strength: np.ndarray, ok: np.ndarray) -> np.ndarray:
        if self.normalise <= 0:
            return strength
        okf = ok.astype(np.float32)
        num = cv2.GaussianBlur(np.where(ok, strength, 0).astype(np.float32), (0, 0), self.normalise)
        den = cv2.GaussianBlur(okf, (0, 0), self.normalise)
        local = num / np.maximum(den, 1e-3)
        floor = 0.25 * float(strength[ok].mean()) if ok.any() else 1.0
        return (strength / np.maximum(local, floor)).astype(np.float32)

    def _inner(self, ok: np.ndarray) -> np.ndarray:
        if self.border <= 0 or ok.all():
            return ok
        k = 2 * self.border + 1
        return cv2.erode(ok.astype(np.uint8), np.ones((k, k), np.uint8), borderValue=0).astype(bool)

    def _thin(self, strength: np.ndarray, theta: np.ndarray, inner: np.ndarray) -> np.ndarray:
        vals = strength[inner]
        if vals.size == 0:
            return np.zeros(strength.shape, bool)
        hi = float(np.quantile(vals, 1.0 - self.keep))
        if not hi > 0:
            return np.zeros(strength.shape, bool)
        # Canny with our own gradients: non-maximum suppression across the edge direction
        # and hysteresis; scaled so the high threshold lands at 1000 (16-bit headroom)
        k = 1000.0 / hi
        s = np.where(inner, np.minimum(strength * k, 30000.0), 0.0)
        dx = (s * np.cos(theta)).astype(np.int16)
        dy = (s * np.sin(theta)).astype(np.int16)
        edges = cv2.Canny(dx, dy, 1000.0 * self.low_ratio, 1000.0, L2gradient=True)
        return (edges > 0) & inner


@dataclass(frozen=True)
class OrientedWeights:
    """The map's weights for the orientation-aware fitness, one cell each.

    A camera edge point with map-frame direction ``φ`` at cell ``q`` scores
    ``w0[q] + cos 2φ · w1[q] + sin 2φ · w2[q]``, which is equation (8)'s ``w`` at the
    distance of the nearest map edge, times ``(1 − β) + β·cos²(φ − θ_map)`` where that
    weight is positive (−1 stays −1 far from any edge).

    Attributes
    ----------
    w0, w1, w2 : ndarray of float32, shape (rows, cols)
        Rows grow with +y (south-up), as :class:`mapmatch.grid.MapGrid`.
    w : ndarray of float32, shape (rows, cols)
        Plain equation (8) weights.
    """

    w0: np.ndarray
    w1: np.ndarray
    w2: np.ndarray
    w: np.ndarray

    def stack(self) -> np.ndarray:
        """``(3, rows, cols)`` float32."""
        return np.stack([self.w0, self.w1, self.w2])


def orientation_weights(
    edges: EdgeField,
    *,
    max_d: float = 6.0,
    power: float = 2.0,
    beta: float = 1.0,
    miss: float = -1.0,
    flip_rows: bool = True,
    edge_weight: np.ndarray | None = None,
) -> OrientedWeights:
    """Equation (8) weights with the direction of the nearest map edge folded in.

    Parameters
    ----------
    edges : EdgeField
        Map edges, north-up (row 0 at the north) unless ``flip_rows`` is false.
    max_d, power : float, keyword-only
        Equation (8)'s largest tolerated distance (cells) and exponent.
    beta : float, keyword-only
        How much direction matters: 0 is plain equation (8), 1 multiplies by ``cos²Δ``.
    miss : float, keyword-only
        Weight beyond ``max_d`` (the paper: −1).
    flip_rows : bool, keyword-only
        Flip rows so that they grow with +y (north-up rasters).
    edge_weight : ndarray, shape (rows, cols), optional, keyword-only
        A factor per map edge cell (e.g. its straightness): the positive weight near an
        edge is multiplied by the factor of the nearest edge.

    Returns
    -------
    OrientedWeights
    """
    mask, theta = edges.mask, edges.theta
    if flip_rows:
        # rows now grow northwards; a direction measured towards +row flips its sign
        mask, theta = mask[::-1], (-theta[::-1]) % math.pi
        edge_weight = None if edge_weight is None else edge_weight[::-1]
    src = np.where(mask, 0, 255).astype(np.uint8)
    if not mask.any():
        w = np.full(mask.shape, miss, np.float32)
        z = np.zeros_like(w)
        return OrientedWeights(w, z, z, w)
    d, labels = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, cv2.DIST_MASK_5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    th_of_label = np.concatenate([[0.0], theta[mask]])  # labels number edge cells in scan order
    near_th = th_of_label[labels].astype(np.float32)
    w = eq8_weights(d, max_d=max_d, power=power)
    w = np.where(w < 0, np.float32(miss), w).astype(np.float32)
    if edge_weight is not None:
        ew_of_label = np.concatenate([[1.0], edge_weight[mask]])
        w = np.where(w > 0, w * ew_of_label[labels], w).astype(np.float32)
    pos = w > 0
    w0 = np.where(pos, w * (1 - beta / 2), w).astype(np.float32)
    half = np.where(pos, w * beta / 2, 0.0)
    w1 = (half * np.cos(2 * near_th)).astype(np.float32)
    w2 = (half * np.sin(2 * near_th)).astype(np.float32)
    return OrientedWeights(w0, w1, w2, w)
