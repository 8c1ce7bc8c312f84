"""A search without a compass: which headings to search, and the map's symmetric twins of the
answer.

Without a prior, the view's lines still fix the heading up to the map's line symmetry (a soccer
field's 90°): the candidates are ``k·90° − angle`` of the longest line. A map that is its own
image under a half turn (a soccer field) needs only the candidates of half the circle: the
other half gives the twins of their answers, ``(−x, −y, h + 180°)``, which fit exactly as well.
A view without a line sweeps the headings of that half circle.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from ..contracts import HeadingCandidates, HeadingEstimator, TopView
from ..geometry import wrap_deg
from ..result import Hypothesis, LocateResult

__all__ = ["candidate_headings", "with_twins", "AMBIGUOUS_SYMMETRY"]

# the value of LocateResult.ambiguous when the answer is known only up to the map's symmetry
AMBIGUOUS_SYMMETRY = "symmetry"


def candidate_headings(estimator: HeadingEstimator, top: TopView, *, half_turn: bool) -> np.ndarray:
    """The headings to search without a compass, degrees, shape (k,); empty when the view's
    lines allow none (then the headings are swept).

    An estimator with :class:`~mapmatch.contracts.HeadingCandidates` lists them; any other is
    asked with four priors a quarter turn apart. With ``half_turn`` (the map is its own image
    under a half turn) only one of each pair half a turn apart is kept.
    """
    if isinstance(estimator, HeadingCandidates):
        cands = np.asarray(estimator.candidates(top), float).reshape(-1)
    else:
        est = [estimator.estimate(top, p) for p in (0.0, 90.0, 180.0, 270.0)]
        cands = np.array([e.heading_deg for e in est if e.source != "prior"], float)
    period = 180.0 if half_turn else 360.0
    out: list[float] = []
    for h in cands:
        h = float(wrap_deg(h))
        if all(min((h - o) % period, (o - h) % period) > 1e-6 for o in out):
            out.append(h)
    return np.array(out, float)


def with_twins(result: LocateResult, symmetries: Sequence[Any]) -> LocateResult:
    """``result`` with its twins under the map's ``symmetries`` as equal hypotheses.

    ``hypotheses`` becomes the answer and each twin, every one of weight ``1 / n`` and the
    answer's score, and ``ambiguous`` says ``"symmetry"``: nothing in one view tells them
    apart (a tracker's start region, or a compass, does).
    """
    n = 1 + len(symmetries)
    att = result.attitude
    first = Hypothesis(result.x, result.y, result.heading_deg, result.score, attitude=att, polished=True,
                       weight=1.0 / n)
    twins = []
    for s in symmetries:
        x, y, h = s.twin(np.array([result.x, result.y, result.heading_deg]))
        twins.append(Hypothesis(float(x), float(y), float(wrap_deg(h)), result.score, attitude=att, polished=True,
                                weight=1.0 / n))
    return replace(result, hypotheses=(first, *twins), ambiguous=AMBIGUOUS_SYMMETRY if twins else None)
