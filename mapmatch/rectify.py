"""Inverse perspective mapping of feature pixels onto the ground (``conventions.md``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera
from .interfaces import FeaturePixels, TopView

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
    """

    max_range_m: float = 4.5
    min_range_m: float = 0.0
    dedupe_m: float | None = None

    def rectify(self, features: FeaturePixels, camera: Camera) -> TopView:
        """Top-view points of the feature pixels, shape (m, 2), metres (camera ground frame)."""
        uv = np.asarray(features.uv, float).reshape(-1, 2)
        if len(uv) == 0:
            return TopView(np.zeros((0, 2)))
        ground, valid = camera.pixels_to_ground(uv, max_range_m=self.max_range_m)
        pts = ground[valid]
        if self.min_range_m > 0:
            pts = pts[np.hypot(pts[:, 0], pts[:, 1]) >= self.min_range_m]
        if self.dedupe_m:
            keys = np.floor(pts / self.dedupe_m).astype(np.int64)
            _, first = np.unique(keys, axis=0, return_index=True)
            pts = pts[np.sort(first)]
        return TopView(pts)
