"""From a search's hypotheses to the :class:`~mapmatch.result.LocateResult` a caller gets:
the best pose, its separated rival, its confidence and covariance (shared by every matcher)."""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..geometry import wrap_deg
from ..result import Hypothesis, LocateResult
from ..uncertainty import ConfidenceModel, protection_radius
from ..uncertainty.integrity import Evidence

__all__ = ["second_of", "confidence_of_hypotheses", "public", "assemble_result"]


def second_of(hyps: list[Hypothesis], separation_m: float) -> Hypothesis | None:
    """The first hypothesis after the best that lies at least ``separation_m`` from it."""
    best = hyps[0]
    return next((h for h in hyps[1:] if np.hypot(h.x - best.x, h.y - best.y) >= separation_m), None)


def confidence_of_hypotheses(hyps: list[Hypothesis], separation_m: float, model: ConfidenceModel) -> float:
    """``model``'s confidence of the best hypothesis against its best separated rival (by rank)."""
    second = second_of(hyps, separation_m)
    return model(float(hyps[0].order), None if second is None else float(second.order))


def public(h: Hypothesis) -> Hypothesis:
    """What a result reports of a hypothesis: its place, wrapped heading and score."""
    return Hypothesis(float(h.x), float(h.y), float(wrap_deg(h.heading_deg)), float(h.score))


def assemble_result(best: Hypothesis, *, evaluations: int, source: str, n_points: int, optimiser: str,
                    timings_ms: dict[str, float], second: Hypothesis | None, confidence: float,
                    covariance: np.ndarray | None, extra: dict[str, Any] | None = None,
                    finish: Callable[[LocateResult], dict[str, Any]] | None = None, found: bool = True,
                    evidence: Evidence | None = None, confident_at: float = 0.5,
                    protection_k: float | None = None, unbounded_m: float = math.inf,
                    systematic: np.ndarray | None = None) -> LocateResult:
    """The result of a located pose.

    Parameters
    ----------
    best : Hypothesis
        The answer (its ``attitude`` becomes the result's).
    evaluations : int
        Fitness evaluations spent.
    source : str
        Where the heading came from (``"hough"``, ``"prior"``, ``"search"``).
    n_points : int
        Feature points behind the fitness.
    optimiser : str
        Name of the optimiser that ran.
    timings_ms : dict of str to float
        Milliseconds per stage.
    second : Hypothesis or None
        The best separated rival.
    confidence : float
        In [0, 1]; the result is ``confident`` at ``confident_at`` and above (never when not
        ``found``).
    covariance : ndarray, shape (3, 3), or None
        Of ``(x, y, heading_deg)``: m², m·deg, deg².
    extra : dict, optional
        Plugin values.
    finish : callable, optional
        ``finish(result) -> dict`` of more plugin values (lat/lon of a georeferenced map).
    found : bool
        Whether there is an answer at all. False: ``x``, ``y``, ``heading_deg`` are NaN, the
        covariance None, the confidence 0, and the search's best place is kept in
        ``extra["rejected_pose"]`` (for debugging, and for a tracker's kidnap confirmation).
    evidence : Evidence, optional
        What the answer rests on.
    confident_at : float
        The confidence from which the answer is flagged confident.
    protection_k, unbounded_m : float
        The protection radius: ``protection_k`` σ of a confident answer's position
        covariance, ``unbounded_m`` for any other (None: no radius).
    systematic : ndarray, shape (3, 3), optional
        The share of ``covariance`` a camera error common to every frame adds (a focal
        length known to its σ), bounded on its own (:func:`~mapmatch.uncertainty.protection_radius`).
    """
    confident = bool(found and confidence >= confident_at)
    radius = None if protection_k is None else protection_radius(covariance, confident=confident, k=protection_k,
                                                                  unbounded_m=unbounded_m, systematic=systematic)
    extra = dict(extra or {})
    x, y, heading = float(best.x), float(best.y), float(wrap_deg(best.heading_deg))
    if not found:
        # no pose that looks real: the search's best place goes where only a debugger, or a
        # tracker confirming a kidnap over two frames, looks
        extra["rejected_pose"] = public(best).to_dict()
        x = y = heading = math.nan
        covariance, confidence, finish = None, 0.0, None
    res = LocateResult(
        # eq. 11 less the negative evidence can dip below −1 where nothing fits: the result's
        # score stays in eq. 11's range, as documented
        x=x, y=y, heading_deg=heading, score=min(max(float(best.score), -1.0), 1.0),
        evaluations=int(evaluations), heading_source=source, n_points=int(n_points), optimiser=optimiser,
        timings_ms=timings_ms, second=None if second is None else public(second),
        confidence=confidence, confident=confident, covariance=covariance,
        attitude=best.attitude, found=bool(found), evidence=evidence, protection_radius_m=radius,
        extra=extra,
    )
    if finish is not None:
        res = LocateResult(**{**res.__dict__, "extra": {**res.extra, **finish(res)}})
    return res
