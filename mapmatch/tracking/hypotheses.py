"""The tracker's pose hypotheses: the reported track, the map's twins and rivals a recheck
found, each with its running score, and the sequential test that decides which is reported."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..geometry import angle_diff_deg, wrap_deg
from ..result import Hypothesis, LocateResult
from .symmetry import Symmetry

__all__ = ["TrackHypothesis", "twinned", "merged", "agrees", "public", "ranked", "disambiguated", "contested"]


@dataclass
class TrackHypothesis:
    """One place the camera may be, followed frame to frame.

    Attributes
    ----------
    pose : ndarray, shape (3,)
        ``(x, y, heading_deg)``: metres and degrees, map frame.
    score : float
        Its fix's score this frame (eq. 11).
    ema : float
        Running mean of its scores (NaN: new).
    lead : float
        Its summed score lead over the reported hypothesis, less the drift (the
        sequential test of :func:`ranked`; not used for the reported one).
    rival : bool
        Found by a recheck elsewhere (not a twin of the track).
    attitude : (float, float) or None
        ``(Δtilt, Δroll)`` of its last fix, degrees.
    cov : ndarray, shape (3, 3), or None
        Its fused covariance (m², m·deg, deg²), when the tracker fuses.
    scale : float
        Its estimate of the odometry's distance scale error (a fraction; with
        ``odometry_scale_sigma``).
    scale_cov : ndarray, shape (4,), or None
        That estimate's covariance with ``(x, y, heading)`` (m, m, deg) and its variance (last);
        None: not yet estimated with this hypothesis (the tracker's estimate, uncorrelated).
    """

    pose: np.ndarray
    score: float
    ema: float = float("nan")
    lead: float = 0.0
    rival: bool = False
    attitude: tuple[float, float] | None = None
    cov: np.ndarray | None = None
    scale: float = 0.0
    scale_cov: np.ndarray | None = None

    def joint_cov(self) -> np.ndarray | None:
        """The covariance of ``(x, y, heading, scale)``, shape (4, 4), from ``cov`` and
        ``scale_cov`` (None without either)."""
        if self.cov is None or self.scale_cov is None:
            return None
        P = np.zeros((4, 4))
        P[:3, :3] = self.cov
        P[:3, 3] = P[3, :3] = self.scale_cov[:3]
        P[3, 3] = self.scale_cov[3]
        return P

    def set_joint_cov(self, P: np.ndarray) -> None:
        """Split a (4, 4) covariance of ``(x, y, heading, scale)`` into ``cov`` and ``scale_cov``."""
        self.cov, self.scale_cov = P[:3, :3].copy(), np.append(P[:3, 3], P[3, 3])

    def running(self, score: float, alpha: float) -> float:
        """The running score once this frame's ``score`` is added (weight ``alpha``)."""
        return float(score) if not np.isfinite(self.ema) else (1 - alpha) * self.ema + alpha * float(score)

    def update(self, score: float, alpha: float) -> None:
        """Add this frame's ``score`` to the running score."""
        self.ema, self.score = self.running(score, alpha), float(score)


def twinned(pose: np.ndarray, score: float, attitude: tuple[float, float] | None,
            symmetries: Sequence[Symmetry]) -> list[TrackHypothesis]:
    """A hypothesis at ``pose`` and one at each of its twins under the map's symmetries."""
    return [TrackHypothesis(pose, score, attitude=attitude)] + [TrackHypothesis(s.twin(pose), score, attitude=attitude)
                                                                for s in symmetries or ()]


def merged(hyps: list[TrackHypothesis], *, near_m: float = 0.15, near_deg: float = 10.0) -> list[TrackHypothesis]:
    """Hypotheses best first, without those that converged onto a better one."""
    kept: list[TrackHypothesis] = []
    for h in hyps:
        if not any(math.hypot(h.pose[0] - k.pose[0], h.pose[1] - k.pose[1]) < near_m
                   and abs(float(angle_diff_deg(h.pose[2], k.pose[2]))) < near_deg for k in kept):
            kept.append(h)
    return kept


def agrees(h: TrackHypothesis, compass: float, sigma: float) -> bool:
    """The hypothesis's heading is within 3 σ of the compass reading."""
    return abs(float(angle_diff_deg(h.pose[2], compass))) <= 3.0 * sigma


def public(h: TrackHypothesis) -> Hypothesis:
    """What a result reports of a hypothesis."""
    return Hypothesis(float(h.pose[0]), float(h.pose[1]), float(wrap_deg(h.pose[2])), float(h.score))


def ranked(out: list[tuple[LocateResult, TrackHypothesis]], *, takeover_margin: float, rival_drift: float,
           rival_drop: float) -> list[tuple[LocateResult, TrackHypothesis]]:
    """This step's fixes, the reported hypothesis first, the others by their lead.

    Each other hypothesis sums how much better than the reported one it fits, frame by
    frame, less ``rival_drift`` (a sequential test: a place odometry has not followed has
    to keep fitting better). It is reported once that lead passes ``takeover_margin``; a
    rival whose lead falls below ``−rival_drop`` is dropped (by the caller), a twin's lead
    stops there (only the compass or the view tells twins apart). ``out[0]`` is the
    reported hypothesis's fix; the leads are updated in place.
    """
    reported = out[0][0].score
    for r, h in out[1:]:
        h.lead = max(h.lead + float(r.score) - float(reported) - rival_drift, -rival_drop - 1e-9)
    rest = sorted(range(1, len(out)), key=lambda i: -out[i][1].lead)
    if rest and out[rest[0]][1].lead > takeover_margin:
        new, old = out[rest[0]][1], out[0][1]
        new.lead, old.lead = 0.0, 0.0
        return [out[rest[0]], out[0]] + [out[i] for i in rest[1:]]
    return [out[0]] + [out[i] for i in rest]


def disambiguated(hyps: list[TrackHypothesis], compass: float | None, sigma: float | None, *,
                  view_margin: float) -> list[TrackHypothesis]:
    """The hypotheses the compass and the view leave (never none; ``hyps[0]`` is reported).

    A hypothesis more than 3 σ from the compass goes (unless every one is: then the compass
    is not trusted), and so does one scoring ``view_margin`` below the best — except the
    reported one: it gives way only by the sequential test (:func:`ranked`) or a lost
    track, since one frame's fit of a fresh rival is no reason to drop the place odometry
    followed.
    """
    kept = hyps
    if compass is not None and sigma is not None and len(kept) > 1:
        ok = [h for h in kept if agrees(h, compass, sigma)]
        kept = ok or kept
    top = max(h.score for h in kept)
    reported = hyps[0]
    return [h for h in kept if h.score >= top - view_margin or h is reported]


def contested(hyps: list[TrackHypothesis], rival_margin: float) -> bool:
    """Whether another live hypothesis (a twin the compass has not ruled out, a rival) runs
    within ``rival_margin`` of the reported one: the track is not sure which place it is."""
    best = hyps[0]
    return any(np.isfinite(h.ema) and h.ema >= best.ema - rival_margin for h in hyps[1:])
