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
    from .result import LocateResult
    from .search import OptimiseResult
    from .search.result import Objective

__all__ = [
    "FeaturePixels",
    "TopView",
    "HeadingEstimate",
    "MapSource",
    "MultiResolutionMapSource",
    "CacheableMapSource",
    "FeatureExtractor",
    "PerspectiveRectifier",
    "HeadingEstimator",
    "HeadingCandidates",
    "Levelling",
    "Optimiser",
    "Capabilities",
    "MatcherProtocol",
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
    boundary : ndarray of float, shape (k, 2), or None
        The field's boundary as the extractor found it, a polyline of image pixels (for
        display and debugging); None: not found or not reported.
    """

    uv: np.ndarray
    mask: np.ndarray | None = None
    visible: np.ndarray | None = None
    scale: int = 1
    boundary: np.ndarray | None = None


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
class MultiResolutionMapSource(MapSource, Protocol):
    """A map source that can also rasterise its map at another cell size (the polish reads a
    finer one: the paint's true width)."""

    def at_resolution(self, cell_m: float) -> MapSource:
        """The same map with cells of ``cell_m`` metres."""
        ...


@runtime_checkable
class CacheableMapSource(MapSource, Protocol):
    """A map source that names what its grid is built from, so that the grid can be cached on
    disk (:class:`~mapmatch.cache.MapCache`) and read back instead of rebuilt."""

    def cache_key(self) -> dict[str, Any]:
        """A JSON-able description that changes whenever the grid would (geometry, file
        digest, settings)."""
        ...

    def cache_files(self) -> list[str]:
        """The source files that build the grid (a changed builder never reads a stale grid)."""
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
class HeadingCandidates(HeadingEstimator, Protocol):
    """A heading estimator that also says which headings a view allows without a prior (no
    compass): soccer's line heading, ``k·90° − angle`` for every ``k``."""

    def candidates(self, top: TopView) -> np.ndarray:
        """Every heading (degrees, shape (k,)) the view's lines allow; empty when none does."""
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


@dataclass(frozen=True)
class Capabilities:
    """What a matcher can do beyond a global search of one image; a tracker reads these
    instead of guessing from signatures.

    Attributes
    ----------
    search_box : bool
        ``run(box=...)`` searches only a box around a prediction.
    seeds : bool
        ``run(optimiser=..., seeds=...)`` runs a given optimiser started at given positions.
    position_prior : bool
        ``run(position_prior=...)`` (and ``polish``) pay for leaving a predicted pose.
    attitude_reading : bool
        ``locate``/``observe(attitude_reading=...)`` take an attitude sensor's reading.
    observe : bool
        ``observe(image)`` extracts a frame once; ``run``/``polish(observed=...)`` reuse it.
    tracking_look : bool
        ``observe(tracking=True)``: a cheaper look at a frame whose pose is predicted.
    carry_attitude : bool
        ``observe(attitude=...)`` rectifies with a given ``(Δtilt, Δroll)``.
    polish : bool
        ``polish(image, pose=...)`` refines a given pose without a search.
    polish_alone : bool
        ``polish(alone=False)`` leaves out what the fix would be as a single frame's answer
        (``extra["confidence_alone"]``, ``extra["covariance_alone"]``): a tracker asks for it
        only on frames without odometry.
    second_look : bool
        ``run(second_look=False)`` turns off the matcher's own retry of an unsure search.
    geojson : bool
        ``geojson(result)`` gives an RFC 7946 Feature of a result (e.g. with the camera's
        footprint and uncertainty), which :meth:`~mapmatch.Locator.geojson` returns.
    """

    search_box: bool = False
    seeds: bool = False
    position_prior: bool = False
    attitude_reading: bool = False
    observe: bool = False
    tracking_look: bool = False
    carry_attitude: bool = False
    polish: bool = False
    polish_alone: bool = False
    second_look: bool = False
    geojson: bool = False


@runtime_checkable
class MatcherProtocol(Protocol):
    """One camera on one map: what :class:`~mapmatch.locator.Locator` and
    :class:`~mapmatch.tracking.Tracker` call. The core :class:`~mapmatch.matcher.Matcher`
    composes the stages above; a plugin may bring its own (the aerial plugin does).

    A matcher keeps no state between calls (one may serve many threads). The keyword
    arguments of ``run`` beyond ``heading_deg``, ``rng`` and ``record`` are those its
    ``capabilities`` declare.
    """

    camera: Camera
    grid: MapGrid
    capabilities: Capabilities

    def locate(self, image: np.ndarray, *, heading_deg: float, rng: Any = None,
               attitude_reading: tuple[float, float, float] | None = None) -> LocateResult:
        """Locate the camera in one image."""
        ...

    def run(self, image: np.ndarray, *, heading_deg: float, rng: Any = None, record: bool = False,
            **search: Any) -> tuple[LocateResult, Any]:
        """Locate the camera in one image; also return what each stage produced."""
        ...

    def for_tracking(self, *, heading_gate_deg: float, prior_weight: float | None, wide: bool) -> MatcherProtocol:
        """The matcher a tracker searches predicted frames with (the same map, no rebuild)."""
        ...
