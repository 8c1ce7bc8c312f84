"""The answer of a locate call: the pose, its hypotheses and how sure it is."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["AttitudeCorrection", "Hypothesis", "LocateResult"]


@dataclass(frozen=True)
class AttitudeCorrection:
    """How far the camera a fix found is from the nominal one (``camera.json``).

    Attributes
    ----------
    tilt_deg, roll_deg : float
        Tilt and roll to add to the nominal camera's, degrees.
    height_scale : float
        Factor on the nominal camera height (1: as told).
    """

    tilt_deg: float = 0.0
    roll_deg: float = 0.0
    height_scale: float = 1.0


@dataclass(frozen=True)
class Hypothesis:
    """A pose hypothesis: ground point (metres), heading (degrees) and its score (eq. 11).

    Attributes
    ----------
    x, y : float
        Ground point below the camera, map frame, metres.
    heading_deg : float
        Heading, counter-clockwise from +x, degrees.
    score : float
        What the hypothesis reports: equation (11), less the negative evidence where the
        matcher uses it.
    rank : float or None
        What hypotheses are ordered by, when it differs from ``score`` (the score less the
        priors a search paid, e.g. on the camera's attitude); None: ``score``.
    attitude : AttitudeCorrection or None
        The camera attitude the hypothesis assumes, when the search estimated it (None:
        the nominal camera).
    polished : bool
        Whether a polish (a local refinement of the full pose) found it.
    weight : float or None
        Its share of the belief among a result's ``hypotheses`` (the map's symmetric twins
        share it equally); None: not weighed.
    """

    x: float
    y: float
    heading_deg: float
    score: float
    rank: float | None = None
    attitude: AttitudeCorrection | None = None
    polished: bool = False
    weight: float | None = None

    @property
    def order(self) -> float:
        """The value hypotheses are ranked by: ``rank``, or ``score`` when there is none."""
        return self.score if self.rank is None else self.rank

    def to_dict(self) -> dict[str, float]:
        """``x``, ``y``, ``heading_deg`` and ``score`` (and ``weight``, when weighed) as a
        JSON-ready mapping."""
        d = {"x": self.x, "y": self.y, "heading_deg": self.heading_deg, "score": self.score}
        if self.weight is not None:
            d["weight"] = self.weight
        return d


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
        In [0, 1]: the probability that the pose is right (within the plugin's success
        tolerance), from the evidence behind it (:class:`~mapmatch.uncertainty.Evidence`),
        calibrated on the plugin's benches, failure modes included.
    confident : bool or None
        ``confidence`` at or above the plugin's calibrated threshold (and found); False
        means "do not trust this pose".
    covariance : ndarray, shape (3, 3), or None
        Covariance of ``(x, y, heading_deg)`` in m², m·deg and deg², from the fitness peak.
    attitude : AttitudeCorrection or None
        The camera attitude the polish found with the pose (None without a polish).
    found : bool
        False: there is no answer (the view fits the map nowhere well enough, explains too
        little of it, or shows too little of what the map holds there); then ``x``, ``y``
        and ``heading_deg`` are NaN, ``covariance`` is None, ``confidence`` is 0 and the
        search's best place is in ``extra["rejected_pose"]`` (no pose to use; a
        :class:`~mapmatch.tracking.Tracker` with ``confirm_rejected`` lets the next frame's
        answer agree with it).
    evidence : Evidence or None
        What the answer rests on (:class:`~mapmatch.uncertainty.Evidence`).
    protection_radius_m : float or None
        The radius the position error exceeds with probability at most 1 %, metres: a few σ
        of the covariance for a confident answer, the map's diagonal for any other.
    hypotheses : tuple of Hypothesis
        Without a compass on a symmetric map: the answer and its twins (a soccer field's
        ``(−x, −y, h + 180°)``), of equal weight; empty otherwise (a tracker's: every live
        hypothesis).
    ambiguous : str or None
        ``"symmetry"``: the pose is known only up to the map's symmetry (``hypotheses`` holds
        the twins; ``confidence`` and ``confident`` judge the answer up to that symmetry,
        against rivals elsewhere); None: not ambiguous.
    extra : dict
        Plugin-specific values (e.g. ``lat``/``lon`` for aerial maps); the core matcher's
        answers carry ``view_extent_m``, the ground its view's features span (metres,
        :func:`~mapmatch.features.view_extent_m`), which a tracker's ``sure_extent_m`` reads.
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
    attitude: AttitudeCorrection | None = None
    found: bool = True
    evidence: Any = None
    protection_radius_m: float | None = None
    hypotheses: tuple[Hypothesis, ...] = ()
    ambiguous: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        # plugin values (lat, lon, ...) read like attributes: result.lat
        extra = self.__dict__.get("extra", {})
        if name in extra:
            return extra[name]
        raise AttributeError(name)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready mapping at full precision (``json.dumps`` writes each float's shortest
        text that reads back to the same double: a variance of 1e-9 m² stays 1e-9)."""
        d = asdict(self)
        extra = d.pop("extra")
        attitude = d.pop("attitude")
        d.pop("evidence", None)
        if self.evidence is not None:
            d["evidence"] = self.evidence.to_dict()
        for k, v in self.__dict__.items():  # hypotheses as their four public numbers
            if isinstance(v, Hypothesis):
                d[k] = v.to_dict()
            elif isinstance(v, tuple) and v and all(isinstance(h, Hypothesis) for h in v):
                d[k] = [h.to_dict() for h in v]
        if attitude is not None:
            d.update({"tilt_correction_deg": attitude["tilt_deg"], "roll_correction_deg": attitude["roll_deg"],
                      "height_scale": attitude["height_scale"]})
        d.update(extra)
        return _jsonable(d)


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        # strict JSON has no NaN or infinity (a predicted frame's score): null
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    return v
