"""The answer of a locate call."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["Hypothesis", "LocateResult"]


@dataclass(frozen=True)
class Hypothesis:
    """A pose hypothesis: ground point (metres), heading (degrees) and its score (eq. 11)."""

    x: float
    y: float
    heading_deg: float
    score: float


@dataclass(frozen=True)
class LocateResult:
    """A located pose.

    Attributes
    ----------
    x, y : float
        Ground point below the camera, map frame, metres.
    heading_deg : float
        Heading, counter-clockwise from +x, in (−180, 180].
    score : float
        Equation (11) at the pose, in [−1, 1].
    evaluations : int
        Fitness evaluations spent by the optimiser.
    heading_source : str
        ``"hough"``, ``"prior"`` or ``"search"`` (heading searched by the optimiser).
    n_points : int
        Feature points used in the fitness (``Σ p`` of eq. 10 in the paper preset).
    optimiser : str
        Name of the optimiser that ran.
    timings_ms : dict of str to float
        Milliseconds per stage: ``extract``, ``ipm``, ``heading``, ``optimise`` (the
        optimiser's global search), ``refine`` (polish and uncertainty), ``total``.
    second : Hypothesis or None
        Best evaluated pose at least ``separation_m`` away from this one.
    confidence : float or None
        In [0, 1]: how likely the pose is right (peak height and margin over ``second``).
    confident : bool or None
        ``confidence ≥ 0.5``; False means "do not trust this pose".
    covariance : ndarray, shape (3, 3), or None
        Covariance of ``(x, y, heading_deg)`` in m², m·deg and deg², from the fitness peak.
    extra : dict
        Plugin-specific values (e.g. ``lat``/``lon`` for aerial maps).
    """

    x: float
    y: float
    heading_deg: float
    score: float
    evaluations: int
    heading_source: str = "hough"
    n_points: int = 0
    optimiser: str = ""
    timings_ms: dict[str, float] = field(default_factory=dict)
    second: Hypothesis | None = None
    confidence: float | None = None
    confident: bool | None = None
    covariance: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        # plugin values (lat, lon, ...) read like attributes: result.lat
        extra = self.__dict__.get("extra", {})
        if name in extra:
            return extra[name]
        raise AttributeError(name)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready mapping (floats rounded to what is meaningful)."""
        d = asdict(self)
        extra = d.pop("extra")
        d.update(extra)
        return _jsonable(d)


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        # strict JSON has no NaN or infinity (a predicted frame's score): null
        return round(float(v), 6) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    return v
