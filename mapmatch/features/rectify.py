"""Inverse perspective mapping of feature pixels onto the ground (``conventions.md``)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..contracts import FeaturePixels, TopView
from ..geometry import Camera

__all__ = ["GroundRectifier"]


@dataclass(frozen=True)
class GroundRectifier:
    """Project feature pixels onto z = 0 by the conventions' formula run backwards.

    Parameters
    ----------
    max_range_m : float
        Points farther than this from the camera's ground point are dropped (the
        paper's robot "sees 4.5 m accurately").
    min_range_m : float
        Points nearer than this are dropped (the robot's own feet).
    dedupe_m : float or None
        If set, points are merged on a grid of this size (metres), keeping one per
        cell, so that the many pixels of a near line do not outweigh far lines.
    max_feature_width_m : float or None
        If set, drop points of solid top-view blobs wider than this: a white robot or a
        goal post stands up, so its pixels project to a wide wedge on the ground, while a
        painted line stays thin.
    blob_cell_m : float
        Raster cell of that blob test, metres.
    """

    max_range_m: float = 4.5
    min_range_m: float = 0.0
    dedupe_m: float | None = None
    max_feature_width_m: float | None = None
    blob_cell_m: float = 0.05

    def rectify(self, features: FeaturePixels, camera: Camera) -> TopView:
        """Top-view points of the feature pixels, shape (m, 2), metres (camera ground frame)."""
        uv = np.asarray(features.uv, float).reshape(-1, 2)
        if len(uv) == 0:
            return TopView(np.zeros((0, 2)))
        ground, valid = camera.pixels_to_ground(uv, max_range_m=self.max_range_m)
        if self.min_range_m > 0:
            valid &= ~(np.hypot(ground[:, 0], ground[:, 1]) < self.min_range_m)
        # np.compress: boolean row indexing of (n, 2) arrays is ~10× slower
        pts, uv = np.compress(valid, ground, axis=0), np.compress(valid, uv, axis=0)
        if self.max_feature_width_m and len(pts):
            keep = ~self._in_blobs(pts)
            pts, uv = np.compress(keep, pts, axis=0), np.compress(keep, uv, axis=0)
        if self.dedupe_m:
            keys = np.floor(pts / self.dedupe_m).astype(np.int64)
            _, first = np.unique(keys, axis=0, return_index=True)
            first = np.sort(first)
            pts, uv = pts[first], uv[first]
        return TopView(pts, uv=uv)

    def _in_blobs(self, pts: np.ndarray) -> np.ndarray:
        """Which points lie in (or next to) a solid region wider than ``max_feature_width_m``."""
        cell = self.blob_cell_m
        R = int(np.ceil(self.max_range_m / cell)) + 1
        n = 2 * R + 1
        idx = np.floor(pts / cell).astype(np.int64) + R
        # each point's cell, clamped onto the raster, as a flat index: np.clip and indexing by
        # two strided columns are several times slower
        flat = np.minimum(np.maximum(idx[:, 1], 0), 2 * R) * n + np.minimum(np.maximum(idx[:, 0], 0), 2 * R)
        img = np.zeros(n * n, np.uint8)
        img[flat] = 1
        k = int(np.ceil(self.max_feature_width_m / cell)) + 1
        blobs = cv2.morphologyEx(img.reshape(n, n), cv2.MORPH_OPEN, np.ones((k, k), np.uint8))
        if not cv2.countNonZero(blobs):
            return np.zeros(len(pts), bool)
        blobs = cv2.dilate(blobs, np.ones((5, 5), np.uint8))
        return blobs.reshape(-1)[flat].astype(bool)
