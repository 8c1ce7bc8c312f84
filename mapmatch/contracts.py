"""The contracts of the pipeline: the stages a plugin composes and the data between them.

Data flows one way::

    image ──FeatureExtractor──▶ FeaturePixels ──PerspectiveRectifier──▶ TopView
          ──HeadingEstimator──▶ HeadingEstimate ──Fitness(MapSource.grid())──▶ Optimiser ──▶ pose

Plugins implement these with plain classes; the Protocols state (and let ``isinstance``
check) what the :class:`~mapmatch.matcher.Matcher` calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from .geometry import Camera
    from .grid import MapGrid
    from .search import OptimiseResult

__all__ = [
    "FeaturePixels",
    "TopView",
    "HeadingEstimate",
    "MapSource",
    "FeatureExtractor",
    "PerspectiveRectifier",
    "HeadingEstimator",
    "Levelling",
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


@dataclass(frozen=True)
class HeadingEstimate:
    """A heading and where it came from.

    Attributes
    ----------
    heading_deg : float
        Heading, counter-clockwise from +x, in (−180, 180].
    source : str
        ``"hough"`` (from a line) or ``"prior"`` (no line qualified).
    line_angle_deg : float or None
        Direction of the longest line in the camera's ground frame, in [0, 180).
    line_length_px : float
        Its length in top-view cells (0 when none).
    """

    heading_deg: float
    source: str
    line_angle_deg: float | None = None
    line_length_px: float = 0.0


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



@runtime_checkable
class HeadingEstimator(Protocol):
    """Top view + compass prior → heading (soccer: the longest line, ``k·90°`` nearest the prior)."""

    def estimate(self, top: TopView, prior_deg: float) -> HeadingEstimate:
        """The heading of the camera whose top view is ``top``, given a prior in degrees."""
        ...


@runtime_checkable
class Levelling(Protocol):
    """Top view + nominal camera → the camera's unannounced ``(Δtilt, Δroll)``, degrees."""

    def estimate(self, top: TopView, camera: Camera) -> tuple[float, float]:
        """The tilt and roll corrections that make the top view look right."""
        ...


@runtime_checkable
class Optimiser(Protocol):
    """Maximises a vectorised objective over a box."""

    name: str

    def maximise(
        self,
        f: Objective,
        bounds: np.ndarray,
        *,
        rng: Any = None,
        steps: np.ndarray | None = None,
        record: bool = False,
    ) -> OptimiseResult:
        """Maximise ``f`` over ``bounds`` (shape (d, 2)).

        ``steps`` (shape (d,)) is the lattice spacing of the problem (map cell, degree),
        used by lattice-based optimisers; ``record`` asks for the per-iteration history.
        """
        ...
