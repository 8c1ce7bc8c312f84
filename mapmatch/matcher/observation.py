"""What one frame shows before any search, and what each look at it produced."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..contracts import FeaturePixels, HeadingEstimate, TopView
from ..errors import MapmatchError
from ..fitness import Fitness
from ..geometry import Camera
from ..result import Hypothesis
from ..search import OptimiseResult

__all__ = ["Observation", "Trace", "Look", "tilted", "checked_attitude"]


@dataclass(frozen=True)
class Observation:
    """What one image shows, before any search: its feature pixels and their top view.

    :meth:`Matcher.observe` makes it; :meth:`Matcher.run` takes it instead of the image
    when several searches look at the same frame (a tracker's hypotheses). ``attitude`` is
    the ``(Δtilt, Δroll)`` (degrees) the matcher's levelling found and ``top`` was
    rectified with (``(0, 0)`` without levelling). ``reading`` is an attitude sensor's
    ``(Δtilt, Δroll, σ)`` (degrees, from the camera's nominal attitude) when the caller
    gave one: then ``attitude`` is its ``(Δtilt, Δroll)``, and every polish of the frame
    starts there and pays for leaving it.
    """

    features: FeaturePixels
    top: TopView
    extract_ms: float
    ipm_ms: float
    attitude: tuple[float, float] = (0.0, 0.0)
    reading: tuple[float, float, float] | None = None


@dataclass
class Trace:
    """What one locate call saw and did (for figures and debugging)."""

    features: FeaturePixels | None = None
    top: TopView | None = None
    heading: HeadingEstimate | None = None
    fitness: Fitness | None = None
    optimised: OptimiseResult | None = None


@dataclass(frozen=True)
class Look:
    """One look at a frame: its hypotheses (best first), evaluations, what the polish worked
    on (a :class:`~mapmatch.matcher.refine.Polished`, or None), the heading's source, stage
    milliseconds, the trace (with the look's top view), the bounds and headings its global
    search covered, and its negative evidence (a :class:`~mapmatch.fitness.Coverage` of the
    look's top view and attitude, or None)."""

    hyps: list[Hypothesis]
    evals: int
    polish: Any
    source: str
    ms: dict[str, float]
    trace: Trace
    bounds: np.ndarray | None = None
    headings: int = 1
    coverage: Any = None


def tilted(camera: Camera, attitude: tuple[float, float]) -> Camera:
    """``camera`` with ``(Δtilt, Δroll)`` degrees added (itself for no correction).

    A correction may carry a nadir camera past 90°: the result is then the equivalent
    camera (:meth:`~mapmatch.geometry.Camera.with_attitude`), exact at every pose heading.
    """
    if attitude == (0.0, 0.0):
        return camera
    tilt, roll = camera.attitude_deg
    return camera.with_attitude(tilt + attitude[0], roll + attitude[1])


def checked_attitude(attitude: Any) -> tuple[float, float]:
    """``(Δtilt, Δroll)`` as two finite floats, degrees.

    Raises
    ------
    MapmatchError
        When ``attitude`` is not two finite numbers.
    """
    try:
        a = tuple(float(v) for v in attitude)
    except (TypeError, ValueError):
        a = ()
    if len(a) != 2 or not all(np.isfinite(a)):
        raise MapmatchError(f"attitude must be (dtilt_deg, droll_deg), two finite numbers, got {attitude!r}")
    return a  # type: ignore[return-value]
