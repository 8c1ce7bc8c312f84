"""How likely a located pose is right: a logistic of the peak's height and of its margin over
the best separated rival (one line seen, a view over the border, or two placements that
fit alike all give a low confidence)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Uncertainty", "confidence_of"]

# Calibrated on the soccer bench (`mapmatch bench --plugin soccer_field --frames 2000`, see
# docs/benchmarks.md): the logistic of the confidence.
_MARGIN_GAIN, _MARGIN_MID = 40.0, 0.06
_SCORE_GAIN, _SCORE_MID = 12.0, 0.45


@dataclass(frozen=True)
class Uncertainty:
    """Covariance of ``(x, y, heading)`` (m², m·deg, deg²), confidence in [0, 1] and its flag."""

    covariance: np.ndarray
    confidence: float
    confident: bool


def confidence_of(
    score: float,
    second_score: float | None,
    *,
    margin_mid: float = _MARGIN_MID,
    margin_gain: float = _MARGIN_GAIN,
    score_mid: float = _SCORE_MID,
    score_gain: float = _SCORE_GAIN,
    relative: bool = False,
) -> float:
    """Confidence in [0, 1] from the peak's score and the best separated rival's score.

    ``logistic(margin_gain · (margin − margin_mid)) · logistic(score_gain · (score − score_mid))``
    with ``margin = score − second_score`` (divided by ``score`` when ``relative``); the
    defaults are calibrated on the soccer bench.
    """
    margin = 1.0 if second_score is None else score - second_score
    if relative and second_score is not None:
        margin /= max(abs(score), 1e-9)
    return float(_logistic(margin_gain * (margin - margin_mid)) * _logistic(score_gain * (score - score_mid)))


def _logistic(t: float) -> float:
    """1 / (1 + e^−t), for any t (a score far below the range, e.g. ranked with a wild
    attitude's prior, would overflow ``math.exp``)."""
    return 1.0 / (1.0 + math.exp(-min(max(t, -700.0), 700.0))) if t == t else 0.0
