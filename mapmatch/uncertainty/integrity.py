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
  at the answer (within a tolerance that grows with range). A right pose with the right
  camera explains most of them; a wrong camera leaves the far ones off.
* **margin** over the best separated rival (two places that fit alike);
* **the camera the polish needed**: how far its tilt, roll and height had to move from
  the nominal camera, in units of their priors (a camera that cannot be what
  ``camera.json`` says needs a large correction or leaves structure in the residuals).

An :class:`IntegrityModel` (each plugin calibrates its own on its benches, failure modes
included) turns the evidence into ``confidence`` = the probability that the answer is
right, and decides ``found``: an answer without significance, or that explains too little
of the view, is *not found* — no pose, however good its score looks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..params import param, validate

__all__ = ["Evidence", "IntegrityModel", "chance_scores", "significance", "explained_share", "halton"]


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

    ``found`` needs significance (``log10_nfa ≤ max_log10_nfa``) and an explained share of
    at least ``min_explained``. ``confidence = σ(b + Σ wᵢ gᵢ)`` (a logistic) of the
    evidence's terms ``g`` = (margin, chance z, explained share, score, attitude σ's), each
    clipped to its range so that an extreme value cannot buy trust; 0 when not found. The
    weights are fitted on the plugin's bench (ordinary frames and its failure modes) and
    checked on a reliability diagram: among answers of confidence ≈ p, a share ≈ p is right.
    """

    max_log10_nfa: float = param(0.0, float, doc="largest log10 NFA of a found answer (0: one false alarm)")
    min_explained: float = param(0.3, float, low=0, high=1, doc="smallest explained share of a found answer")
    tolerance_m: float = param(0.05, float, "m", low=0, doc="distance to a map feature that counts as on it")
    tolerance_slope: float = param(0.02, float, "m/m", low=0, doc="growth of that tolerance with range")
    bias: float = param(-6.0, float, doc="logistic bias")
    w_margin: float = param(30.0, float, low=0, doc="weight of the rival margin (eq. 11 units, clipped to [0, 0.3])")
    w_chance: float = param(0.4, float, low=0, doc="weight of the chance z (clipped to [0, 15])")
    w_explained: float = param(4.0, float, low=0, doc="weight of the explained share")
    w_score: float = param(4.0, float, low=0, doc="weight of the score (clipped to [0, 1])")
    w_attitude: float = param(0.8, float, low=0, doc="penalty per prior σ of attitude correction (clipped to [0, 6])")

    def __post_init__(self) -> None:
        validate(self)

    def found(self, e: Evidence) -> bool:
        """Whether the answer is significant and explains enough of the view to be an answer."""
        return e.log10_nfa <= self.max_log10_nfa and e.explained >= self.min_explained

    def confidence(self, e: Evidence) -> float:
        """The probability that the answer is right, in [0, 1] (0 when not found)."""
        if not self.found(e):
            return 0.0
        margin = min(max(e.margin, 0.0), 0.3) if math.isfinite(e.margin) else 0.3
        t = (self.bias + self.w_margin * margin + self.w_chance * min(max(e.chance_z, 0.0), 15.0)
             + self.w_explained * e.explained + self.w_score * min(max(e.score, 0.0), 1.0)
             - self.w_attitude * min(e.attitude_sigmas, 6.0))
        return 1.0 / (1.0 + math.exp(-min(max(t, -700.0), 700.0)))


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
