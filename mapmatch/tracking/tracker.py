"""Frame-to-frame tracking: predict from odometry, polish the prediction, fall back to global.

A navigation stack calls :meth:`Tracker.step` once per frame. The tracker keeps one or
more pose hypotheses (the map's symmetric twins while nothing tells them apart, rivals a
periodic global search found), moves them by the odometry, takes a cheap look at the frame
(the matcher's tracking extractor, the last fix's camera attitude) and polishes each
prediction under an odometry prior (matchers without a polish: a small swarm in a box
around it), and fuses each fix with its prediction (a Kalman update, ``fuse``). When the
best tracked score drops, the pose jumps or the heading leaves its
window (a kidnap, a fall), it runs the locator's normal global search instead. ::

    frame ─▶ predict (odometry) ─▶ polish per hypothesis ─▶ ok? ──yes──▶ fuse ─▶ TrackResult
                                                              │ no
                                                              └──▶ global search ─▶ TrackResult

The tracker holds state, so one tracker serves one camera stream (one thread); the
:class:`~mapmatch.locator.Locator` under it may be shared.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..errors import MapmatchError, NoFeaturesError
from ..geometry import angle_diff_deg, wrap_deg
from ..grid import MapGrid
from ..heading import GatedHeading
from ..result import Hypothesis, LocateResult
from ..search import ParticleSwarm
from ..sensors import attitude_reading
from ..signatures import accepts

__all__ = ["Tracker", "TrackResult", "Symmetry", "map_symmetries", "predict_pose"]

# what the lone-frame peak covariance is scaled by on tracked frames, so that the bench's
# 1-σ ellipse holds the truth in 68 % of them (fitted on the default sequence, seed 0;
# docs/benchmarks.md): a fused pose, and less so a raw tracked fix, is closer than a lone frame's
_COV_SCALE_FUSED, _COV_SCALE_RAW = 0.57, 0.75


@dataclass(frozen=True)
class TrackResult(LocateResult):
    """A :class:`~mapmatch.result.LocateResult` of one tracking step, plus the tracker's view.

    Attributes
    ----------
    mode : {"track", "global", "predict"}
        ``"track"``: found in the small box around the prediction; ``"global"``: the
        locator's full search ran (start, lost track, kidnap, a recheck that replaced an
        unsure track); ``"predict"``: the frame showed no feature (the stands, the sky), so
        the pose is the odometry's prediction (``score`` NaN, not ``confident``).
    reason : str
        Why the global search ran (``"start"``, ``"score"``, ``"jump"``, ``"heading"``,
        ``"compass"``, ``"no-box-search"``, ``"recheck"``) or the pose was predicted
        (``"no-features"``), empty when tracking.
    hypotheses : tuple of Hypothesis
        Every hypothesis still alive after this step, the reported one first (e.g. the
        field's 180° twin while neither compass nor view has told them apart).
    predicted : Hypothesis or None
        The odometry prediction of the best hypothesis before the search (with its score of
        the previous frame) when tracking; None after a global search.
    timestamp : float or None
        The frame's timestamp as given, seconds.
    frame : int
        Index of the step, from 0.
    """

    mode: str = "global"
    reason: str = ""
    hypotheses: tuple[Hypothesis, ...] = ()
    predicted: Hypothesis | None = None
    timestamp: float | None = None
    frame: int = 0


@dataclass(frozen=True)
class Symmetry:
    """A rotation of the map onto itself: ``angle_deg`` about ``centre`` (map frame, metres).

    A pose ``(x, y, h)`` and its twin ``(c + R(a)·((x, y) − c), h + a)`` see the same map.
    """

    angle_deg: float
    centre: tuple[float, float]

    def twin(self, pose: np.ndarray) -> np.ndarray:
        """The twin of ``pose`` = ``(x, y, heading_deg)``, shape (3,)."""
        a = math.radians(self.angle_deg)
        c = np.asarray(self.centre, float)
        d = np.asarray(pose[:2], float) - c
        xy = c + np.array([math.cos(a) * d[0] - math.sin(a) * d[1], math.sin(a) * d[0] + math.cos(a) * d[1]])
        return np.array([xy[0], xy[1], wrap_deg(float(pose[2]) + self.angle_deg)])


def map_symmetries(grid: MapGrid, *, tolerance: float = 0.02, samples: int = 200) -> tuple[Symmetry, ...]:
    """Rotations by 90°, 180° or 270° about the grid's centre that map ``w`` onto itself.

    A soccer field gives its 180° rotation; an orthophoto gives none.

    Parameters
    ----------
    grid : MapGrid
        The map.
    tolerance : float, keyword-only
        Largest mean absolute difference of ``w`` (in [−1, 1] units) that still counts as
        the same map.
    samples : int, keyword-only
        Cells tested per axis (a lattice, so that large maps stay cheap).
    """
    rows, cols = grid.shape
    r = np.linspace(0, rows - 1, min(rows, samples)).astype(np.int64)
    c = np.linspace(0, cols - 1, min(cols, samples)).astype(np.int64)
    cc, rr = (a.ravel() for a in np.meshgrid(c, r))
    xy = grid.cell_to_world(np.column_stack([cc, rr]))
    ext = grid.extent
    centre = np.array([ext[0].mean(), ext[1].mean()])
    found = []
    for angle in (180.0, 90.0, 270.0):
        a = math.radians(angle)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        idx = np.rint(grid.world_to_cell(centre + (xy - centre) @ rot.T)).astype(np.int64)
        inside = (idx[:, 0] >= 0) & (idx[:, 0] < cols) & (idx[:, 1] >= 0) & (idx[:, 1] < rows)
        if inside.mean() < 0.99:
            continue  # the rotated grid does not cover itself (not square, for 90°)
        moved = grid.weights[idx[inside, 1], idx[inside, 0]]
        if float(np.mean(np.abs(moved - grid.weights[rr[inside], cc[inside]]))) <= tolerance:
            found.append(Symmetry(angle, (float(centre[0]), float(centre[1]))))
    return tuple(found)


def predict_pose(pose: np.ndarray, odometry: Sequence[float] | None) -> np.ndarray:
    """Move ``pose`` = ``(x, y, heading_deg)`` by ``odometry`` = ``(dx, dy, dtheta_deg)``.

    The translation is in the robot frame of the previous pose (+x forward along the
    heading, +y to its left, metres); ``dtheta_deg`` turns counter-clockwise.

    Returns
    -------
    ndarray, shape (3,)
    """
    p = np.asarray(pose, float)
    if odometry is None:
        return p.copy()
    dx, dy, dth = _odometry(odometry)
    h = math.radians(p[2])
    return np.array([p[0] + dx * math.cos(h) - dy * math.sin(h),
                     p[1] + dx * math.sin(h) + dy * math.cos(h),
                     wrap_deg(p[2] + dth)])


@dataclass
class _Hyp:
    pose: np.ndarray          # (3,) x, y metres, heading degrees
    score: float
    ema: float = float("nan")  # running mean of the scores along this track (NaN: new)
    lead: float = 0.0  # summed score lead over the reported hypothesis, less the drift (not reported)
    rival: bool = False  # found by a recheck elsewhere (not a twin of the track)
    attitude: tuple[float, float] | None = None  # (Δtilt, Δroll) of its last fix, degrees
    cov: np.ndarray | None = None  # (3, 3) fused covariance of pose (m², m·deg, deg²), with ``fuse``

    def running(self, score: float, alpha: float) -> float:
        """The running score once this frame's ``score`` is added."""
        return float(score) if not np.isfinite(self.ema) else (1 - alpha) * self.ema + alpha * float(score)

    def update(self, score: float, alpha: float) -> None:
        self.ema, self.score = self.running(score, alpha), float(score)


@dataclass(frozen=True)
class _Frame:
    """One step's image and, when the matcher can make one, its observation (extracted once
    for every search of the step)."""

    image: np.ndarray
    observed: Any = None
    tracked: bool = False  # the tracking look (cheaper extractor, the last fix's attitude)
    reading: tuple[float, float, float] | None = None  # an attitude sensor's, for every look

    def run(self, matcher: Any, **kw: Any) -> LocateResult:
        if self.observed is not None:
            kw["observed"] = self.observed
        return matcher.run(self.image, **kw)[0]


@dataclass
class Tracker:
    """Track a camera frame to frame on a :class:`~mapmatch.locator.Locator`'s map.

    Parameters
    ----------
    locator : Locator
        Any plugin's locator; its matcher's ``run`` must accept ``box``, ``optimiser`` and
        ``seeds`` for the local search (otherwise every step is a global search).
    box_m : float, keyword-only
        Half-size of the local search box around the prediction, metres.
    heading_box_deg : float, keyword-only
        A tracked heading farther than this from the predicted one counts as a jump.
    lost_score : float, keyword-only
        A tracked score (eq. 11) below this means the track is lost.
    score_drop : float, keyword-only
        A tracked score below this fraction of the running mean of recent tracked scores
        also means lost (a kidnap onto similar lines keeps the absolute score up a while).
    jump_m : float, keyword-only
        A tracked pose farther than this from its prediction (the box edge) is a jump.
    particles, iterations : int, keyword-only
        Size of the local swarm (few evaluations).
    heading_gate_deg : float, keyword-only
        While tracking, a line heading farther than this from the predicted heading is
        ignored in favour of the prediction (:class:`GatedHeading`).
    compass_sigma_deg : float or None, keyword-only
        1-σ error of the compass; a hypothesis more than 3 σ from a compass reading is
        dropped (if another one agrees). None: the compass never decides between twins.
    view_margin : float, keyword-only
        A hypothesis scoring this much less than the best is dropped (the view told).
    max_miss_growth_m : float, keyword-only
        The box grows by ``box_m`` per frame without a fix, up to this much.
    symmetries : sequence of Symmetry or None, keyword-only
        The map's self-rotations (twins); None detects them from the grid
        (:func:`map_symmetries`).
    rng : seed or Generator, keyword-only
        Default randomness for steps that pass no ``rng``.
    recheck_every : int or None, keyword-only
        Every this many tracked frames, also run a global search (with the compass) and
        switch to it when it fits clearly better (``switch_margin``) somewhere else: the
        cure for a track that locked onto a wrong place. None: never.
    recheck_unconfirmed : int or None, keyword-only
        While a relocalisation's results wait for confirmation (``confirm_frames``), the
        rechecks run every this many tracked frames instead (at most ``recheck_every``):
        a global search that moved the track to a wrong place, unsure between two, is
        undone by the next frame's search while it is young. None: ``recheck_every``.
    switch_margin : float, keyword-only
        How much higher (eq. 11) the global answer must score to become a rival track.
        A rival is tracked like the others and reported once its running score (``alpha``)
        beats the current track's: one frame that fits a wrong place better does not move
        the pose, a kidnap (the old track's score falls) does within a frame or two.
    alpha : float, keyword-only
        Weight of the newest frame in each hypothesis's running score.
    prior_sigma_m : float or None, keyword-only
        1-σ of the odometry prediction, metres: the local search maximises the fit minus a
        Gaussian penalty for leaving the prediction (:class:`~mapmatch.prior.PositionPrior`),
        so a lone line does not let the pose slide. None: no prior (pure box search).
    prior_sigma_deg : float or None, keyword-only
        1-σ of the predicted heading, degrees: the polish pays for turning away from it too
        (a view of the centre circle says little about the heading). None: no heading prior.
    prior_weight : float or None, keyword-only
        Weight of that prior in the tracked search and polish (a 1-σ offset costs half
        this, eq. 11 units), heavier than a single frame's (``MatchSettings.prior_weight``):
        along a lone line or over a view with few lines the fit is flat up to its noise, and
        a light prior lets that noise walk the pose away from the odometry. None: the
        matcher's.
    max_hypotheses : int, keyword-only
        Most hypotheses (twins and rivals) kept; the lowest running scores go first.
    rival_margin : float, keyword-only
        A result is flagged not ``confident`` while another hypothesis's running score is
        within this of the reported one's.
    confirm_frames : int, keyword-only
        After a global search moved a lost track (a kidnap, a fall) farther than
        ``jump_m`` from where odometry put it, or a rival hypothesis overtook the reported
        one, this many results (that one and the following) are flagged not
        ``confident``: one frame's fix from a view that just lost the track is a guess
        until tracking confirms it. 0: trust it at once. A track (re)started by a global
        search that was itself not confident stays not confident until a recheck's
        confident global search lands within ``jump_m`` of it (with ``recheck_every``):
        tracking a view that fits several places only repeats the first guess.
    takeover_margin : float, keyword-only
        Another hypothesis (a rival, a twin) is reported instead of the current one only
        once its lead, the sum over frames of how much better it fits less
        ``rival_drift``, passes this (eq. 11 units): on a view that fits two places alike
        (one line, a corner), the place odometry has followed stays; a kidnap that leaves
        the old place fitting worse hands over within a frame or two.
    rival_drift : float, keyword-only
        What a hypothesis other than the reported one pays per frame in its lead.
    rival_drop : float, keyword-only
        A rival from a recheck whose lead falls below minus this is dropped.
    local_search : {"polish", "swarm"}, keyword-only
        How a tracked frame is searched. ``"polish"``: the matcher's polish alone, started
        at the prediction (:meth:`~mapmatch.matcher.Matcher.polish`; no line heading, no
        swarm: the prediction is a few centimetres off, inside the polish's basin).
        ``"swarm"``: a small swarm (``particles`` × ``iterations``) in the box, the line
        heading gated by ``heading_gate_deg``, then the polish. Matchers without a polish
        always use the swarm.
    carry_attitude : float, keyword-only
        While tracking, rectify each frame with this fraction of the camera tilt and roll
        that the last confident tracked fix found, instead of estimating them from the
        frame's lines: the camera wobbles slowly next to the frame rate, a wobble regresses
        towards level, and the polish corrects the rest. 0: level the frame every time.
    rival_needs_confidence : bool, keyword-only
        A recheck's answer elsewhere becomes a rival only when that global search was
        itself confident (its best separated rival scored clearly lower; answers without a
        flag always may). A lone line or a corner fits several places alike, and the
        wrong one's slightly better fit would hand it the track.
    doubt_yields : bool, keyword-only
        While the track is an unsure relocalisation's guess (see ``confirm_frames``), a
        recheck whose global search is confident and fits better (by ``switch_margin``)
        more than 15 cm away replaces it at once (mode ``"global"``, reason
        ``"recheck"``) instead of waiting as a rival: the guess had no evidence of its own.
    doubt_rival_margin : float or None, keyword-only
        While the track is an unsure relocalisation's guess, a recheck's answer elsewhere
        that fits better by this much (eq. 11 units) becomes a rival even when that search
        was unsure itself: ``rival_needs_confidence`` keeps a lone line's alike-fitting
        places from taking a track, and a guess on such a view fits them alike too, but a
        far better fit is evidence the guess lacks. The sequential test
        (``takeover_margin``) still decides. None: off.
    doubt_below : float, keyword-only
        A relocalisation counts as an unsure guess (as above) when its global search's
        ``confidence`` is below this, even where the matcher calls it confident (0.5): a
        view that barely tells two places apart is wrong often enough that a recheck
        should be free to replace it.
    dead_reckon : bool, keyword-only
        While there is a track, a frame without features (the camera looks at the stands)
        returns the odometry's prediction (mode ``"predict"``) instead of raising
        :class:`~mapmatch.errors.NoFeaturesError`.
    repolish_below : float or None, keyword-only
        A tracked polish scoring below this (eq. 11) is run again with the matcher's
        whole ladder of loss scales (the wide one first), and the better kept: the tracked
        polish's narrow loss alone cannot pull back a camera attitude that ran off by a
        few degrees (its far points all count as outliers). None: never.
    attitude_retry_deg : float or None, keyword-only
        A tracked fix that would still lose the track on its score after those polishes
        (and has no attitude reading) is polished four more times, from the expected
        attitude (the carried fix's, or the nominal camera's) with this many degrees more
        and less tilt, and more and less roll; the best fit is kept. A polish started a
        degree off the camera's attitude can stall where the lines do not fit, the position
        prior holding it at the prediction (seed 4 without a sensor, frame 1202: 0.08 from
        the carried attitude, 0.97 from 1.5° more tilt). None: no retry.
    fall_margin : float or None, keyword-only
        When the track is lost, a small swarm also searches ``box_m`` around where it was
        (heading from the compass); its answer, if it stays in that box, wins over the
        global search's unless that one fits better by more than this (eq. 11): a fall
        turns the robot where it stood, and a view that fits there and elsewhere alike
        should stay there. None: global only.
    doubtful_lost_score : float or None, keyword-only
        While the track is an unsure relocalisation's guess, a tracked score below this
        (instead of ``lost_score``) counts as lost: a guess has to keep fitting well to be
        kept. None: ``lost_score`` always.
    compass_lost_frames : int, keyword-only
        This many frames in a row with a compass reading more than 3 σ
        (``compass_sigma_deg``) from every hypothesis end the track (reason
        ``"compass"``): a fall or a kidnap turned the robot while the view still fits the
        old place. 0: the compass never ends a track.
    predict_sigma : (float, float, float), keyword-only
        1-σ growth of the reported covariance per predicted frame: metres, metres,
        degrees.
    fuse : bool, keyword-only
        Each tracked fix updates its hypothesis's odometry prediction as a Kalman filter
        would, weighted by the fix's covariance and the prediction's (grown by
        ``odometry_sigma`` per frame); the next frame starts from the fused pose. Along a
        line the view does not pin down, odometry then holds the pose where the raw fixes
        slid along it. An update that would carry the position past the fix (farther from
        the prediction than the fix lies) takes the fix instead. The reported covariance is
        the fix's own (scaled by ``covariance_scale``). False: the raw fixes (for a
        navigation stack that fuses odometry itself, to not count it twice).
    covariance_scale : float or None, keyword-only
        A tracked result's covariance (mode ``"track"``) is its fix's peak covariance times
        this. That covariance is calibrated on lone frames (:data:`~mapmatch.confidence.KAPPA`);
        a tracked fix starts at the prediction and pays for leaving it, and with ``fuse``
        the reported pose is the fix fused with odometry: both are closer to the truth than
        a lone frame's answer, and the lone frame's 1-σ ellipse held the truth in 77 % of
        the bench's tracked frames instead of 68 %. None: the scale calibrated on the
        bench's default sequence, 0.57 with ``fuse`` and 0.75 without (see
        ``docs/benchmarks.md``). Global searches keep the matcher's covariance.
    odometry_sigma : (float, float, float, float), keyword-only
        With ``fuse``, the 1-σ error odometry adds per frame: metres plus a fraction of
        the distance moved (each axis), degrees plus a fraction of the turn.
    attitude_sigma_deg : float, keyword-only
        1-σ error of the attitude readings :meth:`step` is given (``attitude_deg``),
        degrees, unless a step says otherwise.
    attitude_bias_rate : float, keyword-only
        Each confident tracked fix moves the tracker's estimate of the readings' bias (a
        head's calibration offset, an IMU's drift) this fraction of the way to the fix's
        own attitude less the reading; later readings are corrected by it. The estimate
        outlives :meth:`reset` (it belongs to the sensor). 0: readings as given.
    gap_s : float or None, keyword-only
        A frame whose ``timestamp`` is more than this many seconds after the previous
        step's (or before it) follows a break in the odometry: a fall (the robot gets up
        turned where it fell), a pause, dropped frames. Its heading is the compass's, not
        the odometry's: the frame is searched as for a lost track (reason ``"gap"``), and
        without features it returns the track's position with the compass heading. None:
        timestamps are never used.
    hold_lost : bool, keyword-only
        When a track is lost on its score (not below ``lost_score``) and the global search's
        answer lies farther than ``jump_m`` away and is not confident, the lost track's
        prediction stays as a rival: it is reported again once it fits better over the
        next frames (``takeover_margin``), and dropped once it falls behind
        (``rival_drop``). A ball or a foot rolling into a view of far lines drops a right
        track's score for a frame; an unsure answer elsewhere is a guess. False: the
        global answer and its twins replace every hypothesis.
    guess_no_fall : bool, keyword-only
        While the track is an unsure relocalisation's guess, or a relocalisation whose
        results still wait for confirmation (both: see ``confirm_frames``), a lost track gets
        no fall search (``fall_margin``): where the robot stood was itself a guess, and an
        answer near it would outrank a global answer that is as good. False: the fall
        search runs for every lost track.

    Examples
    --------
    >>> tr = Tracker(Locator("soccer_field"), rng=0)                          # doctest: +SKIP
    >>> r = tr.step(img, heading_deg=40.0, odometry=(0.1, 0.0, 2.0))         # doctest: +SKIP
    >>> r.mode, r.x, r.y, r.heading_deg, r.evaluations                       # doctest: +SKIP
    """

    locator: Any
    box_m: float = 0.6
    heading_box_deg: float = 25.0
    lost_score: float = 0.45
    score_drop: float = 0.6
    jump_m: float = 0.5
    particles: int = 10
    iterations: int = 5
    heading_gate_deg: float = 12.0
    compass_sigma_deg: float | None = 30.0
    view_margin: float = 0.2
    max_miss_growth_m: float = 1.8
    symmetries: Sequence[Symmetry] | None = None
    rng: Any = None
    recheck_every: int | None = 4
    recheck_unconfirmed: int | None = 1
    switch_margin: float = 0.02
    alpha: float = 0.5
    prior_sigma_m: float | None = 0.15
    prior_sigma_deg: float | None = 4.0
    prior_weight: float | None = 0.2
    max_hypotheses: int = 4
    rival_margin: float = 0.05
    confirm_frames: int = 3
    takeover_margin: float = 0.1
    rival_drift: float = 0.01
    rival_drop: float = 0.15
    local_search: str = "polish"
    carry_attitude: float = 0.8
    rival_needs_confidence: bool = True
    doubt_yields: bool = True
    doubt_rival_margin: float | None = 0.1
    doubt_below: float = 0.8
    dead_reckon: bool = True
    repolish_below: float | None = 0.85
    attitude_retry_deg: float | None = 1.5
    fall_margin: float | None = 0.1
    doubtful_lost_score: float | None = 0.7
    compass_lost_frames: int = 2
    predict_sigma: tuple[float, float, float] = (0.02, 0.02, 1.0)
    fuse: bool = True
    covariance_scale: float | None = None
    odometry_sigma: tuple[float, float, float, float] = (0.005, 0.15, 0.5, 0.1)
    attitude_sigma_deg: float = 0.5
    attitude_bias_rate: float = 0.05
    gap_s: float | None = 1.0
    hold_lost: bool = True
    guess_no_fall: bool = True
    _hyps: list[_Hyp] = field(default_factory=list, init=False, repr=False)
    _since_global: int = field(default=0, init=False, repr=False)
    _recent: list[float] = field(default_factory=list, init=False, repr=False)
    _frame: int = field(default=0, init=False, repr=False)
    _misses: int = field(default=0, init=False, repr=False)
    _unconfirmed: int = field(default=0, init=False, repr=False)
    _doubtful: bool = field(default=False, init=False, repr=False)
    _attitude: tuple[float, float] | None = field(default=None, init=False, repr=False)
    _cov: np.ndarray | None = field(default=None, init=False, repr=False)
    _compass_off: int = field(default=0, init=False, repr=False)
    _last_t: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (self.box_m > 0 and self.jump_m > 0 and self.particles >= 1 and self.iterations >= 1):
            raise MapmatchError("Tracker needs box_m > 0, jump_m > 0, particles ≥ 1 and iterations ≥ 1")
        ru = self.recheck_unconfirmed
        if ru is not None and not (isinstance(ru, (int, np.integer)) and not isinstance(ru, bool) and ru >= 1):
            raise MapmatchError(f"recheck_unconfirmed must be None or a positive integer, got {ru!r}")
        if not (isinstance(self.confirm_frames, (int, np.integer)) and self.confirm_frames >= 0):
            raise MapmatchError(f"confirm_frames must be a non-negative integer, got {self.confirm_frames!r}")
        if not (isinstance(self.carry_attitude, (int, float)) and 0.0 <= self.carry_attitude <= 1.0):
            raise MapmatchError(f"carry_attitude must be a fraction in [0, 1], got {self.carry_attitude!r}")
        if self.prior_weight is not None and not (isinstance(self.prior_weight, (int, float))
                                                  and math.isfinite(self.prior_weight) and self.prior_weight >= 0):
            raise MapmatchError(f"prior_weight must be None or a non-negative number, got {self.prior_weight!r}")
        if not (isinstance(self.doubt_below, (int, float)) and 0.0 <= self.doubt_below <= 1.0):
            raise MapmatchError(f"doubt_below must be a confidence in [0, 1], got {self.doubt_below!r}")
        for name in ("takeover_margin", "rival_drift", "rival_drop"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise MapmatchError(f"{name} must be a non-negative number, got {v!r}")
        if not (isinstance(self.compass_lost_frames, (int, np.integer)) and self.compass_lost_frames >= 0):
            raise MapmatchError(f"compass_lost_frames must be a non-negative integer, got {self.compass_lost_frames!r}")
        if self.gap_s is not None and not (isinstance(self.gap_s, (int, float)) and self.gap_s > 0):
            raise MapmatchError(f"gap_s must be None or a positive number of seconds, got {self.gap_s!r}")
        a = self.attitude_retry_deg
        if a is not None and not (isinstance(a, (int, float)) and not isinstance(a, bool)
                                  and math.isfinite(a) and a > 0):
            raise MapmatchError(f"attitude_retry_deg must be None or a positive number of degrees, got {a!r}")
        for name in ("repolish_below", "fall_margin", "doubtful_lost_score"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise MapmatchError(f"{name} must be None or a number, got {v!r}")
        m = self.doubt_rival_margin
        if m is not None and not (isinstance(m, (int, float)) and math.isfinite(m) and m >= 0):
            raise MapmatchError(f"doubt_rival_margin must be None or a non-negative number, got {m!r}")
        _check_sigmas("predict_sigma", self.predict_sigma, ("m", "m", "deg"))
        c = self.covariance_scale
        if c is not None and not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0):
            raise MapmatchError(f"covariance_scale must be None or a positive number, got {c!r}")
        _check_sigmas("odometry_sigma", self.odometry_sigma, ("m", "fraction", "deg", "fraction"))
        attitude_reading((0.0, 0.0), self.attitude_sigma_deg)  # raises on a bad σ
        if not (isinstance(self.attitude_bias_rate, (int, float)) and 0.0 <= self.attitude_bias_rate <= 1.0):
            raise MapmatchError(f"attitude_bias_rate must be a fraction in [0, 1], got {self.attitude_bias_rate!r}")
        self._bias = np.zeros(2)  # (tilt, roll) degrees to add to the readings
        if self.local_search not in ("polish", "swarm"):
            raise MapmatchError(f"local_search must be 'polish' or 'swarm', got {self.local_search!r}")
        self._gen = np.random.default_rng(self.rng)
        self.matcher = self.locator.matcher
        self._tracking = _gated(self.matcher, self.heading_gate_deg, self.prior_weight)
        self._wide = _gated(self.matcher, self.heading_gate_deg, self.prior_weight, scales=None)
        self._local = ParticleSwarm(particles=self.particles, iterations=self.iterations, boundary="reflect")
        self._can_box = accepts(self.matcher.run, "box", "optimiser", "seeds")
        self._can_prior = accepts(self.matcher.run, "position_prior")
        self._can_observe = hasattr(self.matcher, "observe") and accepts(self.matcher.run, "observed")
        self._can_carry = self._can_observe and accepts(self.matcher.observe, "attitude")
        self._can_look = self._can_observe and accepts(self.matcher.observe, "tracking")
        self._can_read = self._can_observe and accepts(self.matcher.observe, "attitude_reading")
        # the tracker keeps its own rivals: a global search's second look only adds doubt
        self._one_look = {"second_look": False} if accepts(self.matcher.run, "second_look") else {}
        self._can_polish = (self.local_search == "polish" and self._can_observe and hasattr(self.matcher, "polish")
                            and bool(getattr(getattr(self.matcher, "settings", None), "refine", False)))
        if self.symmetries is None:
            grid = getattr(self.matcher, "grid", None)
            self.symmetries = map_symmetries(grid) if isinstance(grid, MapGrid) else ()

    # ------------------------------------------------------------------ API
    def reset(self) -> None:
        """Forget the track: the next step searches globally."""
        self._hyps, self._recent, self._misses, self._since_global = [], [], 0, 0
        self._unconfirmed, self._attitude, self._doubtful, self._cov, self._compass_off = 0, None, False, None, 0

    @property
    def hypotheses(self) -> tuple[Hypothesis, ...]:
        """Hypotheses alive now, best first."""
        return tuple(_public(h) for h in self._hyps)

    def step(
        self,
        image: np.ndarray,
        *,
        heading_deg: float | None,
        odometry: Sequence[float] | None = None,
        timestamp: float | None = None,
        rng: Any = None,
        heading_sigma_deg: float | None = None,
        attitude_deg: tuple[float, float] | None = None,
        attitude_sigma_deg: float | None = None,
    ) -> TrackResult:
        """Locate the camera in the next frame.

        Parameters
        ----------
        image : ndarray, shape (height, width[, 3])
            The camera image (as :meth:`Locator.locate` accepts).
        heading_deg : float or None, keyword-only
            Compass reading, degrees counter-clockwise from the map's +x; None (or
            non-finite) when there is none this frame. A global search needs one, or
            falls back to the last tracked heading.
        odometry : (dx, dy, dtheta_deg) or None, keyword-only
            Motion since the previous frame in the previous robot frame (metres, degrees).
        timestamp : float or None, keyword-only
            Seconds; reported back, and a gap longer than ``gap_s`` since the previous
            step's breaks the odometry (the heading comes from the compass).
        rng : seed or Generator, keyword-only
            Randomness of this step (default: drawn from the tracker's ``rng``).
        heading_sigma_deg : float or None, keyword-only
            This reading's 1-σ error (default ``compass_sigma_deg``).
        attitude_deg : (tilt_deg, roll_deg) or None, keyword-only
            The camera's tilt and roll as an attitude sensor measures them this frame (an
            IMU with the head's joint angles), ``camera.json``'s convention, degrees. Every
            look at the frame is rectified with it, and every polish starts there and
            pays for leaving it (Gaussian, ``attitude_sigma_deg``) instead of estimating
            the attitude from the lines; a view of one line then keeps its distance.
            None: no reading this frame.
        attitude_sigma_deg : float or None, keyword-only
            This reading's 1-σ error (default: the tracker's ``attitude_sigma_deg``).

        Returns
        -------
        TrackResult

        Raises
        ------
        MapmatchError
            Bad odometry or attitude reading (or one for a matcher that takes none), or a
            global search with neither compass nor track; image errors
            of the matcher, and feature errors while there is no track (with a track and
            ``dead_reckon``, a frame without features returns the prediction). On an
            error the hypotheses keep their odometry prediction (dead reckoning) and the
            next box is larger.
        """
        t0 = time.perf_counter()
        gen = np.random.default_rng(rng) if rng is not None else self._gen
        compass = _compass(heading_deg)
        gap = self._gap(_timestamp(timestamp))
        reading = attitude_reading(attitude_deg, self.attitude_sigma_deg if attitude_sigma_deg is None
                                   else attitude_sigma_deg)
        if reading is not None and not self._can_read:
            raise MapmatchError("this locator's matcher takes no attitude reading (attitude_deg)")
        if reading is not None:
            reading = (reading[0] + float(self._bias[0]), reading[1] + float(self._bias[1]), reading[2])
        frame, self._frame = self._frame, self._frame + 1
        predicted = [_Hyp(predict_pose(h.pose, odometry), h.score) for h in self._hyps]
        q = self._motion_noise(odometry) if self.fuse else None
        for h, p in zip(self._hyps, predicted):
            h.pose = p.pose.copy()  # dead reckoning survives a failed frame
            if q is not None and h.cov is not None:
                h.cov = h.cov + q
        self._misses += 1  # cleared below once this frame gives a fix
        sig = self.compass_sigma_deg if heading_sigma_deg is None else heading_sigma_deg
        off = (compass is not None and sig is not None and bool(self._hyps)
               and not any(_agrees(h, compass, sig) for h in self._hyps))
        self._compass_off = self._compass_off + 1 if off else 0
        if gap and compass is not None and self._hyps:
            self._turn_to(compass)
        try:
            # the frame's features, once for every search of this step
            view = self._observe(image, reading, full=gap)
            res, mode, reason, evals = self._search(view, compass, gen, gap=gap)
        except NoFeaturesError:
            if not (self.dead_reckon and self._hyps):
                raise
            return self._dead_reckoned(predicted, frame, timestamp, t0)
        self._misses = 0
        cov = self._reported_covariance(res, mode)
        if cov is not None:
            self._cov = cov
        self._remember_attitude(res, mode)
        self._learn_bias(res, mode, view)
        self._disambiguate(compass, heading_sigma_deg)
        best = self._hyps[0]
        self._confirm(mode, predicted, best, res)
        pred = None
        if predicted and mode == "track":
            pred = _public(predicted[0])
        timings = {**res.timings_ms, "step": 1000.0 * (time.perf_counter() - t0)}
        base = {**res.__dict__, "x": float(best.pose[0]), "y": float(best.pose[1]),
                "heading_deg": float(best.pose[2]), "score": float(best.score), "covariance": cov,
                "evaluations": int(evals), "timings_ms": timings,
                "confident": False if (self._contested() or self._unproven()) else res.confident}
        return TrackResult(**base, mode=mode, reason=reason, hypotheses=self.hypotheses,
                           predicted=pred, timestamp=timestamp, frame=frame)

    # --------------------------------------------------------------- stages
    def _reported_covariance(self, res: LocateResult, mode: str) -> np.ndarray | None:
        """The result's covariance as reported: a tracked fix's scaled by ``covariance_scale``."""
        if res.covariance is None:
            return None
        cov = np.asarray(res.covariance, float)
        if mode != "track":
            return cov
        scale = self.covariance_scale
        if scale is None:
            scale = _COV_SCALE_FUSED if self.fuse else _COV_SCALE_RAW
        return float(scale) * cov

    def _dead_reckoned(self, predicted: list[_Hyp], frame: int, timestamp: float | None, t0: float) -> TrackResult:
        """A frame without features: the odometry's prediction, its covariance grown by
        ``predict_sigma`` per frame since the last fix, flagged not confident."""
        best = self._hyps[0]
        cov = None
        if self._cov is not None:
            cov = self._cov + self._misses * np.diag(np.square(np.asarray(self.predict_sigma, float)))
        return TrackResult(x=float(best.pose[0]), y=float(best.pose[1]), heading_deg=float(wrap_deg(best.pose[2])),
                           score=float("nan"), evaluations=0, heading_source="odometry", n_points=0,
                           timings_ms={"step": 1000.0 * (time.perf_counter() - t0)}, confidence=0.0,
                           confident=False, covariance=cov, mode="predict", reason="no-features",
                           hypotheses=self.hypotheses, predicted=_public(predicted[0]), timestamp=timestamp,
                           frame=frame)

    def _observe(self, image: np.ndarray, reading: tuple[float, float, float] | None, *,
                 full: bool = False) -> _Frame:
        """The frame's features, once for every search of this step (with the last fix's
        attitude while tracking, when ``carry_attitude``; with the sensor's ``reading``, when
        there is one). ``full``: the global search's look even while tracking (after a gap,
        the step searches globally anyway)."""
        if not self._can_observe:
            return _Frame(image)
        kw: dict[str, Any] = {}
        tracking = bool(self._hyps) and not full
        if tracking and self._can_look:
            kw["tracking"] = True  # the matcher's cheaper look, if it has one
        if tracking and self.carry_attitude > 0 and self._can_carry and self._attitude is not None:
            kw["attitude"] = self._attitude
        tracked = bool(kw)
        if reading is not None:
            kw["attitude_reading"] = reading
        return _Frame(image, self.matcher.observe(image, **kw), tracked=tracked, reading=reading)

    def _full_look(self, view: _Frame) -> _Frame:
        """The frame as a global search needs it: full size and levelled (far lines count),
        or rectified with the sensor's reading."""
        if not view.tracked:
            return view
        kw = {} if view.reading is None else {"attitude_reading": view.reading}
        return _Frame(view.image, self.matcher.observe(view.image, **kw), reading=view.reading)

    def _carried(self, attitude: tuple[float, float] | None) -> tuple[float, float] | None:
        """``carry_attitude`` × a fix's ``(Δtilt, Δroll)``: the next frame's expected attitude."""
        if attitude is None:
            return None
        k = float(self.carry_attitude)
        return k * attitude[0], k * attitude[1]

    def _remember_attitude(self, res: LocateResult, mode: str) -> None:
        """Keep the fix's attitude for the next frame only from a confident tracked fix: the
        attitude polished at a wrong pose (a view that lost the track) would bend the next
        frames' top views."""
        ok = mode == "track" and bool(res.confident)
        self._attitude = self._carried(_fix_attitude(res)) if ok else None

    def _learn_bias(self, res: LocateResult, mode: str, view: _Frame) -> None:
        """Move the readings' bias estimate towards a confident tracked fix's attitude less
        the raw reading: by ``attitude_bias_rate`` × (the fix's attitude − the corrected
        reading it was polished from). The fix sits between that reading and what the lines
        say, so the estimate converges on what the lines say."""
        used = getattr(view.observed, "reading", None)  # (Δtilt, Δroll, σ), bias included
        fix = _fix_attitude(res)
        if not (used and fix and self.attitude_bias_rate > 0 and mode == "track" and bool(res.confident)):
            return
        step = self.attitude_bias_rate * (np.array(fix) - np.array(used[:2]))
        self._bias = np.clip(self._bias + step, -_MAX_BIAS_DEG, _MAX_BIAS_DEG)

    def _gap(self, t: float | None) -> bool:
        """Whether ``t`` lies more than ``gap_s`` after (or at all before) the previous
        step's timestamp; remembers ``t``."""
        last, self._last_t = self._last_t, (t if t is not None else self._last_t)
        if self.gap_s is None or t is None or last is None:
            return False
        return t - last > self.gap_s or t < last

    def _turn_to(self, compass: float) -> None:
        """After a gap: the reported position with the compass heading, and its twins."""
        old = self._hyps[0]
        pose = old.pose.copy()
        pose[2] = compass
        self._hyps = self._twinned(pose, old.score, old.attitude)
        for h in self._hyps:
            h.ema = old.ema

    def _twinned(self, pose: np.ndarray, score: float, attitude: tuple[float, float] | None) -> list[_Hyp]:
        """A hypothesis at ``pose`` and one at each of its twins under the map's symmetries."""
        return [_Hyp(pose, score, attitude=attitude)] + [_Hyp(s.twin(pose), score, attitude=attitude)
                                                         for s in self.symmetries or ()]

    def _search(self, view: _Frame, compass: float | None, gen: np.random.Generator, *, gap: bool = False
                ) -> tuple[LocateResult, str, str, int]:
        """Local search when there is a track and it holds, else global."""
        if not self._hyps or not self._can_box:
            reason = "start" if not self._hyps else "no-box-search"
            res, evals = self._global(view, compass, gen, None)
            return res, "global", reason, evals
        if gap:  # the odometry broke: search as for a lost track (``view`` is the full look)
            res, evals = self._global(view, compass, gen, None, look_near=True)
            return res, "global", "gap", evals
        res, reason, evals = self._track(view, gen)
        if not reason and self._compass_off >= self.compass_lost_frames > 0:
            reason = "compass"
        if reason:
            g, more = self._global(self._full_look(view), compass, gen, res)
            return g, "global", reason, evals + more
        self._since_global += 1
        every = self.recheck_every
        if every and self.recheck_unconfirmed and self._unconfirmed > 0:
            every = min(every, self.recheck_unconfirmed)  # a wrong relocalisation is cheapest to undo at once
        if every and self._since_global >= every and compass is not None:
            return self._recheck(view, compass, gen, res, evals)
        return res, "track", "", evals

    def _recheck(self, view: _Frame, compass: float, gen: np.random.Generator, tracked: LocateResult,
                 evals: int) -> tuple[LocateResult, str, str, int]:
        """A periodic global search: a track that locked onto a wrong place (a kidnap that the
        local score did not notice) gives way to a clearly better fit elsewhere."""
        self._since_global = 0
        g = self._locate(self._full_look(view), compass, gen)
        far = all(math.hypot(g.x - h.pose[0], g.y - h.pose[1]) > self.jump_m for h in self._hyps)
        to_reported = math.hypot(g.x - self._hyps[0].pose[0], g.y - self._hyps[0].pose[1])
        near_reported = to_reported <= self.jump_m
        if (self.doubt_yields and self._doubtful and bool(g.confident) and g.score > tracked.score + self.switch_margin
                and to_reported > 0.15):
            # the track is an unsure relocalisation's guess: a confident, better answer replaces it
            res, _ = self._global(view, compass, gen, None, found=g)
            return res, "global", "recheck", evals + g.evaluations
        if self._doubtful and bool(g.confident) and near_reported:
            self._doubtful = False
        # a view that fits several places alike (one line) proposes none of them: only a
        # confident search elsewhere is worth tracking as a rival
        sure = (g.confident is None or bool(g.confident) or not self.rival_needs_confidence
                or (self._doubtful and self.doubt_rival_margin is not None
                    and g.score > tracked.score + self.doubt_rival_margin))
        if far and sure and g.score > tracked.score + self.switch_margin:
            # a rival: it has to keep fitting better over the next frames to be reported
            rival = _Hyp(np.array([g.x, g.y, g.heading_deg]), g.score, rival=True, attitude=_fix_attitude(g))
            # it starts just below the current track and overtakes only by fitting better later
            rival.ema = min(float(g.score), self._hyps[0].ema - 1e-6)
            # the reported track stays first (it is overtaken in _track, by its margin)
            rest = sorted(self._hyps[1:] + [rival], key=lambda h: -h.ema)
            self._hyps = ([self._hyps[0]] + rest)[: self.max_hypotheses]
        return tracked, "track", "", evals + g.evaluations

    def _track(self, view: _Frame, gen: np.random.Generator) -> tuple[LocateResult, str, int]:
        """Search a small box around every hypothesis; the reason to go global, if any."""
        half = self.box_m + min(self.max_miss_growth_m, self.box_m * (self._misses - 1))
        out: list[tuple[LocateResult, _Hyp]] = []
        evals = 0
        for h in self._hyps:
            r, n = self._local_fix(view, h, half, gen)
            evals += n
            out.append((r, h))
        ranked = self._ranked(out)
        best_r, best_h = ranked[0]
        reason = self._lost(best_r, best_h, half)
        if not reason:
            for r, h in out:
                h.pose = self._fused(h, r) if self.fuse else np.array([r.x, r.y, r.heading_deg])
                h.update(r.score, self.alpha)
                h.attitude = _fix_attitude(r)
            kept = [h for _, h in ranked if not (h.rival and h.lead < -self.rival_drop)]
            self._hyps = _merge(kept)[: self.max_hypotheses]
            self._remember(best_r.score)
        return best_r, reason, evals

    def _local_fix(self, view: _Frame, h: _Hyp, half: float, gen: np.random.Generator) -> tuple[LocateResult, int]:
        """One hypothesis's fix near its prediction, under the odometry prior, and the
        evaluations it took (every polish counts when it was polished again: with the wide
        loss, then from other attitudes, ``attitude_retry_deg``)."""
        x, y, hd = h.pose
        kw: dict[str, Any] = {}
        if self.prior_sigma_m and self._can_prior:
            prior = (float(x), float(y), self.prior_sigma_m + 0.5 * (half - self.box_m))
            if self.prior_sigma_deg:
                prior += (float(hd), float(self.prior_sigma_deg))
            kw["position_prior"] = prior
        if not self._can_polish:
            r = view.run(self._tracking, heading_deg=float(hd), rng=_child(gen), box=_box(x, y, half),
                         optimiser=self._local, seeds=np.array([[x, y]]), **kw)
            return r, r.evaluations
        start, expect = (float(x), float(y), float(hd)), self._carried(h.attitude)
        r = self._tracking.polish(view.image, pose=start, attitude=expect, observed=view.observed, **kw)
        if self.repolish_below is None or r.score >= self.repolish_below:
            return r, r.evaluations
        # a poor fit: the attitude may have run off; the wide loss pulls it back
        w = self._wide.polish(view.image, pose=start, attitude=expect, observed=view.observed, **kw)
        best, n = (w if w.score > r.score else r), r.evaluations + w.evaluations
        step = self.attitude_retry_deg
        if step and view.reading is None and best.score < self._score_floor():
            # a polish started a degree off the camera's attitude can stall where the lines do
            # not fit, held at the prediction by its prior: the track would be lost for that
            e = expect if expect is not None else (0.0, 0.0)
            for dt, dr in ((step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)):
                a = self._tracking.polish(view.image, pose=start, attitude=(e[0] + dt, e[1] + dr),
                                          observed=view.observed, **kw)
                n += a.evaluations
                if a.score > best.score:
                    best = a
        return best, n

    def _score_floor(self) -> float:
        """The tracked score below which the track is lost on its score (``lost_score``,
        ``doubtful_lost_score`` for a guess, ``score_drop`` × the recent mean)."""
        floor = self.lost_score
        if self._doubtful and self.doubtful_lost_score is not None:
            floor = max(floor, self.doubtful_lost_score)
        if self._recent:
            floor = max(floor, self.score_drop * float(np.mean(self._recent)))
        return floor

    def _ranked(self, out: list[tuple[LocateResult, _Hyp]]) -> list[tuple[LocateResult, _Hyp]]:
        """This step's results, the reported hypothesis first, the others by their lead.

        Each other hypothesis sums how much better than the reported one it fits, frame
        by frame, less ``rival_drift`` (a sequential test: a place odometry has not
        followed has to keep fitting better). It is reported once that lead passes
        ``takeover_margin``; a rival whose lead falls below ``−rival_drop`` is dropped, a
        twin's lead stops there (only the compass or the view tells twins apart).
        """
        reported = out[0][0].score
        for r, h in out[1:]:
            h.lead = max(h.lead + float(r.score) - float(reported) - self.rival_drift, -self.rival_drop - 1e-9)
        rest = sorted(range(1, len(out)), key=lambda i: -out[i][1].lead)
        if rest and out[rest[0]][1].lead > self.takeover_margin:
            new, old = out[rest[0]][1], out[0][1]
            new.lead, old.lead = 0.0, 0.0
            return [out[rest[0]], out[0]] + [out[i] for i in rest[1:]]
        return [out[0]] + [out[i] for i in rest]

    def _motion_noise(self, odometry: Sequence[float] | None) -> np.ndarray:
        """Covariance (3, 3) odometry adds in one frame: ``odometry_sigma`` = (m, fraction
        of the distance, degrees, fraction of the turn)."""
        st, kt, sr, kr = (float(v) for v in self.odometry_sigma)
        dx, dy, dth = _odometry(odometry) if odometry is not None else (0.0, 0.0, 0.0)
        t = st + kt * math.hypot(dx, dy)
        r = sr + kr * abs(dth)
        return np.diag([t * t, t * t, r * r])

    def _fused(self, h: _Hyp, r: LocateResult) -> np.ndarray:
        """The hypothesis's predicted pose updated by this frame's fix: a Kalman update
        with the fix's covariance (``h.cov`` becomes the updated covariance).

        Along a line the view does not pin down, the fix's variance is large and odometry
        holds the pose; the fix's own small biases there would otherwise add up, frame by
        frame, into a slide along the line. An update that would move the position farther
        from the prediction than the fix lies (and more than ``_OVERSHOOT_M``) takes the fix
        as it is: a prediction sure of one axis and correlated with the other turns a fix a
        few σ off along the first into a jump along the second (seed 6 without a sensor,
        frame 452: 15 cm along y became 1.4 m along x).
        """
        z = np.array([r.x, r.y, r.heading_deg], float)
        R = None if r.covariance is None else np.asarray(r.covariance, float)
        if h.cov is None or R is None or not (np.isfinite(R).all() and np.isfinite(h.cov).all()):
            h.cov = None if R is None else R.copy()
            return z
        nu = z - h.pose
        nu[2] = float(angle_diff_deg(z[2], h.pose[2]))
        try:
            K = np.linalg.solve(h.cov + R, h.cov).T  # P (P + R)⁻¹, both symmetric
        except np.linalg.LinAlgError:
            h.cov = R.copy()
            return z
        step = K @ nu
        if math.hypot(step[0], step[1]) > max(math.hypot(nu[0], nu[1]), _OVERSHOOT_M):
            # the update would carry the pose past the fix: the prediction's cross-covariance
            # (learnt along a line) extrapolating an innovation far outside its ellipse
            h.cov = R.copy()
            return z
        P = (np.eye(3) - K) @ h.cov
        h.cov = 0.5 * (P + P.T)
        out = h.pose + step
        out[2] = wrap_deg(out[2])
        return out

    def _lost(self, r: LocateResult, h: _Hyp, half: float) -> str:
        if r.score < self._score_floor():
            return "score"
        if math.hypot(r.x - h.pose[0], r.y - h.pose[1]) > min(self.jump_m, half):
            return "jump"
        if abs(float(angle_diff_deg(r.heading_deg, h.pose[2]))) > self.heading_box_deg:
            return "heading"
        return ""

    def _global(self, view: _Frame, compass: float | None, gen: np.random.Generator,
                tracked: LocateResult | None, *, found: LocateResult | None = None,
                look_near: bool = False) -> tuple[LocateResult, int]:
        """The locator's full search (or its answer ``found``, already run on this frame); its
        pose and its twins replace the hypotheses. The near look around the track runs
        when the track was lost (``tracked``) or ``look_near``."""
        prior = compass if compass is not None else (float(self._hyps[0].pose[2]) if self._hyps else None)
        if prior is None:
            raise MapmatchError("the first frame of a track (or a lost track) needs a compass heading_deg")
        res = self._locate(view, prior, gen) if found is None else found
        evals = 0 if found is not None else res.evaluations
        if found is None and (tracked is not None or look_near) and self._fall_search_runs():
            try:
                near = self._near_look(view, prior, gen)
            except MapmatchError:
                near = None  # the lost track had drifted off the map: nothing to look at there
            if near is not None:
                evals += near.evaluations
                if self._inside_box(near) and near.score >= res.score - self.fall_margin:
                    res = near  # a fall turns the robot where it stood: a fit as good there wins
        if tracked is not None and tracked.score > res.score:
            res = tracked  # the global search did no better: keep the local answer
        held = self._held(res, tracked)
        pose = np.array([res.x, res.y, res.heading_deg])
        att = _fix_attitude(res)
        self._hyps = self._twinned(pose, res.score, att)
        for h in self._hyps:
            h.update(res.score, 1.0)
            if res.covariance is not None:
                h.cov = np.asarray(res.covariance, float).copy()
        if held is not None:
            self._hyps = (self._hyps + [held])[: self.max_hypotheses]
        self._recent = [res.score]
        self._since_global = 0
        return res, evals

    def _fall_search_runs(self) -> bool:
        """Whether a lost track gets the search around where it stood (``fall_margin``):
        not while the track was itself an unsure guess or a relocalisation not yet confirmed
        (``guess_no_fall``), since then where the robot stood is a guess too."""
        return (self.fall_margin is not None and bool(self._hyps) and self._can_box
                and not (self.guess_no_fall and self._unproven()))

    def _held(self, res: LocateResult, tracked: LocateResult | None) -> _Hyp | None:
        """The lost track's prediction as a rival of an unsure global answer elsewhere
        (``hold_lost``), or None.

        A ball or a robot's foot that rolls into a view of far lines can drop the tracked
        score below ``score_drop`` × its recent mean for a frame; an unsure global answer
        elsewhere would then replace a track that was right. Held as a rival, the old
        place is reported again only once it fits better over the next frames (its lead
        passes ``takeover_margin``); after a kidnap it fits worse and is dropped.
        """
        if not (self.hold_lost and tracked is not None and self._hyps and res is not tracked):
            return None
        old = self._hyps[0]
        far = math.hypot(res.x - old.pose[0], res.y - old.pose[1]) > self.jump_m
        if not (far and res.confident is not None and not bool(res.confident) and tracked.score >= self.lost_score):
            return None
        return _Hyp(old.pose.copy(), float(tracked.score), ema=float(tracked.score), rival=True,
                    attitude=old.attitude, cov=None if old.cov is None else old.cov.copy())

    def _near_look(self, view: _Frame, heading: float, gen: np.random.Generator) -> LocateResult:
        """A small swarm in ``box_m`` around the lost track's position, heading from the compass
        (or the line heading near it): where a fall leaves the robot."""
        x, y = (float(v) for v in self._hyps[0].pose[:2])
        return view.run(self._tracking, heading_deg=float(heading), rng=_child(gen), box=_box(x, y, self.box_m),
                        optimiser=self._local, seeds=np.array([[x, y]]))

    def _inside_box(self, r: LocateResult) -> bool:
        """Whether a near look's answer stayed in the box it searched (its polish may slide
        out of it, onto a place that is no longer where the robot stood)."""
        x, y = (float(v) for v in self._hyps[0].pose[:2])
        return abs(r.x - x) <= self.box_m and abs(r.y - y) <= self.box_m

    def _locate(self, view: _Frame, heading: float, gen: np.random.Generator) -> LocateResult:
        """The matcher's global search (on this step's observation when there is one)."""
        if view.observed is None:
            return self.matcher.locate(view.image, heading_deg=heading, rng=_child(gen))
        return view.run(self.matcher, heading_deg=heading, rng=_child(gen), **self._one_look)

    def _disambiguate(self, compass: float | None, sigma: float | None) -> None:
        """Drop hypotheses the compass or the view rules out (never all of them)."""
        sigma = self.compass_sigma_deg if sigma is None else sigma
        hyps = self._hyps
        if compass is not None and sigma is not None and len(hyps) > 1:
            ok = [h for h in hyps if _agrees(h, compass, sigma)]
            hyps = ok or hyps  # the compass disagrees with every one: do not trust it
        top = max(h.score for h in hyps)
        reported = self._hyps[0]
        # the reported track gives way only by the sequential test (_ranked) or by a lost track:
        # one frame's fit of a fresh rival is no reason to drop the place odometry followed
        self._hyps = [h for h in hyps if h.score >= top - self.view_margin or h is reported]

    def _confirm(self, mode: str, predicted: list[_Hyp], best: _Hyp, res: LocateResult) -> None:
        """Count down the results that wait for tracking to confirm a relocalisation."""
        if self._unconfirmed > 0:
            self._unconfirmed -= 1
        far = [math.hypot(best.pose[0] - p.pose[0], best.pose[1] - p.pose[1]) > self.jump_m for p in predicted]
        # a (re)start from a global search that was itself unsure stays unsure until a
        # recheck's confident global search agrees: tracking an ambiguous view only
        # repeats its guess
        if mode == "global" and (not predicted or all(far)) and self.recheck_every:
            self._doubtful = self._a_guess(res)
        if not predicted:
            return
        # a global search that moved the track, or a rival that overtook the reported track
        if (mode == "global" and all(far)) or (mode == "track" and far[0]):
            self._unconfirmed = self.confirm_frames

    def _a_guess(self, res: LocateResult) -> bool:
        """Whether a global search's answer is only a guess: flagged not confident, or less
        confident than ``doubt_below`` (answers of a matcher without a flag never are)."""
        if res.confident is None:
            return False
        return not bool(res.confident) or (res.confidence is not None and float(res.confidence) < self.doubt_below)

    def _unproven(self) -> bool:
        """Whether the track is an unsure relocalisation's guess or a relocalisation whose
        results still wait for confirmation (``confirm_frames``): not yet evidence of its own."""
        return self._doubtful or self._unconfirmed > 0

    def _contested(self) -> bool:
        """Another live hypothesis (a twin the compass has not ruled out, a rival) runs within
        ``rival_margin`` of the reported one: the track is not sure which place it is."""
        best = self._hyps[0]
        return any(np.isfinite(h.ema) and h.ema >= best.ema - self.rival_margin for h in self._hyps[1:])

    def _remember(self, score: float) -> None:
        self._recent = (self._recent + [score])[-10:]


# ------------------------------------------------------------------ helpers
_OVERSHOOT_M = 0.05  # below this the update's step is noise, whatever its direction
_MAX_BIAS_DEG = 3.0  # a larger offset is a miscalibrated camera.json, not a sensor's drift


def _agrees(h: _Hyp, compass: float, sigma: float) -> bool:
    """The hypothesis's heading is within 3 σ of the compass reading."""
    return abs(float(angle_diff_deg(h.pose[2], compass))) <= 3.0 * sigma


def _check_sigmas(name: str, value: Any, units: tuple[str, ...]) -> None:
    """Raise unless ``value`` is one finite non-negative number per unit."""
    v = np.asarray(value, float) if np.ndim(value) == 1 else np.zeros(0)
    if v.shape != (len(units),) or not (np.isfinite(v).all() and (v >= 0).all()):
        raise MapmatchError(f"{name} must be {len(units)} non-negative numbers ({', '.join(units)}), got {value!r}")


def _box(x: float, y: float, half: float) -> np.ndarray:
    """The search box ``[[x − half, x + half], [y − half, y + half]]``, metres."""
    return np.array([[x - half, x + half], [y - half, y + half]])


def _merge(hyps: list[_Hyp], *, near_m: float = 0.15, near_deg: float = 10.0) -> list[_Hyp]:
    """Hypotheses best first, without those that converged onto a better one."""
    kept: list[_Hyp] = []
    for h in hyps:
        if not any(math.hypot(h.pose[0] - k.pose[0], h.pose[1] - k.pose[1]) < near_m
                   and abs(float(angle_diff_deg(h.pose[2], k.pose[2]))) < near_deg for k in kept):
            kept.append(h)
    return kept


def _fix_attitude(res: Any) -> tuple[float, float] | None:
    """``(Δtilt, Δroll)`` a result's polish found, degrees (None when it has none)."""
    extra = getattr(res, "extra", None) or {}
    a = (extra.get("tilt_correction_deg"), extra.get("roll_correction_deg"))
    if all(isinstance(v, float) and math.isfinite(v) for v in a):
        return float(a[0]), float(a[1])  # type: ignore[arg-type]
    return None


def _public(h: _Hyp) -> Hypothesis:
    return Hypothesis(float(h.pose[0]), float(h.pose[1]), float(wrap_deg(h.pose[2])), float(h.score))


def _child(gen: np.random.Generator) -> int:
    """A seed for one matcher call, so that each call's stream is independent of the others'."""
    return int(gen.integers(2**63 - 1))


def _gated(matcher: Any, max_deg: float, prior_weight: float | None = None, *, scales: int | None = 1) -> Any:
    """A shallow copy of ``matcher`` (same grid and caches, no rebuild) whose heading
    estimator is gated by the prior; the matcher itself unchanged if it has none."""
    inner = getattr(matcher, "heading", None)
    if not hasattr(inner, "estimate"):
        return matcher
    view = copy.copy(matcher)
    view.heading = GatedHeading(inner, max_deg)
    settings = getattr(matcher, "settings", None)
    if dataclasses.is_dataclass(settings) and hasattr(settings, "refine_scales_m"):
        # the prediction already is a good start: one hypothesis, a short polish, no sweep
        view.settings = dataclasses.replace(settings, hypotheses=1, refine_swarm=None, refine_rounds=4,
                                            heading_sweep_deg=0.0,
                                            refine_scales_m=settings.refine_scales_m[-scales:] if scales
                                            else settings.refine_scales_m)
        if prior_weight is not None and hasattr(settings, "prior_weight"):
            view.settings = dataclasses.replace(view.settings, prior_weight=float(prior_weight))
    return view


def _compass(h: Any) -> float | None:
    return _reading(h, "heading_deg must be a number of degrees or None")


def _timestamp(t: Any) -> float | None:
    return _reading(t, "timestamp must be a number of seconds or None")


def _reading(value: Any, problem: str) -> float | None:
    """``value`` as a number; None for None or a non-finite number (no reading this frame)."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MapmatchError(f"{problem}, got {value!r}") from None
    return v if math.isfinite(v) else None


def _odometry(odometry: Sequence[float]) -> tuple[float, float, float]:
    try:
        dx, dy, dth = (float(v) for v in odometry)
    except (TypeError, ValueError):
        raise MapmatchError(f"odometry must be (dx, dy, dtheta_deg), got {odometry!r}") from None
    if not all(math.isfinite(v) for v in (dx, dy, dth)):
        raise MapmatchError(f"odometry must be finite, got {odometry!r}")
    return dx, dy, dth
