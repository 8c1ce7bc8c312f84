"""How likely a located pose is right: a logistic of the peak's height and of its margin over
the best separated rival (one line seen, a view over the border, or two placements that
fit alike all give a low confidence).

The logistic's four numbers depend on the map and the features; each plugin calibrates its
own :class:`ConfidenceModel` on its bench (the soccer plugin's in its ``tuning.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import param, validate
from .integrity import Evidence, IntegrityModel

__all__ = ["Calibration", "ConfidenceModel", "Uncertainty", "confidence_of", "protection_radius", "within_probability"]


@dataclass(frozen=True)
class ConfidenceModel:
    """``logistic(margin_gain · (margin − margin_mid)) · logistic(score_gain · (score − score_mid))``
    with ``margin = score − rival`` (divided by ``score`` when ``relative``); 1 without a rival.

    The defaults are a starting point for maps of thin lines scored by eq. (11) (they were
    first fitted on the soccer bench); a plugin declares its own calibration.
    """

    margin_mid: float = param(0.06, float, doc="margin over the rival at which the margin factor is ½")
    margin_gain: float = param(40.0, float, low=0, doc="steepness of the margin factor")
    score_mid: float = param(0.45, float, doc="score at which the score factor is ½")
    score_gain: float = param(12.0, float, low=0, doc="steepness of the score factor")
    relative: bool = param(False, bool, doc="the margin as a fraction of the score")

    def __post_init__(self) -> None:
        validate(self)

    def __call__(self, score: float, second_score: float | None) -> float:
        """Confidence in [0, 1] of a peak scoring ``score`` against a rival's ``second_score``."""
        return confidence_of(score, second_score, margin_mid=self.margin_mid, margin_gain=self.margin_gain,
                             score_mid=self.score_mid, score_gain=self.score_gain, relative=self.relative)


@dataclass(frozen=True)
class Calibration:
    """A plugin's fitted uncertainty: the covariance's scale and the confidence model.

    Attributes
    ----------
    kappa : float
        ``κ`` of :func:`~mapmatch.uncertainty.peak_covariance`: the 1-σ ellipse of a
        calibrated plugin holds the truth in 68 % of its bench's frames.
    confidence : ConfidenceModel
        The logistic that turns a peak and its rival into a confidence.
    integrity : IntegrityModel
        The verdict on an answer's evidence: found, and the probability it is right.
    use_integrity : bool
        Whether the integrity model gives the confidence (and decides ``found``).
    confident_at : float
        The integrity model's confidence from which an answer is flagged ``confident``
        (the confidence model's answers are confident from 0.5).
    protection_k : float
        The protection radius of a confident answer in σ of its covariance's larger axis.
    min_view_extent_m : float or None
        An answer from a view whose feature points span less ground than this (the
        larger side of their box in the camera's ground frame, metres) is at most
        ``small_view_confidence`` confident: a corner or a line seen alone fits every
        repeat of it on the map. None: no such cap.
    small_view_confidence : float
        That cap.
    found_extent_m : float or None
        With the integrity model, an answer from a view spanning less than this (metres) is
        not found: a few centimetres of paint fit every line of the map. None: no such rule.
    camera_sigma_scale : float
        A polished answer's covariance marginalises the polish's camera corrections
        (Δtilt, Δroll, height scale) with their priors' σ times this (``nuisance`` of
        :func:`~mapmatch.uncertainty.peak_covariance`); 0 holds them at the polished values.
    alone_camera_sigma_scale : float
        A polished fix (a tracker's) also says how sure it would be as a single frame's
        answer (``extra["confidence_alone"]``: the integrity model's verdict with the rival
        unknown) and, with this > 0, carries its covariance with the camera known to its
        priors' σ times this alone (``extra["covariance_alone"]``: the view's own fit of the
        camera not trusted, ``camera_from_view=False`` of
        :func:`~mapmatch.uncertainty.marginal_covariance`). 0: no such covariance.
    confident_within_m : float or None
        When an answer's covariance includes the camera's uncertainty (``camera.json``
        states ``tilt_sigma_deg``, ``roll_sigma_deg`` or ``height_sigma_m``, or
        ``camera_sigma_scale`` > 0), its confidence is multiplied by the probability that
        the covariance puts the truth within this radius, metres (the plugin's "right";
        :func:`within_probability`). None: not applied.
    within_held : bool
        With ``confident_within_m``, the same for a confident answer whose covariance holds
        the camera as told (no σ stated), once a polish started ``confident_within_m`` away
        along the covariance's longer axis stays there and fits as well (within
        ``ridge_tolerance`` of the score): a view of one straight line fits anywhere along
        it, which the view's own evidence may miss (its best separated rival is the search's,
        not polished). A fit that pulls both starts back keeps its confidence: its curvature
        is flat only at the finite differences' scale.
    ridge_tolerance : float
        The score a polish off the answer may lose and still count as fitting as well.
    max_looks_spread_m : float or None
        An answer whose looks at other attitudes (the matcher's second looks) fit as well
        farther than this away, metres (``extra["looks_spread_m"]``), is at most
        ``spread_confidence`` confident: the view trades the camera's attitude for its
        place. None: no such cap.
    spread_confidence : float
        That cap.
    held_scale, held_gain, held_cap_sigmas : float
        A global answer whose covariance holds the camera at the polished attitude (no σ
        told, ``camera_sigma_scale`` 0) is scaled by ``held_scale + held_gain × min(c,
        held_cap_sigmas)``, ``c`` the polish's camera correction in σ of its priors: a camera
        the polish had to move is less sure of its place than the curvature at the moved
        camera says (on the soccer benches the 1-σ ellipse held 88 % of the answers the polish
        hardly moved and 53 % of those it moved 1–2 σ). A tracker's polished fixes keep the
        covariance they are fused with, and a tracker divides a global answer's factor out
        (``extra["held_factor"]``) before it fuses one: its noise scales are fitted on the
        curvature's covariance.
    """

    kappa: float = param(1.4, float, low=0, low_open=True, doc="scale of the peak covariance")
    confidence: ConfidenceModel = ConfidenceModel()
    integrity: IntegrityModel = IntegrityModel()
    use_integrity: bool = param(False, bool, doc="confidence and found from the integrity model "
                                                 "(False: the confidence model, every answer found)")
    confident_at: float = param(0.5, float, low=0, high=1, doc="an answer judged by the integrity model is confident at this "
                                                                "confidence and above")
    protection_k: float = param(3.5, float, low=1, high=100,
                                doc="the protection radius of a confident answer is this many σ of its position "
                                    "covariance's larger axis (fitted so that it holds in 99 % of answers)")
    min_view_extent_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                            doc="an answer from a view spanning less ground than this is at most "
                                                "small_view_confidence confident (None: no cap)")
    small_view_confidence: float = param(0.5, float, low=0, high=1,
                                         doc="the confidence cap of an answer from a view under min_view_extent_m")
    found_extent_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                         doc="with the integrity model, an answer from a view spanning less ground "
                                             "than this is not found (None: no such rule)")
    camera_sigma_scale: float = param(0.0, float, low=0, high=100,
                                      doc="a polished answer's covariance marginalises its camera corrections with "
                                          "their priors' σ times this (0: held at the polished values)")
    alone_camera_sigma_scale: float = param(0.0, float, low=0, high=100,
                                            doc="a polished fix also carries its covariance with the camera known "
                                                "to its priors' σ times this alone (extra['covariance_alone']; 0: "
                                                "not computed)")
    confident_within_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                             doc="an answer whose covariance includes the camera's uncertainty has "
                                                 "its confidence multiplied by the chance that the covariance puts "
                                                 "the truth this close (None: not applied)")
    within_held: bool = param(False, bool,
                              doc="with confident_within_m, a confident answer whose covariance holds the "
                                  "camera as told and would not stay confident after that chance is polished "
                                  "again confident_within_m either way along its longer axis; where a start "
                                  "stays away and fits as well (ridge_tolerance), a view of one straight line, "
                                  "its confidence is multiplied by that chance")
    ridge_tolerance: float = param(0.01, float, low=0, high=1,
                                   doc="how much worse (in score) a polish off the answer may fit and still show "
                                       "the fit holds there as well (within_held)")
    max_looks_spread_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                             doc="an answer whose looks at other attitudes fit as well farther "
                                                 "than this away is at most spread_confidence confident (None: "
                                                 "no cap)")
    spread_confidence: float = param(0.5, float, low=0, high=1,
                                     doc="the confidence cap of an answer over max_looks_spread_m")
    held_scale: float = param(1.0, float, low=0, low_open=True, high=100,
                              doc="a global answer's held covariance (camera at the polished attitude) is "
                                  "scaled by this plus held_gain per σ of the polish's camera correction")
    held_gain: float = param(0.0, float, low=0, high=100,
                             doc="the held covariance's scale per σ of the polish's camera correction")
    held_cap_sigmas: float = param(1.0, float, "σ", low=0, high=100,
                                   doc="the camera correction counts up to this many σ in the held scale")

    def __post_init__(self) -> None:
        validate(self)

    def held_factor(self, correction_sigmas: float) -> float:
        """The scale of a global answer's held covariance for a camera correction of
        ``correction_sigmas`` σ (NaN, none: 0)."""
        c = correction_sigmas if math.isfinite(correction_sigmas) else 0.0
        return self.held_scale + self.held_gain * min(max(c, 0.0), self.held_cap_sigmas)

    def found(self, evidence: Evidence, *, extent_m: float | None = None) -> bool:
        """Whether the integrity model finds an answer in ``evidence`` from a view spanning
        ``extent_m`` metres (None: not judged by its extent): not under ``found_extent_m``."""
        small = self.found_extent_m is not None and extent_m is not None and extent_m < self.found_extent_m
        return self.integrity.found(evidence) and not small

    def confident_from(self, *, integrity: bool = True) -> float:
        """The confidence from which an answer is flagged ``confident``: ``confident_at``
        when the integrity model judges it (``use_integrity`` and ``integrity``), else the
        confidence model's midpoint, 0.5."""
        return self.confident_at if (self.use_integrity and integrity) else 0.5


@dataclass(frozen=True)
class Uncertainty:
    """Covariance of ``(x, y, heading)`` (m², m·deg, deg²), confidence in [0, 1], its flag
    (set from ``confident_at``), whether there is an answer at all, the evidence behind it, and
    the held scale the covariance carries (:meth:`Calibration.held_factor`; 1: none), and the
    share a focal length known to its σ adds (3, 3; None: none), which that scale does not
    multiply."""

    covariance: np.ndarray
    confidence: float
    confident: bool
    found: bool = True
    evidence: Evidence | None = None
    confident_at: float = 0.5
    held_factor: float = 1.0
    focal: np.ndarray | None = None


def confidence_of(score: float, second_score: float | None, *, margin_mid: float, margin_gain: float,
                  score_mid: float, score_gain: float, relative: bool = False) -> float:
    """Confidence in [0, 1] from the peak's score and the best separated rival's score
    (the formula of :class:`ConfidenceModel`)."""
    margin = 1.0 if second_score is None else score - second_score
    if relative and second_score is not None:
        margin /= max(abs(score), 1e-9)
    return float(_logistic(margin_gain * (margin - margin_mid)) * _logistic(score_gain * (score - score_mid)))


def _logistic(t: float) -> float:
    """1 / (1 + e^−t), for any t (a score far below the range, e.g. ranked with a wild
    attitude's prior, would overflow ``math.exp``)."""
    return 1.0 / (1.0 + math.exp(-min(max(t, -700.0), 700.0))) if t == t else 0.0


# a 2-D Gaussian's error exceeds 3.72 σ of its larger axis with probability at most 0.1 %
SYSTEMATIC_K = 3.72


def protection_radius(covariance: np.ndarray | None, *, confident: bool, k: float, unbounded_m: float,
                      systematic: np.ndarray | None = None) -> float:
    """The radius the position error exceeds with probability at most 1 %, metres.

    For a confident answer, ``k`` σ of the position covariance's larger axis; for any
    other, ``unbounded_m`` (the map's diagonal: an answer that may be a different place
    bounds nothing smaller). A ``systematic`` share of the covariance (3, 3), a camera
    error carried through the fit (a focal length known to its σ), is bounded on its own:
    ``k`` σ of the rest plus :data:`SYSTEMATIC_K` σ of that share, since ``k`` was fitted on
    the fit's heavy-tailed errors and the share is a Gaussian's linear image.
    """
    lam = _largest_position_variance(covariance) if confident else None
    if lam is None:
        return float(unbounded_m)
    if systematic is None:
        return float(min(k * math.sqrt(max(lam, 0.0)), unbounded_m))
    sys = np.asarray(systematic, float)
    rest = _largest_position_variance(np.asarray(covariance, float) - sys) or 0.0
    share = _largest_position_variance(sys) or 0.0
    return float(min(k * math.sqrt(max(rest, 0.0)) + SYSTEMATIC_K * math.sqrt(max(share, 0.0)), unbounded_m))


def _largest_position_variance(covariance: np.ndarray | None) -> float | None:
    """The larger eigenvalue of the position block (m²); None without a finite covariance."""
    if covariance is None:
        return None
    c = np.asarray(covariance, float)[:2, :2]
    if not np.isfinite(c).all():
        return None
    return float(np.linalg.eigvalsh(0.5 * (c + c.T)).max())


def within_probability(covariance: np.ndarray | None, radius_m: float) -> float:
    """A lower bound on the chance that the position error lies within ``radius_m``.

    The position covariance's larger axis ``σ`` stands for both axes (a rounder, wider
    spread than the ellipse's): ``1 − exp(−r² / 2σ²)``, the circular Gaussian's. 0 without
    a finite covariance.

    Parameters
    ----------
    covariance : ndarray, shape (≥2, ≥2), or None
        Covariance whose top-left 2 × 2 block is the position's, m².
    radius_m : float
        The radius, metres.

    Returns
    -------
    float
        In [0, 1].
    """
    lam = _largest_position_variance(covariance)
    if lam is None:
        return 0.0
    if lam <= 0.0:
        return 1.0
    return float(-math.expm1(-radius_m * radius_m / (2.0 * lam)))
