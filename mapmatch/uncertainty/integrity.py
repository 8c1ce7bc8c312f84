"""Whether an answer can be trusted: the evidence behind it, and the calibrated verdict.

A fit can be good by chance (a view of one line fits every place along a line; a texture
full of edges fits anywhere a little), or good at the wrong place because the camera is
not what ``camera.json`` says. Before an answer is called confident, the matcher gathers
independent evidence (:class:`Evidence`):

* **significance** (a-contrario): how the fit at the answer compares with the fit of the
  same view at random places of the map — its z-score against them, and the number of
  false alarms ``NFA = N · P(fit ≥ f | chance)`` over the ``N`` placements the search
  tried. An answer with NFA ≥ 1 is no better than what chance gives somewhere.
* **explained share**: the share of the view's feature points that lie on a map feature
  at the answer (within a tolerance that grows with range), at a loose and at a tight
  tolerance. A right pose with the right camera explains most of them tightly; a wrong
  camera or a wrong map leaves some off, or near but not on.
* **recall**: the other way round — the share of the map's features the camera should see
  at the answer that it does see. A view that fits a place only because it shows little
  of it (one line fits every place along a line) leaves the rest of the map unseen.
* **margin** over the best separated rival (two places that fit alike);
* **the camera the polish needed**: how far its tilt, roll and height had to move from
  the nominal camera, in units of their priors (a camera that cannot be what
  ``camera.json`` says needs a large correction or leaves structure in the residuals).

An :class:`IntegrityModel` (each plugin calibrates its own on its benches, failure modes
included) turns the evidence into ``confidence`` = the probability that the answer is
right, and decides ``found``: an answer that fits nowhere well, explains too little of the
view or sees too little of what the map shows there is *not found* — no pose, however good
its score looks. The significance is reported with every answer (``chance_z``,
``log10_nfa``) for users who want an a-contrario test of their own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..params import param, validate

__all__ = ["Evidence", "IntegrityModel", "WEIGHTS", "chance_scores", "significance", "explained_share",
           "forward_recall", "halton"]

#: The names of :class:`IntegrityModel`'s weights, in the order of its terms.
WEIGHTS = ("w_score", "w_margin", "w_sqrt_margin", "w_explained", "w_tight", "w_recall", "w_attitude",
           "w_attitude_excess", "w_unpolished")


@dataclass(frozen=True)
class Evidence:
    """What an answer rests on.

    Attributes
    ----------
    score : float
        Equation (11) at the answer (with the negative evidence, where used).
    margin : float
        ``score`` less the best separated rival's (inf without a rival), eq. 11 units.
    chance_z : float
        The answer's fit against the fit at random places: ``(f − median) / (1.4826 · MAD)``.
    log10_nfa : float
        log10 of the number of false alarms over the placements searched (< 0: significant).
    explained : float
        Share of the view's feature points on a map feature at the answer, in [0, 1].
    tight : float
        The same share at the model's tight tolerance.
    recall : float
        Share of the map's features in view at the answer that the frame shows, in [0, 1];
        NaN when too little of the map is in view to tell.
    attitude_sigmas : float
        How far the polish moved the camera's tilt, roll and height from the nominal one,
        as the root sum of squares of (correction / prior σ); 0 without a polish.
    points : int
        Feature points behind the answer.
    """

    score: float
    margin: float
    chance_z: float
    log10_nfa: float
    explained: float
    attitude_sigmas: float
    points: int
    tight: float = math.nan
    recall: float = math.nan

    def to_dict(self) -> dict[str, float]:
        """The evidence as a JSON-ready mapping."""
        return {k: (float(v) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def halton(n: int, dims: int) -> np.ndarray:
    """The first ``n`` points of the Halton sequence in the unit cube, shape (n, dims):
    evenly spread, deterministic (no random generator needed)."""
    primes = [2, 3, 5, 7, 11, 13][:dims]
    out = np.empty((n, dims))
    for d, b in enumerate(primes):
        for i in range(n):
            f, r, k = 1.0, 0.0, i + 1
            while k > 0:
                f /= b
                r += f * (k % b)
                k //= b
            out[i, d] = r
    return out


_UNIT = halton(256, 2)


def chance_scores(fit: Callable[[np.ndarray], np.ndarray], bounds: np.ndarray, *, heading_deg: float | None = None,
                  n: int = 256) -> np.ndarray:
    """The objective at ``n`` placements spread evenly over ``bounds`` (2, 2), metres.

    ``fit`` takes ``(x, y)`` rows, or ``(x, y, heading)`` rows when ``heading_deg`` is given.
    """
    unit = _UNIT if n == len(_UNIT) else halton(n, 2)
    b = np.asarray(bounds, float)
    xy = b[:, 0] + unit * (b[:, 1] - b[:, 0])
    X = xy if heading_deg is None else np.column_stack([xy, np.full(len(xy), float(heading_deg))])
    return np.asarray(fit(X), float)


def significance(best: float, chance: np.ndarray, tests: float) -> tuple[float, float]:
    """``(z, log10 NFA)`` of a fit ``best`` against the ``chance`` fits, over ``tests`` placements.

    The chance fits are summarised robustly (median, MAD: a few of the random placements
    land near the answer itself); the tail is Gaussian.
    """
    c = np.asarray(chance, float)
    c = c[np.isfinite(c)]
    if len(c) < 8 or not math.isfinite(best):
        return 0.0, math.log10(max(tests, 1.0))
    med = float(np.median(c))
    mad = 1.4826 * float(np.median(np.abs(c - med)))
    spread = max(mad, 0.25 * float(np.std(c)), 1e-6)
    z = (best - med) / spread
    # log10 of the Gaussian upper tail, stable far out (an asymptotic form past z = 8)
    tail = math.log10(0.5 * math.erfc(z / math.sqrt(2))) if z < 8 else \
        -(z * z) / (2 * math.log(10)) - math.log10(z * math.sqrt(2 * math.pi))
    return float(z), float(math.log10(max(tests, 1.0)) + tail)


def forward_recall(predicted_uv: np.ndarray, seen: np.ndarray, *, visible: np.ndarray | None = None,
                   min_points: int = 20) -> float:
    """Share of predicted map pixels that the frame shows.

    Parameters
    ----------
    predicted_uv : ndarray, shape (n, 2)
        Where the map's features project at the answer, in the pixels of ``seen``.
    seen : ndarray, shape (rows, cols)
        Non-zero where a feature pixel is near enough to count a map feature there as seen.
    visible : ndarray of bool, shape (rows, cols), optional
        Pixels that show the mapped ground (a map feature behind a robot is not missed).
    min_points : int
        Fewer predicted pixels than this in view (and visible): NaN.

    Returns
    -------
    float
        In [0, 1], or NaN.
    """
    uv = np.asarray(predicted_uv, float).reshape(-1, 2)
    rows, cols = seen.shape
    q = np.rint(uv[np.isfinite(uv).all(axis=1)]).astype(np.int64)
    q = q[(q[:, 0] >= 0) & (q[:, 0] < cols) & (q[:, 1] >= 0) & (q[:, 1] < rows)]
    if visible is not None and len(q):
        q = q[visible[q[:, 1], q[:, 0]]]
    if len(q) < min_points:
        return math.nan
    return float(np.count_nonzero(seen[q[:, 1], q[:, 0]]) / len(q))


def explained_share(distances_m: np.ndarray, ranges_m: np.ndarray, *, tolerance_m: float, slope: float) -> float:
    """Share of points whose distance to the nearest map feature is within
    ``tolerance_m + slope · range`` (points off the map or beyond range count as unexplained)."""
    d = np.asarray(distances_m, float).ravel()
    if d.size == 0:
        return 0.0
    tol = tolerance_m + slope * np.asarray(ranges_m, float).ravel()
    return float(np.mean(np.isfinite(d) & (d <= tol)))


@dataclass(frozen=True)
class IntegrityModel:
    """A plugin's verdict on an answer's :class:`Evidence`: found, and how likely right.

    ``found`` needs a score of at least ``min_score``, an explained share of at least
    ``min_explained`` and (when enough of the map is in view to tell) a recall of at least
    ``min_recall``: a frame that fits nowhere well, or fits only by showing little, is not
    an answer. ``confidence = σ(b + Σ wᵢ gᵢ)`` (a logistic) of the evidence's terms ``g`` =
    (score, margin, √margin, explained, tight, recall, attitude σ's, the attitude's excess over
    ``attitude_knee``, unpolished; see :meth:`terms`), each clipped so that an extreme value
    cannot buy trust; 0 when not found. The weights are fitted on the plugin's bench (ordinary
    frames and its failure modes together) and checked on a reliability diagram: among answers
    of confidence ≈ p, a share ≈ p is right.

    The √margin saturates where a rival stops mattering (a margin of 0.3 is not twice as
    telling as 0.15), and the attitude enters in three pieces because its evidence is not
    monotone: an answer the polish did not move at all (no polish, or one that found nothing
    to fit) is rarely right, a correction within the camera's usual wobble is the norm, and a
    large correction whose fit is still excellent is a camera the polish put right.
    """

    min_score: float = param(0.0, float, low=-1, high=1, doc="smallest score of a found answer (eq. 11 units)")
    min_explained: float = param(0.3, float, low=0, high=1, doc="smallest explained share of a found answer")
    min_recall: float = param(0.0, float, low=0, high=1, doc="smallest recall of a found answer (when known)")
    tolerance_m: float = param(0.05, float, "m", low=0, doc="distance to a map feature that counts as on it")
    tolerance_slope: float = param(0.02, float, "m/m", low=0, doc="growth of that tolerance with range")
    tight_m: float = param(0.025, float, "m", low=0, doc="the tight tolerance of the tight share")
    tight_slope: float = param(0.005, float, "m/m", low=0, doc="growth of the tight tolerance with range")
    recall_range_m: tuple[float, float] = param((0.3, 3.5), tuple, "m", length=2, low=0,
                                                doc="map features this far from the camera count for the recall")
    recall_tolerance_px: float = param(3.0, float, "px", low=0, low_open=True,
                                       doc="a map feature within this of a feature pixel is seen")
    bias: float = param(-6.0, float, doc="logistic bias")
    w_score: float = param(4.0, float, doc="weight of −ln(1 − score), score clipped to [0, 1]")
    w_margin: float = param(30.0, float, doc="weight of the rival margin (eq. 11 units, clipped to [0, 0.3])")
    w_explained: float = param(4.0, float, doc="weight of −ln(1 − explained share)")
    w_tight: float = param(0.0, float, doc="weight of −ln(1 − tight share)")
    w_recall: float = param(0.0, float, doc="weight of the recall (0.5 when not known)")
    w_attitude: float = param(0.0, float, doc="weight of the attitude correction in prior σ's (clipped to [0, 6])")
    w_sqrt_margin: float = param(0.0, float, doc="weight of √margin (the margin clipped to [0, 0.3])")
    attitude_knee: float = param(1.0, float, "σ", low=0.0, high=6.0,
                                 doc="attitude correction (prior σ's) beyond which ``w_attitude_excess`` adds")
    w_attitude_excess: float = param(0.0, float,
                                     doc="weight of the correction beyond ``attitude_knee`` (clipped to [0, 5])")
    w_unpolished: float = param(0.0, float, doc="weight of an answer the polish did not move (attitude σ's = 0)")

    def __post_init__(self) -> None:
        validate(self)

    def found(self, e: Evidence) -> bool:
        """Whether the answer fits well enough, and explains and recalls enough of the view."""
        recall_ok = not math.isfinite(e.recall) or e.recall >= self.min_recall
        return e.score >= self.min_score and e.explained >= self.min_explained and recall_ok

    def terms(self, e: Evidence) -> np.ndarray:
        """The clipped terms ``g`` of the logistic, shape (9,), in the order of :data:`WEIGHTS`.

        Score, explained and tight share enter as ``−ln(1 − v)`` (at most ``−ln 10⁻³``): the
        difference between a fit of 0.99 and one of 0.9 is what tells a right camera from a
        nearly right one, and a linear term would weigh it like that between 0.2 and 0.11.
        """
        margin = min(max(e.margin, 0.0), 0.3) if math.isfinite(e.margin) else 0.3
        tight = e.tight if math.isfinite(e.tight) else e.explained
        recall = e.recall if math.isfinite(e.recall) else 0.5
        att = e.attitude_sigmas if math.isfinite(e.attitude_sigmas) else 0.0
        return np.array([_lack(e.score), margin, math.sqrt(margin), _lack(e.explained), _lack(tight), recall,
                         min(max(att, 0.0), 6.0), min(max(att - self.attitude_knee, 0.0), 5.0),
                         float(att <= 0.0)])

    def weights(self) -> np.ndarray:
        """The logistic's weights, shape (9,), in the order of :meth:`terms`."""
        return np.array([getattr(self, k) for k in WEIGHTS], float)

    def confidence(self, e: Evidence) -> float:
        """The probability that the answer is right, in [0, 1] (0 when not found)."""
        if not self.found(e):
            return 0.0
        t = self.bias + float(self.weights() @ self.terms(e))
        return 1.0 / (1.0 + math.exp(-min(max(t, -700.0), 700.0)))


def _lack(v: float) -> float:
    """``−ln(1 − v)`` of a share in [0, 1], at most ``−ln 10⁻³`` (0 for NaN)."""
    if not math.isfinite(v):
        return 0.0
    return -math.log(max(1.0 - min(max(v, 0.0), 1.0), 1e-3))


def log10_tests(bounds: np.ndarray, cell_m: float, headings: int) -> float:
    """log10 of the number of distinct placements a search of ``bounds`` tried."""
    b = np.asarray(bounds, float)
    cells = max((b[0, 1] - b[0, 0]) / cell_m, 1.0) * max((b[1, 1] - b[1, 0]) / cell_m, 1.0)
    return math.log10(cells * max(headings, 1))


def attitude_sigmas(correction: Any, sigma: tuple[float, float, float]) -> float:
    """Root sum of squares of an :class:`~mapmatch.result.AttitudeCorrection` in prior σ's."""
    if correction is None:
        return 0.0
    e = ((correction.tilt_deg / sigma[0]) ** 2 + (correction.roll_deg / sigma[1]) ** 2
         + ((correction.height_scale - 1.0) / sigma[2]) ** 2)
    return float(math.sqrt(e))
