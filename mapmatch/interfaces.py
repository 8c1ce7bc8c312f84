"""The four interfaces a map plugin composes, and the data that flows between them.

Data flows one way::

    image ──FeatureExtractor──▶ FeaturePixels ──PerspectiveRectifier──▶ TopView
          ──(heading)──▶ Fitness(MapSource.grid()) ──Optimiser──▶ pose

Plugins implement these with plain classes; the Protocols only document (and let
``isinstance`` check) what the :class:`~mapmatch.locator.Locator` calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .camera import Camera
from .grid import MapGrid
from .optimisers import Optimiser

__all__ = [
    "FeaturePixels",
    "TopView",
    "MapSource",
    "FeatureExtractor",
    "PerspectiveRectifier",
    "Optimiser",
]


@dataclass(frozen=True)
class FeaturePixels:
    """Feature pixels found in an image.

    Attributes
    ----------
    uv : ndarray of float, shape (n, 2)
        Pixel coordinates (column, row) of feature pixels.
    mask : ndarray of bool, shape (height / scale, width / scale) or None
        The feature mask they came from (for display and debugging).
    visible : ndarray of bool, shape (height / scale, width / scale) or None
        Pixels that show the mapped ground: where a map feature, had there been one,
        would have been found (carpet or paint; not a robot, a goal or the stands).
        Negative evidence (:mod:`mapmatch.coverage`) only counts what was visible.
        ``None``: the whole image.
    scale : int
        ``mask`` and ``visible`` are this many times smaller than the image: each of
        their pixels covers a ``scale × scale`` block (a shrunk look,
        :class:`~mapmatch.downsampling.Downsampled`). ``uv`` is always in image pixels.
    """

    uv: np.ndarray
    mask: np.ndarray | None = None
    visible: np.ndarray | None = None
    scale: int = 1


@dataclass(frozen=True)
class TopView:
    """Feature points on the ground, in the camera's ground frame.

    Attributes
    ----------
    points : ndarray of float, shape (m, 2)
        Ground offsets from the camera's ground point, metres: +x forward (the heading
        direction), +y to the left.
    weights : ndarray of float, shape (m,) or None
        Optional per-point weights (``None``: all equal).
    uv : ndarray of float, shape (m, 2) or None
        The pixels the points came from (lets a matcher re-project them under another
        camera attitude).
    """

    points: np.ndarray
    weights: np.ndarray | None = None
    uv: np.ndarray | None = None


@runtime_checkable
class MapSource(Protocol):
    """Gives the map as a grid (binary features, ``w`` of eq. 8, cell size, origin)."""

    def grid(self) -> MapGrid:
        """The map grid; called once per :class:`Locator`."""
        ...


@runtime_checkable
class FeatureExtractor(Protocol):
    """Image → feature pixels (soccer: line pixels; aerial: edges)."""

    def extract(self, image: np.ndarray) -> FeaturePixels:
        """Find feature pixels in an image of shape (height, width[, 3])."""
        ...


@runtime_checkable
class PerspectiveRectifier(Protocol):
    """Feature pixels + camera → top-view points in metres (inverse perspective map)."""

    def rectify(self, features: FeaturePixels, camera: Camera) -> TopView:
        """Project feature pixels onto the ground plane."""
        ...
