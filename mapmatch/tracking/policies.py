"""The tracker's policies, one small unit each: the innovation gate that declares a track
lost, the doubt a fresh relocalisation carries, the recheck schedule, the search where a
fallen robot stood, the clock that spots a gap in the odometry, the compass monitor, and
the memory of the camera's attitude and its sensor's bias."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ..geometry import angle_diff_deg
from ..result import LocateResult
from ..sensors import odometry_reading
from .config import AttitudeSensor, LocalSearch, LostGate, MotionModel, Recheck, Recovery, TrackerConfig
from .hypotheses import TrackHypothesis, agrees

__all__ = ["MotionLimits", "InnovationGate", "RelocalisationDoubt", "RecheckSchedule", "FallSearch", "GapClock", "CompassMonitor",
           "AttitudeMemory", "fix_attitude", "flagged_unsure", "innovation_d2", "held_rival", "global_sure",
           "fit_verdict"]

# a larger offset is a miscalibrated camera.json, not a sensor's drift
_MAX_BIAS_DEG = 3.0


def fit_verdict(res: LocateResult) -> LocateResult:
    """``res`` with the confidence its fit earned before a camera's stated σ was charged for
    (``extra["camera_charge"]``: the chance the covariance leaves for the plugin's "right"
    radius): a track judges a global answer's place by its own rules, and its fused
    covariance says how near it is."""
    charge = res.extra.get("camera_charge")
    if not charge:
        return res
    return replace(res, confidence=float(charge["confidence"]), confident=bool(charge["confident"]))


def flagged_unsure(res: LocateResult) -> bool:
    """Whether ``res`` says it is not confident (a result with no flag says nothing)."""
    return res.confident is not None and not bool(res.confident)


def innovation_d2(r: LocateResult, h: TrackHypothesis, noise: np.ndarray) -> float | None:
    """The squared Mahalanobis distance of ``r``'s position from the prediction ``h``'s under
    ``h.cov + noise`` (position blocks; ``noise`` (3, 3) the fix's as the Kalman update takes
    it); None when it cannot be told (a singular or non-finite sum)."""
    S = np.asarray(h.cov, float)[:2, :2] + np.asarray(noise, float)[:2, :2]
    nu = np.array([r.x - h.pose[0], r.y - h.pose[1]])
    try:
        d2 = float(nu @ np.linalg.solve(S, nu))
    except np.linalg.LinAlgError:
        return None
    return d2 if math.isfinite(d2) else None


def fix_attitude(res: LocateResult) -> tuple[float, float] | None:
    """``(Δtilt, Δroll)`` a result's polish found, degrees (None when it has none)."""
    a = res.attitude
    if a is None or not (math.isfinite(a.tilt_deg) and math.isfinite(a.roll_deg)):
        return None
    return float(a.tilt_deg), float(a.roll_deg)


def global_sure(res: LocateResult, config: Recheck) -> bool | None:
    """Whether a global search's answer is sure enough to flag a track confident: None when
    the matcher gives no flag; False when it is not confident, or when its view's features
    span less than ``sure_extent_m`` (``extra["view_extent_m"]``, metres): a few decimetres
    of paint fit every repeat of their corner or line on the map, whatever the fit says."""
    if res.confident is None:
        return None
    if not bool(res.confident):
        return False
    least = config.sure_extent_m
    extent = res.extra.get("view_extent_m") if least is not None else None
    return not (extent is not None and math.isfinite(float(extent)) and float(extent) < least)


@dataclass(frozen=True)
class MotionLimits:
    """How far the camera can move in a frame: the process noise without odometry, and the
    gate that rejects an odometry reading no camera could have made."""

    config: MotionModel

    def interval(self, dt: float | None) -> float:
        """The frame's interval: the timestamps' when known, else ``frame_s``, seconds."""
        return self.config.frame_s if dt is None or not dt > 0 else float(dt)

    def free(self, dt: float) -> tuple[float, float]:
        """1-σ of a frame's motion without odometry: ``(metres, degrees)``."""
        return self.config.max_speed_mps * dt, self.config.max_turn_dps * dt

    def plausible(self, odometry: Sequence[float], dt: float) -> bool:
        """Whether an odometry reading moves no more than ``odometry_gate`` times the fastest
        motion of a frame (with a floor of 5 cm and 5°, for slow cameras)."""
        dx, dy, dth = odometry_reading(odometry)
        t, r = self.free(dt)
        g = self.config.odometry_gate
        return math.hypot(dx, dy) <= max(g * t, 0.05) and abs(dth) <= max(g * r, 5.0)


@dataclass
class InnovationGate:
    """Whether a tracked fix holds the track: its score against a floor, its innovation (the
    jump from the prediction, in position and heading) against the box."""

    config: LostGate
    recent: list[float] = field(default_factory=list)  # the last 10 tracked scores
    set_aside: int = 0  # fixes in a row set aside by their innovation

    def floor(self, doubtful: bool) -> float:
        """The score below which the track is lost (``lost_score``, ``doubtful_lost_score``
        for a guess, ``score_drop`` × the recent mean)."""
        c = self.config
        floor = c.lost_score
        if doubtful and c.doubtful_lost_score is not None:
            floor = max(floor, c.doubtful_lost_score)
        if self.recent:
            floor = max(floor, c.score_drop * float(np.mean(self.recent)))
        return floor

    def reason(self, r: LocateResult, h: TrackHypothesis, half: float, doubtful: bool) -> str:
        """Why the fix ``r`` of the prediction ``h`` loses the track (``""``: it holds)."""
        if r.score < self.floor(doubtful):
            return "score"
        if math.hypot(r.x - h.pose[0], r.y - h.pose[1]) > min(self.config.jump_m, half):
            return "jump"
        if abs(float(angle_diff_deg(r.heading_deg, h.pose[2]))) > self.config.heading_box_deg:
            return "heading"
        return ""

    def outlier(self, r: LocateResult, h: TrackHypothesis, noise: np.ndarray | None) -> bool:
        """Whether the fix ``r`` of the prediction ``h`` is set aside (``innovation_sigmas``):
        its position innovation's Mahalanobis distance under ``h.cov + noise`` (position blocks;
        ``noise`` (3, 3) the fix's as the Kalman update takes it) is beyond the gate, and fewer
        than ``innovation_frames`` fixes in a row were set aside before it. Counts the fixes
        set aside in a row."""
        k = self.config.innovation_sigmas
        if k is None or noise is None or h.cov is None:
            self.set_aside = 0
            return False
        d2 = innovation_d2(r, h, noise)
        if d2 is None or d2 <= k * k or self.set_aside >= self.config.innovation_frames:
            self.set_aside = 0
            return False
        self.set_aside += 1
        return True

    def remember(self, score: float) -> None:
        """A tracked frame's score."""
        self.recent = (self.recent + [score])[-10:]

    def restart(self, score: float) -> None:
        """A global search's score starts a new history."""
        self.recent = [score]


@dataclass
class RelocalisationDoubt:
    """How much a relocalisation is still a guess.

    ``unconfirmed`` counts down the results flagged not confident after a global search
    moved the track (or a rival overtook it); ``doubtful`` marks a track (re)started by a
    global search that was itself unsure, until a confident recheck lands near it;
    ``unverified`` (with ``sure_extent_m``) marks one (re)started by a global search that was
    not sure (:func:`global_sure`: unsure, or from a view too small to tell the map's repeats
    apart), until a sure recheck lands near it. Only ``doubtful`` changes how the track is searched;
    an ``unverified`` track is only never flagged confident: tracking around a guess repeats
    the guess, and another look at the same few decimetres of paint confirms nothing.
    """

    config: Recheck
    unconfirmed: int = 0
    doubtful: bool = False
    unverified: bool = False

    def a_guess(self, res: LocateResult) -> bool:
        """Whether a global search's answer is only a guess: flagged not confident, or less
        confident than ``doubt_below`` (answers of a matcher without a flag never are)."""
        if res.confident is None:
            return False
        return not bool(res.confident) or (res.confidence is not None
                                           and float(res.confidence) < self.config.doubt_below)

    def unproven(self) -> bool:
        """An unsure relocalisation's guess, or a relocalisation waiting for confirmation."""
        return self.doubtful or self.unconfirmed > 0

    def confirm(self, mode: str, predicted: list[TrackHypothesis], best: TrackHypothesis, res: LocateResult,
                jump_m: float) -> None:
        """Count down the results that wait for tracking to confirm a relocalisation."""
        if self.unconfirmed > 0:
            self.unconfirmed -= 1
        far = [math.hypot(best.pose[0] - p.pose[0], best.pose[1] - p.pose[1]) > jump_m for p in predicted]
        # a (re)start from a global search that was itself unsure stays unsure until a
        # recheck's confident global search agrees: tracking an ambiguous view only
        # repeats its guess
        if mode == "global" and (not predicted or all(far)):
            if self.config.recheck_every:
                self.doubtful = self.a_guess(res)
            # (without rechecks nothing confirms it: it stays unverified)
            self.unverified = self.config.sure_extent_m is not None and global_sure(res, self.config) is False
        if not predicted:
            return
        # a global search that moved the track, or a rival that overtook the reported track
        if (mode == "global" and all(far)) or (mode == "track" and far[0]):
            self.unconfirmed = self.config.confirm_frames


@dataclass
class RecheckSchedule:
    """When a tracked frame also gets a global search, and which answer becomes a rival."""

    config: Recheck
    since_global: int = 0

    def due(self, compass: float | None, unconfirmed: int) -> bool:
        """Count a tracked frame; whether its recheck is due (needs a compass)."""
        c = self.config
        self.since_global += 1
        every = c.recheck_every
        if every and c.recheck_unconfirmed and unconfirmed > 0:
            every = min(every, c.recheck_unconfirmed)  # a wrong relocalisation is cheapest to undo at once
        return bool(every and self.since_global >= every and compass is not None)

    def sure(self, g: LocateResult, tracked: LocateResult, doubtful: bool) -> bool:
        """Whether a recheck's answer ``g`` may become a rival of the track: a view that fits
        several places alike (one line) proposes none of them, so only a confident search,
        or one fitting far better than a guess, qualifies."""
        c = self.config
        return (g.confident is None or bool(g.confident) or not c.rival_needs_confidence
                or (doubtful and c.doubt_rival_margin is not None and g.score > tracked.score + c.doubt_rival_margin))


@dataclass(frozen=True)
class FallSearch:
    """The search where a lost track stood (a fall turns the robot where it stood)."""

    config: Recovery
    box_m: float

    def runs(self, have_track: bool, can_box: bool, unproven: bool) -> bool:
        """Whether a lost track gets it: not while the track was itself unproven
        (``guess_no_fall``), since then where the robot stood is a guess too."""
        c = self.config
        return c.fall_margin is not None and have_track and can_box and not (c.guess_no_fall and unproven)

    def inside(self, r: LocateResult, where: np.ndarray) -> bool:
        """Whether its answer stayed in the box it searched around ``where`` (its polish may
        slide out of it, onto a place that is no longer where the robot stood)."""
        x, y = (float(v) for v in where[:2])
        return abs(r.x - x) <= self.box_m and abs(r.y - y) <= self.box_m

    def wins(self, near: LocateResult, found: LocateResult, where: np.ndarray) -> bool:
        """Whether its answer replaces the global search's: inside its box, and fitting at
        most ``fall_margin`` worse."""
        return self.inside(near, where) and near.score >= found.score - self.config.fall_margin


@dataclass
class GapClock:
    """Spots a break in the odometry from the frames' timestamps (a fall, a pause)."""

    gap_s: float | None
    last: float | None = None
    dt: float | None = None  # seconds since the previous timestamped step (None: unknown)

    def gap(self, t: float | None) -> bool:
        """Whether ``t`` lies more than ``gap_s`` after (or at all before) the previous
        step's timestamp; remembers ``t`` (and the interval, in ``dt``)."""
        last, self.last = self.last, (t if t is not None else self.last)
        self.dt = None if t is None or last is None or t < last else t - last
        if self.gap_s is None or t is None or last is None:
            return False
        return t - last > self.gap_s or t < last


@dataclass
class CompassMonitor:
    """Counts the frames in a row whose compass disagrees with every hypothesis."""

    frames: int = 0

    def observe(self, compass: float | None, sigma: float | None, hyps: list[TrackHypothesis]) -> None:
        """This frame's reading against the hypotheses (3 σ)."""
        off = compass is not None and sigma is not None and bool(hyps) and not any(agrees(h, compass, sigma)
                                                                                   for h in hyps)
        self.frames = self.frames + 1 if off else 0

    def lost(self, limit: int) -> bool:
        """Whether the compass has disagreed for ``limit`` frames (0: never)."""
        return self.frames >= limit > 0


@dataclass
class AttitudeMemory:
    """The camera attitude a track carries from frame to frame, and the attitude sensor's bias."""

    search: LocalSearch
    sensor: AttitudeSensor
    expected: tuple[float, float] | None = None  # the next frame's (Δtilt, Δroll), degrees
    bias: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (tilt, roll) degrees added to readings

    def carried(self, attitude: tuple[float, float] | None) -> tuple[float, float] | None:
        """``carry_attitude`` × a fix's ``(Δtilt, Δroll)``: the next frame's expected attitude."""
        if attitude is None:
            return None
        k = float(self.search.carry_attitude)
        return k * attitude[0], k * attitude[1]

    def remember(self, res: LocateResult, mode: str) -> None:
        """Keep the fix's attitude for the next frame only from a confident tracked fix: the
        attitude polished at a wrong pose (a view that lost the track) would bend the next
        frames' top views."""
        ok = mode == "track" and bool(res.confident)
        self.expected = self.carried(fix_attitude(res)) if ok else None

    def corrected(self, reading: tuple[float, float, float]) -> tuple[float, float, float]:
        """A reading with the learnt bias added."""
        return reading[0] + float(self.bias[0]), reading[1] + float(self.bias[1]), reading[2]

    def learn(self, res: LocateResult, mode: str, used: tuple[float, float, float] | None) -> None:
        """Move the bias estimate towards a confident tracked fix's attitude less the reading
        it was polished from (``used``: ``(Δtilt, Δroll, σ)``, bias included), by
        ``attitude_bias_rate``. The fix sits between that reading and what the lines say,
        so the estimate converges on what the lines say."""
        fix = fix_attitude(res)
        if not (used and fix and self.sensor.attitude_bias_rate > 0 and mode == "track" and bool(res.confident)):
            return
        step = self.sensor.attitude_bias_rate * (np.array(fix) - np.array(used[:2]))
        self.bias = np.clip(self.bias + step, -_MAX_BIAS_DEG, _MAX_BIAS_DEG)


def held_rival(config: TrackerConfig, res: LocateResult, tracked: LocateResult | None,
               old: TrackHypothesis | None) -> TrackHypothesis | None:
    """The lost track ``old`` held as a rival of an unsure global answer ``res`` elsewhere
    (``hold_lost``), or None.

    A ball or a robot's foot that rolls into a view of far lines can drop the tracked score
    (``tracked``) below ``score_drop`` × its recent mean for a frame; an unsure global
    answer elsewhere would then replace a track that was right. Held as a rival, the old
    place is reported again only once it fits better over the next frames (its lead passes
    ``takeover_margin``); after a kidnap it fits worse and is dropped.
    """
    if not (config.recovery.hold_lost and tracked is not None and old is not None and res is not tracked):
        return None
    far = math.hypot(res.x - old.pose[0], res.y - old.pose[1]) > config.gate.jump_m
    if not (far and flagged_unsure(res) and tracked.score >= config.gate.lost_score):
        return None
    return TrackHypothesis(old.pose.copy(), float(tracked.score), ema=float(tracked.score), rival=True,
                           attitude=old.attitude, cov=None if old.cov is None else old.cov.copy())
