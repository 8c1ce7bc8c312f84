"""Frame-to-frame tracking: predict from odometry, polish the prediction, fall back to global.

A navigation stack calls :meth:`Tracker.step` once per frame. The tracker keeps one or
more pose hypotheses (the map's symmetric twins while nothing tells them apart, rivals a
periodic global search found), moves them by the odometry (:mod:`.kalman`), takes a cheap
look at the frame (the matcher's tracking look, the last fix's camera attitude) and
polishes each prediction under an odometry prior, and fuses each fix with its prediction
(a Kalman update). When the innovation gate says the track is lost (a kidnap, a fall:
:class:`~.policies.InnovationGate`), it runs the locator's global search instead. ::

    frame ─▶ predict (odometry) ─▶ polish per hypothesis ─▶ gate ──holds──▶ fuse ─▶ TrackResult
                                                              │ lost
                                                              └──▶ global search ─▶ TrackResult

Its options are a :class:`~.config.TrackerConfig` (groups of declared parameters; a
plugin's calibrated values first, then the caller's). The tracker holds state, so one
tracker serves one camera stream (one thread); the locator under it may be shared.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..contracts import MatcherProtocol
from ..errors import MapmatchError, NoFeaturesError
from ..geometry import wrap_deg
from ..grid import MapGrid
from ..params import checked_rng
from ..result import Hypothesis, LocateResult
from ..search import ParticleSwarm
from ..uncertainty import protection_radius, within_probability
from ..sensors import attitude_reading, compass_reading, timestamp_reading
from . import kalman
from .config import TrackerConfig
from .hypotheses import TrackHypothesis, contested, disambiguated, merged, public, ranked, twinned
from .policies import (AttitudeMemory, CompassMonitor, FallSearch, GapClock, InnovationGate, MotionLimits,
                       RecheckSchedule, RelocalisationDoubt, fit_verdict, fix_attitude, flagged_unsure, global_sure,
                       held_rival, innovation_d2)
from .result import TrackResult
from .start import start_region
from .symmetry import Symmetry, map_symmetries

__all__ = ["Tracker"]

# the most a poor score multiplies a fix's noise by (fix_noise_score): beyond it the fix
# hardly moves the track anyway
_NOISE_CAP = 100.0
# the odometry's scale estimate stays within this many σ of its prior (odometry_scale_sigma)
_SCALE_SIGMAS = 4.0


@dataclass(frozen=True)
class _Frame:
    """One step's image and, when the matcher can make one, its observation (extracted once
    for every search of the step)."""

    image: np.ndarray
    observed: Any = None
    tracked: bool = False  # the tracking look (cheaper extractor, the last fix's attitude)
    reading: tuple[float, float, float] | None = None  # an attitude sensor's, for every look

    def sensed(self) -> dict[str, Any]:
        """What a search of this frame is passed besides the image: the observation (which
        holds the reading), else the reading itself; nothing to a matcher without either."""
        if self.observed is not None:
            return {"observed": self.observed}
        return {} if self.reading is None else {"attitude_reading": self.reading}

    def run(self, matcher: Any, **kw: Any) -> LocateResult:
        return matcher.run(self.image, **kw, **self.sensed())[0]


class Tracker:
    """Track a camera frame to frame on a :class:`~mapmatch.locator.Locator`'s map.

    Parameters
    ----------
    locator : Locator
        Any plugin's locator (anything with a ``matcher``, see
        :class:`~mapmatch.contracts.MatcherProtocol`); what its matcher's ``capabilities``
        allow decides the local search (without ``search_box`` every step is global).
    config : TrackerConfig, optional, keyword-only
        All options (default: the locator's plugin's calibrated ones,
        :meth:`Locator.tracker_config`, or the core defaults).
    symmetries : sequence of Symmetry or None, keyword-only
        The map's self-rotations (twins); None detects them from the grid
        (:func:`~mapmatch.tracking.map_symmetries`).
    rng : seed or Generator, keyword-only
        Default randomness for steps that pass no ``rng``.
    start : str, sequence, StartRegion or None, keyword-only
        Where the track starts (:func:`~mapmatch.tracking.start.start_region`: ``"own_half"``,
        a box, a start pose): the first global search (and the first after :meth:`reset`)
        keeps only the hypotheses in it, so that the map's twins are told apart without a
        compass, as a team's game state tells them. None: no such knowledge.
    **options
        Any option of :class:`~mapmatch.tracking.TrackerConfig` by its flat name (e.g.
        ``lost_score=0.5``), over ``config``.

    Examples
    --------
    >>> tr = Tracker(Locator("soccer_field"), rng=0)                          # doctest: +SKIP
    >>> r = tr.step(img, heading_deg=40.0, odometry=(0.1, 0.0, 2.0))         # doctest: +SKIP
    >>> r.mode, r.x, r.y, r.heading_deg, r.evaluations                       # doctest: +SKIP
    """

    def __init__(self, locator: Any, *, config: TrackerConfig | None = None,
                 symmetries: Sequence[Symmetry] | None = None, rng: Any = None, start: Any = None,
                 **options: Any) -> None:
        if config is None:
            from ..locator import Locator  # the locator module imports this package's config

            config = locator.tracker_config() if isinstance(locator, Locator) else TrackerConfig()
        if not isinstance(config, TrackerConfig):
            raise MapmatchError(f"config must be a TrackerConfig, got {type(config).__name__}")
        self.config = config.with_values(**options) if options else config
        self.locator = locator
        self.matcher: MatcherProtocol = locator.matcher
        self.rng = checked_rng(rng)
        self._gen = np.random.default_rng(rng)
        c = self.config
        self._tracking = self.matcher.for_tracking(heading_gate_deg=c.search.heading_gate_deg,
                                                   prior_weight=c.search.prior_weight, wide=False)
        self._wide = self.matcher.for_tracking(heading_gate_deg=c.search.heading_gate_deg,
                                               prior_weight=c.search.prior_weight, wide=True)
        self._local = ParticleSwarm(particles=c.search.particles, iterations=c.search.iterations, boundary="reflect")
        caps = self.matcher.capabilities
        self._can_box, self._seeded, self._can_prior = caps.search_box, caps.seeds, caps.position_prior
        self._can_observe = caps.observe
        self._can_carry = caps.observe and caps.carry_attitude
        self._can_look = caps.observe and caps.tracking_look
        self._can_read = caps.attitude_reading
        # the tracker keeps its own rivals: a global search's second look only adds doubt
        self._one_look = {"second_look": False} if caps.second_look else {}
        self._can_polish = c.search.local_search == "polish" and caps.observe and caps.polish
        # the single frame's verdict costs a polish about 1 ms: asked for only where it is read
        self._can_alone = self._can_polish and caps.polish_alone
        self._unaided = False
        if symmetries is None:
            grid = getattr(self.matcher, "grid", None)
            symmetries = map_symmetries(grid) if isinstance(grid, MapGrid) else ()
        self.symmetries = tuple(symmetries)
        grid = getattr(self.matcher, "grid", None)
        ext = grid.extent if isinstance(grid, MapGrid) else None
        self._diagonal = math.inf if ext is None else float(math.hypot(ext[0, 1] - ext[0, 0], ext[1, 1] - ext[1, 0]))
        self._start = start_region(start, ext)
        self._fall = FallSearch(c.recovery, c.search.box_m)
        self._memory = AttitudeMemory(c.search, c.attitude)  # outlives reset(): the bias belongs to the sensor
        self._frame = 0
        self._clock = GapClock(c.gate.gap_s)
        self._limits = MotionLimits(c.motion)
        self._free = (0.0, 0.0)  # this frame's motion 1-σ without odometry: (m, deg)
        # the odometry's scale error and its variance (odometry_scale_sigma); like the attitude
        # sensor's bias it belongs to the sensor and outlives reset()
        sig = c.motion.odometry_scale_sigma
        self._odo_scale = (0.0, 0.0 if sig is None else float(sig) ** 2)
        self.reset()

    # ------------------------------------------------------------------ API
    def reset(self) -> None:
        """Forget the track: the next step searches globally."""
        c = self.config
        self._hyps: list[TrackHypothesis] = []
        self._misses = 0
        self._full: tuple[_Frame, _Frame] | None = None  # this frame's full look, once made
        self._cov: np.ndarray | None = None
        self._drift = np.zeros((3, 3))  # the odometry's process noise since the last fix
        self._held = 0  # frames in a row a confident track was held against unsure answers
        self._was_confident = False  # the last fix's (reported) confidence
        self._streak = 0  # tracked fixes in a row since the last global search
        self._gate = InnovationGate(c.gate)
        self._doubt = RelocalisationDoubt(c.recheck)
        self._schedule = RecheckSchedule(c.recheck)
        self._compass = CompassMonitor()
        self._memory.expected = None
        self._velocity: tuple[float, float, float] | None = None  # per second, robot frame (constant_velocity)
        self._last_fix: np.ndarray | None = None  # the previous frame's fix, when it gave one
        self._started = False  # the start region applies until a global search has started a track
        # a confident tracked frame anchors the track; a global search that moves it farther
        # than jump_m (or starts it) lifts the anchor: only an anchored track refuses a far
        # re-acquisition (reacquire_m, unsure_predicts), a guess gives way to any answer
        self._anchored = False
        self._at_start = False
        # the last lost frame's global answer and its prediction (confirm_far_m): (frame, answer, prediction)
        self._candidate: tuple[int, np.ndarray, np.ndarray] | None = None
        self._start_at_pose()

    def _start_at_pose(self) -> None:
        """With a start pose and ``start_sigma_m``: the one hypothesis there, anchored."""
        sigma = self.config.recovery.start_sigma_m
        pose = None if self._start is None else self._start.pose
        if sigma is None or pose is None:
            return
        sh = self.config.hypotheses.compass_sigma_deg
        sh = 30.0 if sh is None else float(sh)
        self._hyps = [TrackHypothesis(np.array(pose, float), float("nan"),
                                      cov=np.diag([sigma * sigma, sigma * sigma, sh * sh]))]
        self._started = self._anchored = True
        self._at_start = True  # the first frame is taken where the start says: no motion before it

    @property
    def steps(self) -> int:
        """Steps taken: frames whose odometry moved the hypotheses (a step that raised
        before that, on a bad reading, is not counted)."""
        return self._frame

    @property
    def hypotheses(self) -> tuple[Hypothesis, ...]:
        """Hypotheses alive now, best first."""
        return tuple(public(h) for h in self._hyps)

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
            non-finite) when there is none this frame. A global search without one takes
            the last tracked heading, or without a track searches every heading (the
            matcher's own search without a compass; the ``start`` region picks the twin).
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
            global search with neither compass nor track on a matcher that needs a compass;
            image errors of the matcher,
            and feature errors while there is no track (with a track and ``dead_reckon``,
            a frame without features returns the prediction). On an error the hypotheses
            keep their odometry prediction (dead reckoning) and the next box is larger.
        """
        t0 = time.perf_counter()
        c = self.config
        gen = np.random.default_rng(checked_rng(rng)) if rng is not None else self._gen
        compass = compass_reading(heading_deg)
        gap = self._clock.gap(timestamp_reading(timestamp))
        reading = attitude_reading(attitude_deg, c.attitude.attitude_sigma_deg if attitude_sigma_deg is None
                                   else attitude_sigma_deg)
        if reading is not None and not self._can_read:
            raise MapmatchError("this locator's matcher takes no attitude reading (attitude_deg)")
        if reading is not None:
            reading = self._memory.corrected(reading)
        frame, self._frame = self._frame, self._frame + 1
        dt = self._limits.interval(self._clock.dt)
        rejected = odometry is not None and bool(self._hyps) and not self._limits.plausible(odometry, dt)
        if rejected:
            odometry = None  # no camera moves like that: predict as without odometry
        starting, self._at_start = self._at_start, False
        if odometry is None and starting:
            odometry = (0.0, 0.0, 0.0)  # the start pose is the first frame's
        self._free = self._limits.free(dt) if odometry is None else (0.0, 0.0)
        unaided = self._unaided = odometry is None
        guess = None
        if odometry is None and c.motion.constant_velocity and self._velocity is not None and not gap:
            guess = tuple(v * dt for v in self._velocity)  # the last fixes' motion, still uncertain
        predicted = self._predict(odometry if guess is None else guess, guessed=guess is not None)
        self._misses += 1  # cleared below once this frame gives a fix
        sig = c.hypotheses.compass_sigma_deg if heading_sigma_deg is None else heading_sigma_deg
        self._compass.observe(compass, sig, self._hyps)
        # (a start pose's heading is already this frame's reading)
        if c.motion.fuse and c.motion.fuse_compass and compass is not None and sig is not None and not gap \
                and not starting:
            for h in self._hyps:
                self._fuse_heading(h, compass, float(sig) ** 2)
        if gap and compass is not None and self._hyps:
            self._turn_to(compass)
        try:
            # the frame's features, once for every search of this step
            self._full = None
            view = self._observe(image, reading, full=gap)
            res, mode, reason, evals = self._search(view, compass, gen, gap=gap)
        except NoFeaturesError:
            if not (c.recovery.dead_reckon and self._hyps):
                raise
            self._last_fix = None
            return self._dead_reckoned(predicted, frame, timestamp, t0, rejected)
        except _NotFound as nf:  # the view does not match the map (another camera's frame, a blur)
            self._last_fix = None
            if self._hyps and c.recovery.dead_reckon:
                if nf.reason == "unsure":
                    # the track was lost and nothing sure replaced it: its prediction is a guess
                    # now, rechecked each frame until a confident search lands near it or replaces it
                    self._doubt.doubtful = True
                    self._doubt.unconfirmed = max(self._doubt.unconfirmed, c.recheck.confirm_frames)
                return self._dead_reckoned(predicted, frame, timestamp, t0, rejected, reason=nf.reason)
            r = nf.result
            return TrackResult(**{**r.__dict__, "timings_ms": {**r.timings_ms, "step": 1000.0 * (time.perf_counter() - t0)},
                                  "confident": False, "hypotheses": ()}, mode="global", reason="not-found",
                               timestamp=timestamp, frame=frame, odometry_rejected=rejected)
        self._misses = 0
        self._held = 0
        self._drift = np.zeros((3, 3))
        self._memory.remember(res, mode)
        self._memory.learn(res, mode, None if view.observed is None else getattr(view.observed, "reading", None))
        hs = c.hypotheses
        self._hyps = disambiguated(self._hyps, compass, hs.compass_sigma_deg if heading_sigma_deg is None
                                   else heading_sigma_deg, view_margin=hs.view_margin)
        best = self._hyps[0]
        cov = self._reported_covariance(res, mode, best)
        if cov is not None:
            self._cov = cov
        self._doubt.confirm(mode, predicted, best, res, c.gate.jump_m)
        pred = public(predicted[0]) if predicted and mode == "track" else None
        timings = {**res.timings_ms, "step": 1000.0 * (time.perf_counter() - t0)}
        confident = False if (contested(self._hyps, c.hypotheses.rival_margin) or self._doubt.unproven()) \
            else res.confident
        confidence = res.confidence
        reported = confident
        if c.motion.confident_within_m is not None and confidence is not None:
            # a view that fixes the pose only across a line says nothing of where along it
            r_m, share = c.motion.confident_within_m, c.motion.confident_within_share
            inside = within_probability(cov, r_m)
            confident = bool(confident) and inside >= share
            reported = confident
            confidence = float(confidence) * inside
        alone_cov = None
        if c.motion.unaided_alone and unaided and mode == "track" and "confident_alone" in res.extra:
            # nothing but this frame says where the camera is: what is reported is as sure as
            # the frame would be alone (the track itself keeps the matcher's trust)
            alone, inside = float(res.extra["confidence_alone"]), 1.0
            alone_cov = res.extra.get("covariance_alone")
            if c.motion.confident_within_m is not None and alone_cov is not None:
                inside = within_probability(alone_cov, c.motion.confident_within_m)
            reported = bool(reported) and bool(res.extra["confident_alone"]) and \
                inside >= c.motion.confident_within_share
            if confidence is not None:
                confidence = min(float(confidence), alone * inside)
        self._moved(mode, best.pose, dt, gap=gap, confident=bool(confident))
        if mode == "track" and confident:
            self._anchored = True
        elif (mode == "global" and c.recovery.global_anchors and reason == "start"
              and global_sure(res, c.recheck)):
            self._anchored = True  # a sure first answer: what the odometry carries from it is a place
        self._was_confident = bool(confident)
        self._streak = self._streak + 1 if mode == "track" else 0
        confident = reported
        if confident and (self._doubt.unverified or (mode == "global" and global_sure(res, c.recheck) is False)):
            # the track's own state keeps the matcher's trust (above); what is reported does
            # not claim a place that nothing sure has confirmed (sure_extent_m)
            confident = False
        focal = _focal_share(res)
        radius = protection_radius(cov, confident=bool(confident), k=c.motion.protection_k, unbounded_m=self._diagonal,
                                   systematic=focal)
        if confident and alone_cov is not None and c.motion.unaided_protection_k is not None:
            # a frame that only its own view places is bounded as that view is
            radius = max(radius, protection_radius(alone_cov, confident=True, k=c.motion.unaided_protection_k,
                                                   unbounded_m=self._diagonal, systematic=focal))
        base = {**res.__dict__, "hypotheses": self.hypotheses, "x": float(best.pose[0]), "y": float(best.pose[1]),
                "heading_deg": float(best.pose[2]), "score": float(best.score), "covariance": cov,
                "evaluations": int(evals), "timings_ms": timings, "confident": confident,
                "confidence": confidence, "protection_radius_m": radius}
        if c.motion.odometry_scale_sigma is not None:
            # the odometry's estimated scale error and its 1-σ (fractions), for the log
            base["extra"] = {**res.extra, "odometry_scale_error": self._odo_scale[0],
                             "odometry_scale_sigma": math.sqrt(max(self._odo_scale[1], 0.0))}
        return TrackResult(**base, mode=mode, reason=reason, predicted=pred, timestamp=timestamp, frame=frame,
                           odometry_rejected=rejected)

    # --------------------------------------------------------------- stages
    def _predict(self, odometry: Sequence[float] | None, *, guessed: bool = False) -> list[TrackHypothesis]:
        """Move every hypothesis by the odometry (dead reckoning survives a failed frame);
        return the predictions as they were before this frame's search. Without odometry
        (or with a ``guessed`` one, the constant-velocity model's) the process noise covers
        the fastest motion of a frame."""
        m = self.config.motion
        Q = None
        if m.fuse:
            t, r = self._free
            Q = kalman.motion_noise(odometry, m.odometry_sigma) if odometry is not None and not guessed \
                else np.diag([t * t, t * t, r * r])
        predicted = []
        scaled = m.fuse and m.odometry_scale_sigma is not None and odometry is not None and not guessed
        for h in self._hyps:
            if scaled:
                self._predict_scaled(h, odometry, Q)
            else:
                h.pose, h.cov = kalman.predict(h.pose, h.cov, odometry, Q, heading_jacobian=m.heading_jacobian)
            predicted.append(TrackHypothesis(h.pose.copy(), h.score))
        if self._hyps:
            # what a frame without a fix reports has moved by this much more than the last fix's
            t, r = self._free
            step = Q if Q is not None else (kalman.motion_noise(odometry, m.odometry_sigma) if odometry is not None
                                            else np.diag([t * t, t * t, r * r]))
            self._drift = self._drift + step
        return predicted

    def _predict_scaled(self, h: TrackHypothesis, odometry: Sequence[float], Q: np.ndarray | None) -> None:
        """Move ``h`` by the odometry corrected with its scale estimate (``odometry_scale_sigma``),
        its covariance grown by the estimate's uncertainty (:func:`~.kalman.predict_scaled`)."""
        if h.scale_cov is None:  # a new hypothesis: the tracker's estimate, not yet correlated with it
            h.scale, h.scale_cov = self._odo_scale[0], np.array([0.0, 0.0, 0.0, self._odo_scale[1]])
        h.pose, P4 = kalman.predict_scaled(h.pose, h.scale, h.joint_cov(), odometry, Q,
                                           heading_jacobian=self.config.motion.heading_jacobian)
        if P4 is not None:
            h.set_joint_cov(P4)

    def _fuse_heading(self, h: TrackHypothesis, compass: float, var: float) -> None:
        """The compass reading fused into ``h``'s heading (``fuse_compass``), and through its
        covariance into its position and odometry scale estimate."""
        if h.cov is None:
            return
        if h.scale_cov is None:
            x, P = kalman.update_heading(h.pose, h.cov, compass, var)
            h.pose, h.cov = x, P
            return
        x, P4 = kalman.update_heading(np.append(h.pose, h.scale), h.joint_cov(), compass, var)
        h.pose, h.scale = x[:3], float(x[3])
        h.set_joint_cov(P4)

    def _fuse(self, h: TrackHypothesis, z: np.ndarray, R: np.ndarray | None) -> None:
        """The Kalman update of ``h`` by a fix ``z`` (noise ``R``); with ``odometry_scale_sigma``
        the scale estimate too, which the tracker keeps from the reported hypothesis."""
        m = self.config.motion
        if m.odometry_scale_sigma is None or h.cov is None or h.scale_cov is None:
            h.pose, h.cov = kalman.update(h.pose, h.cov, z, R)
            h.scale_cov = None  # its correlation with the pose is lost: the tracker's estimate next
            return
        h.pose, b, P4 = kalman.update_scaled(h.pose, h.scale, h.joint_cov(), z, R)
        # a scale error beyond a few σ of its prior is a bad stretch of fixes, not the sensor
        lim = _SCALE_SIGMAS * float(m.odometry_scale_sigma)
        h.scale = float(np.clip(b, -lim, lim))
        if P4 is None or not np.isfinite(P4[3, 3]):
            h.cov, h.scale_cov = (None if P4 is None else P4[:3, :3].copy()), None
            return
        h.set_joint_cov(P4)

    def _moved(self, mode: str, pose: np.ndarray, dt: float, *, gap: bool, confident: bool) -> None:
        """Keep the velocity of the constant-velocity model: the motion between this frame's
        confident tracked fix and the previous frame's fix, per second (none after a
        relocalisation, a gap, a fix that is not confident, or a motion no camera makes: a
        view that fixes the pose only across a line would carry its drift along the line
        on, frame after frame)."""
        if mode == "track" and confident and self._last_fix is not None and not gap and dt > 0:
            rel = kalman.relative_motion(self._last_fix, pose)
            self._velocity = tuple(v / dt for v in rel) if self._limits.plausible(rel, dt) else None
        else:
            self._velocity = None
        self._last_fix = np.asarray(pose, float).copy()

    def _reported_covariance(self, res: LocateResult, mode: str, best: TrackHypothesis) -> np.ndarray | None:
        """The result's covariance as reported: a tracked fix's (or with ``report_posterior``
        the track's posterior after it, ``best.cov``) scaled by ``covariance_scale``, plus
        the fix's focal share as it is (:func:`_focal_share`: fusing does not shrink it)."""
        if res.covariance is None:
            return None
        if mode != "track":
            return np.asarray(res.covariance, float)
        m = self.config.motion
        if m.report_posterior and m.fuse and best.cov is not None and np.isfinite(best.cov).all():
            cov = np.asarray(best.cov, float)
        else:
            cov = _without_focal(res)
        scale = m.covariance_scale
        if scale is None:
            scale = m.covariance_scale_fused if m.fuse else m.covariance_scale_raw
        focal = _focal_share(res)
        return float(scale) * cov if focal is None else float(scale) * cov + focal

    def _dead_reckoned(self, predicted: list[TrackHypothesis], frame: int, timestamp: float | None,
                       t0: float, rejected: bool = False, reason: str = "no-features") -> TrackResult:
        """A frame without features (or whose view does not match the map): the odometry's
        prediction, flagged not confident. Its covariance is the last fix's, grown by the
        odometry's process noise since (``odometry_sigma``; without odometry the fastest motion
        of a frame) and by ``predict_sigma`` per frame."""
        best = self._hyps[0]
        cov = None
        if self._cov is not None:
            growth = np.square(np.asarray(self.config.motion.predict_sigma, float))
            cov = self._cov + self._drift + self._misses * np.diag(growth)
        return TrackResult(x=float(best.pose[0]), y=float(best.pose[1]), heading_deg=float(wrap_deg(best.pose[2])),
                           score=float("nan"), evaluations=0, heading_source="odometry", n_points=0,
                           timings_ms={"step": 1000.0 * (time.perf_counter() - t0)}, confidence=0.0,
                           confident=False, covariance=cov, mode="predict", reason=reason,
                           protection_radius_m=self._diagonal,
                           hypotheses=self.hypotheses, predicted=public(predicted[0]), timestamp=timestamp,
                           frame=frame, odometry_rejected=rejected)

    def _observe(self, image: np.ndarray, reading: tuple[float, float, float] | None, *,
                 full: bool = False) -> _Frame:
        """The frame's features, once for every search of this step (with the last fix's
        attitude while tracking, when ``carry_attitude``; with the sensor's ``reading``, when
        there is one). ``full``: the global search's look even while tracking (after a gap,
        the step searches globally anyway)."""
        if not self._can_observe:
            return _Frame(image, reading=reading)
        kw: dict[str, Any] = {}
        tracking = bool(self._hyps) and not full
        if tracking and self._can_look:
            kw["tracking"] = True  # the matcher's cheaper look, if it has one
        expected = self._memory.expected
        if tracking and self.config.search.carry_attitude > 0 and self._can_carry and expected is not None:
            kw["attitude"] = expected
        tracked = bool(kw)
        if reading is not None:
            kw["attitude_reading"] = reading
        return _Frame(image, self.matcher.observe(image, **kw), tracked=tracked, reading=reading)

    def _full_look(self, view: _Frame) -> _Frame:
        """The frame as a global search needs it: full size and levelled (far lines count),
        or rectified with the sensor's reading; made once per frame."""
        if not view.tracked:
            return view
        if self._full is not None and self._full[0] is view:
            return self._full[1]
        kw = {} if view.reading is None else {"attitude_reading": view.reading}
        full = _Frame(view.image, self.matcher.observe(view.image, **kw), reading=view.reading)
        self._full = (view, full)
        return full

    def _turn_to(self, compass: float) -> None:
        """After a gap: the reported position with the compass heading, and its twins."""
        old = self._hyps[0]
        pose = old.pose.copy()
        pose[2] = compass
        self._hyps = twinned(pose, old.score, old.attitude, self.symmetries)
        for h in self._hyps:
            h.ema = old.ema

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
        if reason == "innovation":  # the fix is set aside: the prediction stands
            raise _NotFound(res, reason=reason)
        if not reason and self._compass.lost(self.config.gate.compass_lost_frames):
            reason = "compass"
        if reason:
            g, more = self._global(self._full_look(view), compass, gen, res, jumped=reason == "jump")
            return g, "global", reason, evals + more
        if self._schedule.due(compass, self._doubt.unconfirmed):
            return self._recheck(view, compass, gen, res, evals)
        return res, "track", "", evals

    def _recheck(self, view: _Frame, compass: float, gen: np.random.Generator, tracked: LocateResult,
                 evals: int) -> tuple[LocateResult, str, str, int]:
        """A periodic global search: a track that locked onto a wrong place (a kidnap that the
        local score did not notice) gives way to a clearly better fit elsewhere, though not
        one that an anchored track would refuse as a lost track's answer (beyond
        ``reacquire_m``: no aircraft with odometry moves there)."""
        c = self.config
        self._schedule.since_global = 0
        g = self._locate(self._full_look(view), compass, gen)
        if not g.found:  # the recheck found nothing: the track stands
            return tracked, "track", "", evals + g.evaluations
        far = all(math.hypot(g.x - h.pose[0], g.y - h.pose[1]) > c.gate.jump_m for h in self._hyps)
        to_reported = math.hypot(g.x - self._hyps[0].pose[0], g.y - self._hyps[0].pose[1])
        near_reported = to_reported <= c.gate.jump_m
        doubt = self._doubt
        if (c.recheck.doubt_yields and doubt.doubtful and bool(g.confident)
                and g.score > tracked.score + c.recheck.switch_margin and to_reported > 0.15
                and not (c.recovery.dead_reckon and self._refused(g))):
            # the track is an unsure relocalisation's guess: a confident, better answer replaces it,
            # or is fused with it where the prediction's covariance holds it (fuse_within_sigmas)
            if self._agrees(g):
                self._take_fix(self._hyps[0], g)
                doubt.doubtful = False
                return g, "global", "recheck", evals + g.evaluations
            res, _ = self._global(view, compass, gen, None, found=g)
            return res, "global", "recheck", evals + g.evaluations
        if doubt.doubtful and bool(g.confident) and near_reported:
            doubt.doubtful = False
        if doubt.unverified and global_sure(g, c.recheck) and near_reported:
            doubt.unverified = False  # a sure view of the place confirms the track
        if far and self._schedule.sure(g, tracked, doubt.doubtful) and g.score > tracked.score + c.recheck.switch_margin:
            # a rival: it has to keep fitting better over the next frames to be reported
            rival = TrackHypothesis(np.array([g.x, g.y, g.heading_deg]), g.score, rival=True, attitude=fix_attitude(g))
            # it starts just below the current track and overtakes only by fitting better later
            rival.ema = min(float(g.score), self._hyps[0].ema - 1e-6)
            # the reported track stays first (it is overtaken in _track, by its margin)
            rest = sorted(self._hyps[1:] + [rival], key=lambda h: -h.ema)
            self._hyps = ([self._hyps[0]] + rest)[: c.hypotheses.max_hypotheses]
        return tracked, "track", "", evals + g.evaluations

    def _track(self, view: _Frame, gen: np.random.Generator) -> tuple[LocateResult | None, str, int]:
        """Search a small box around every hypothesis; the reason to go global, if any."""
        c = self.config
        box = c.search.box_m
        half = max(box + min(c.search.max_miss_growth_m, box * (self._misses - 1)), 3.0 * self._free[0])
        out: list[tuple[LocateResult, TrackHypothesis]] = []
        evals = 0
        for i, h in enumerate(self._hyps):
            try:
                r, n = self._local_fix(view, h, half, gen)
            except NoFeaturesError:
                raise
            except MapmatchError:  # its prediction left the map (an odometry outlier, a long drift)
                if i == 0:
                    return None, "off-map", evals
                continue
            evals += n
            out.append((r, h))
        hs = c.hypotheses
        order = ranked(out, takeover_margin=hs.takeover_margin, rival_drift=hs.rival_drift, rival_drop=hs.rival_drop)
        best_r, best_h = order[0]
        reason = self._gate.reason(best_r, best_h, half, self._doubt.doubtful)
        if not reason and c.motion.fuse and c.recovery.dead_reckon and \
                self._gate.outlier(best_r, best_h, self._fix_noise(best_r, self._noise_scale(best_r))):
            return best_r, "innovation", evals
        if not reason:
            for r, h in out:
                self._take_fix(h, r)
            if best_h.scale_cov is not None:
                self._odo_scale = (best_h.scale, float(best_h.scale_cov[3]))
            kept = [h for _, h in order if not (h.rival and h.lead < -hs.rival_drop)]
            self._hyps = merged(kept)[: hs.max_hypotheses]
            self._gate.remember(best_r.score)
        return best_r, reason, evals

    def _take_fix(self, h: TrackHypothesis, r: LocateResult) -> None:
        """Hypothesis ``h`` after its fix ``r``: fused with it (``fuse``; the noise its covariance
        times :meth:`_noise_scale`) or moved to it, its score's average and its attitude updated."""
        if self.config.motion.fuse:
            z = np.array([r.x, r.y, r.heading_deg], float)
            scale = self._noise_scale(r)
            R = self._fix_noise(r, scale)
            self._fuse(h, z, R)
        else:
            h.pose = np.array([r.x, r.y, r.heading_deg])
        h.update(r.score, self.config.hypotheses.alpha)
        h.attitude = fix_attitude(r)

    @staticmethod
    def _fix_noise(r: LocateResult, scale: float) -> np.ndarray | None:
        """The noise ``R`` (3, 3) a fix ``r`` is fused with (and gated by): its covariance times
        ``scale`` (:meth:`_noise_scale`); None without a covariance."""
        return None if r.covariance is None else scale * _fusable(r)

    def _noise_scale(self, r: LocateResult) -> float:
        """The factor on a tracked fix's covariance that the Kalman update takes as its noise:
        ``fix_noise_scale``, times ``(fix_noise_score / score)²`` (at most 100) below that score."""
        m = self.config.motion
        ref = m.fix_noise_score
        if ref is None or not (r.score < ref):
            return m.fix_noise_scale
        s = float(r.score)
        return m.fix_noise_scale * (_NOISE_CAP if s <= 0 else min((ref / s) ** 2, _NOISE_CAP))

    def _local_fix(self, view: _Frame, h: TrackHypothesis, half: float,
                   gen: np.random.Generator) -> tuple[LocateResult, int]:
        """One hypothesis's fix near its prediction, under the odometry prior, and the
        evaluations it took (every polish counts when it was polished again: with the wide
        loss, then from other attitudes, ``attitude_retry_deg``)."""
        s = self.config.search
        x, y, hd = h.pose
        kw: dict[str, Any] = {}
        if s.prior_sigma_m and self._can_prior:
            free_m, free_deg = self._free
            prior = (float(x), float(y), math.hypot(s.prior_sigma_m + 0.5 * (half - s.box_m), free_m))
            if s.prior_sigma_deg:
                prior += (float(hd), math.hypot(float(s.prior_sigma_deg), free_deg))
            kw["position_prior"] = prior
        if not self._can_polish:
            r = view.run(self._tracking, heading_deg=float(hd), rng=_child(gen), box=_box(x, y, half),
                         **self._seeds(x, y), **kw)
            return r, r.evaluations
        if self._can_alone:
            kw["alone"] = self._unaided and self.config.motion.unaided_alone
        start, expect = (float(x), float(y), float(hd)), self._memory.carried(h.attitude)
        best, n = self._polished(view, start, expect, kw)
        if s.full_look_below is not None and view.tracked and best.score < s.full_look_below:
            # levelled afresh: a carried attitude a degree off can hold a far view's polish
            # where it pays for the tilt with a shift
            full = self._full_look(view)
            f, m = self._polished(full, start, None, kw)
            best, n = (f if f.score > best.score else best), n + m
        return best, n

    def _polished(self, view: _Frame, start: tuple[float, float, float], expect: tuple[float, float] | None,
                  kw: dict[str, Any]) -> tuple[LocateResult, int]:
        """The polish of ``start`` on ``view``'s look, and the evaluations it took; a poor fit
        is polished again (``repolish_below``, ``attitude_retry_deg``)."""
        s = self.config.search
        r = self._tracking.polish(view.image, pose=start, attitude=expect, observed=view.observed, **kw)
        if s.repolish_below is None or r.score >= s.repolish_below:
            return r, r.evaluations
        # a poor fit: the attitude may have run off; the wide loss pulls it back
        w = self._wide.polish(view.image, pose=start, attitude=expect, observed=view.observed, **kw)
        best, n = (w if w.score > r.score else r), r.evaluations + w.evaluations
        step = s.attitude_retry_deg
        if step and view.reading is None and best.score < self._gate.floor(self._doubt.doubtful):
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

    def _global(self, view: _Frame, compass: float | None, gen: np.random.Generator,
                tracked: LocateResult | None, *, found: LocateResult | None = None,
                look_near: bool = False, jumped: bool = False) -> tuple[LocateResult, int]:
        """The locator's full search (or its answer ``found``, already run on this frame); its
        pose and its twins replace the hypotheses. The search where the track stood runs
        when the track was lost (``tracked``) or ``look_near``."""
        # without compass or track: the matcher searches every heading (its twins, then the start region)
        prior = compass if compass is not None else (float(self._hyps[0].pose[2]) if self._hyps else None)
        res = self._locate(view, prior, gen) if found is None else found
        if not res.found:
            if tracked is not None and found is None and self.config.recovery.confirm_rejected:
                self._candidate = self._remembered(res.extra.get("rejected_pose"))
            raise _NotFound(res)
        located = res  # the global search's own answer: its verdict, not the near look's, vouches
        evals = 0 if found is not None else res.evaluations
        if (found is None and (tracked is not None or look_near)
                and self._fall.runs(bool(self._hyps), self._can_box, self._doubt.unproven())):
            try:
                near = self._near_look(view, prior, gen)
            except MapmatchError:
                near = None  # the lost track had drifted off the map: nothing to look at there
            if near is not None:
                evals += near.evaluations
                if self._fall.wins(near, res, self._hyps[0].pose):
                    res = near  # a fall turns the robot where it stood: a fit as good there wins
        if tracked is not None and tracked.score > res.score:
            res = tracked  # the global search did no better: keep the local answer
        c = self.config.recovery
        cap = c.refuse_frames
        # the track's own lost fix that beat an unsure global search is no surer than that search
        # (unsure_fix_predicts): it is refused as the search's answer would be
        own = res is tracked and c.unsure_fix_predicts and flagged_unsure(located)
        refusable = (c.dead_reckon and tracked is not None and (res is not tracked or own)
                     and self._refused(res, unsure=own) and (cap is None or self._held < cap))
        if ((c.jump_fuses and jumped and res is tracked and self._anchored and self.config.motion.fuse
                and res.covariance is not None and self._hyps[0].cov is not None)
                or (tracked is not None and not refusable and self._agrees(res))):
            # an anchored track's fix out of its box that no global answer beats, or an answer
            # the prediction's covariance holds: a fix like the others, fused with the
            # prediction, not a new start where it landed (an answer the track refuses is not
            # fused either: a prediction grown over frames would let a far guess in)
            self._take_fix(self._hyps[0], res)
            self._schedule.since_global = 0
            return res, evals
        # a far answer the previous frame's agrees with is where the robot went (a kidnap): taken
        confirmed = tracked is not None and found is None and self._confirmed(located) and res is located
        if refusable and not confirmed:
            # no better than a guess far from where the track was predicted, or beyond any
            # reach of the prediction: the odometry's prediction stands (its covariance grows),
            # and the next box is wider; with refuse_frames these frames count as held too, so
            # that refusing and holding together keep the prediction no longer than either allows
            if cap is not None:
                self._held += 1
            raise _NotFound(res, reason="unsure")
        n = c.hold_confident_frames
        # the local polish's confidence is no integrity test, nor is the near look's (a small
        # swarm in the lost track's box, as local as the polish): the global search's verdict counts
        unsure = flagged_unsure(res) or (c.hold_unsure_search and res is tracked and flagged_unsure(located))
        if (c.dead_reckon and n and tracked is not None and not confirmed and (self._was_confident or self._streak >= n)
                and self._held < n and unsure):
            self._held += 1  # a confident track does not give way to a guess elsewhere at once
            raise _NotFound(res, reason="held")
        if not self._hyps or math.hypot(res.x - self._hyps[0].pose[0],
                                        res.y - self._hyps[0].pose[1]) > self.config.gate.jump_m:
            self._anchored = False  # a (re)start elsewhere: anchored again by a confident tracked frame
        held = held_rival(self.config, res, tracked, self._hyps[0] if self._hyps else None)
        pose = np.array([res.x, res.y, res.heading_deg])
        self._hyps = twinned(pose, res.score, fix_attitude(res), self.symmetries)
        if self._start is not None and not self._started:
            self._hyps = self._start.chosen(self._hyps)  # the game state tells the twins apart
        elif compass is None and prior is not None:
            # no compass: the search ran at the track's own heading, which the odometry carried;
            # a twin turned half round from it is what the track already ruled out
            self._hyps = [h for h in self._hyps if abs(float(wrap_deg(h.pose[2] - prior))) <= 90.0] or self._hyps
        self._started = True
        m = self.config.motion
        scale = m.fix_noise_scale if m.start_noise_scaled else 1.0
        for h in self._hyps:
            h.update(res.score, 1.0)
            if res.covariance is not None:
                h.cov = scale * _fusable(res)
        if held is not None:
            self._hyps = (self._hyps + [held])[: self.config.hypotheses.max_hypotheses]
        self._gate.restart(res.score)
        self._schedule.since_global = 0
        return res, evals

    def _agrees(self, res: LocateResult) -> bool:
        """Whether a lost track's answer ``res`` lies within ``fuse_within_sigmas`` of the
        anchored track's prediction: the Mahalanobis distance of its position under the
        prediction's covariance plus the noise it would be fused with (:meth:`_fix_noise`)."""
        k = self.config.recovery.fuse_within_sigmas
        h = self._hyps[0] if self._hyps else None
        if k is None or not (self._anchored and self.config.motion.fuse) or h is None or h.cov is None:
            return False
        R = self._fix_noise(res, self._noise_scale(res))
        d2 = None if R is None else innovation_d2(res, h, R)
        return d2 is not None and d2 <= k * k

    def _refused(self, res: LocateResult, *, unsure: bool = False) -> bool:
        """Whether a lost track's global answer ``res`` may not replace its prediction: while the
        track is anchored (a confident tracked frame since it last started or moved far), an
        unsure one (flagged not confident, or ``unsure``) farther than ``jump_m`` from it
        (``unsure_predicts``), or any farther than ``reacquire_m`` plus the box's growth since
        the last fix."""
        c = self.config
        if not self._anchored:
            return False
        d = math.hypot(res.x - self._hyps[0].pose[0], res.y - self._hyps[0].pose[1])
        unsure = unsure or flagged_unsure(res)
        if c.recovery.unsure_predicts and d > c.gate.jump_m and unsure:
            return True
        reach = c.recovery.reacquire_m
        if reach is None:
            return False
        grown = min(c.search.max_miss_growth_m, c.search.box_m * max(self._misses - 1, 0))
        return d > reach + grown

    def _confirmed(self, res: LocateResult) -> bool:
        """Whether a lost track's global answer ``res``, farther than ``confirm_far_m`` from the
        prediction, agrees with the previous frame's (within ``confirm_agree_m`` and
        ``confirm_agree_deg``): that answer moved by what moved the prediction between the two
        frames (the odometry, or the motion model without it); remembers ``res`` for the next
        frame."""
        c = self.config.recovery
        if c.confirm_far_m is None or not self._hyps:
            return False
        here = {"x": res.x, "y": res.y, "heading_deg": res.heading_deg}
        prev, self._candidate = self._candidate, self._remembered(here)
        if self._candidate is None or prev is None or prev[0] != self._frame - 1:
            return False
        _, answer, predicted = self._candidate
        if math.hypot(answer[0] - predicted[0], answer[1] - predicted[1]) <= c.confirm_far_m:
            return False
        # a rigid kidnap: both poses moved by the same robot-frame motion, so the previous
        # answer carried by the prediction's own step is where this answer should lie
        expected = kalman.predict_pose(prev[1], kalman.relative_motion(prev[2], predicted))
        d = answer - expected
        return math.hypot(d[0], d[1]) <= c.confirm_agree_m and abs(float(wrap_deg(d[2]))) <= c.confirm_agree_deg

    def _remembered(self, pose: dict[str, Any] | None) -> tuple[int, np.ndarray, np.ndarray] | None:
        """This frame's number, ``pose`` (``x``, ``y``, ``heading_deg``) and the first
        hypothesis's prediction, as :meth:`_confirmed` compares them on the next frame; None
        without a finite pose or a hypothesis."""
        if pose is None or not self._hyps:
            return None
        p = np.array([pose["x"], pose["y"], pose["heading_deg"]], float)
        if not np.all(np.isfinite(p)):
            return None
        return self._frame, p, self._hyps[0].pose.copy()

    def _near_look(self, view: _Frame, heading: float, gen: np.random.Generator) -> LocateResult:
        """A small swarm in ``box_m`` around the lost track's position, heading from the compass
        (or the line heading near it): where a fall leaves the robot."""
        x, y = (float(v) for v in self._hyps[0].pose[:2])
        return view.run(self._tracking, heading_deg=float(heading), rng=_child(gen),
                        box=_box(x, y, self.config.search.box_m), **self._seeds(x, y))

    def _seeds(self, x: float, y: float) -> dict[str, Any]:
        """The local swarm started at ``(x, y)``, for a matcher that runs a given optimiser."""
        return {"optimiser": self._local, "seeds": np.array([[x, y]])} if self._seeded else {}

    def _locate(self, view: _Frame, heading: float | None, gen: np.random.Generator) -> LocateResult:
        """The matcher's global search (on this step's observation when there is one), with
        the confidence of its fit (:func:`~.policies.fit_verdict`)."""
        if view.observed is None:
            return fit_verdict(self.matcher.locate(view.image, heading_deg=heading, rng=_child(gen), **view.sensed()))
        return fit_verdict(view.run(self.matcher, heading_deg=heading, rng=_child(gen), **self._one_look))


def _fusable(r: LocateResult) -> np.ndarray:
    """``r``'s covariance as the tracker's noise scales were fitted on: the curvature's, the
    global answer's held scale (``extra["held_factor"]``) divided out, without the share of
    a focal length known to its σ (:func:`_focal_share`: the same error in every frame, which
    fusing frames does not average away)."""
    return _without_focal(r) / float(r.extra.get("held_factor", 1.0))


def _without_focal(r: LocateResult) -> np.ndarray:
    """``r``'s covariance (3, 3) less its focal share (:func:`_focal_share`)."""
    cov, focal = np.asarray(r.covariance, float), _focal_share(r)
    return cov if focal is None else cov - focal


def _focal_share(r: LocateResult) -> np.ndarray | None:
    """The share (3, 3) of ``r``'s covariance that camera.json's ``focal_sigma_px`` adds
    (``extra["focal_covariance"]``); None without one."""
    focal = r.extra.get("focal_covariance")
    return None if focal is None else np.asarray(focal, float)


class _NotFound(Exception):
    """A global search whose answer is not found (``LocateResult.found`` False)."""

    def __init__(self, result: LocateResult, *, reason: str = "not-found") -> None:
        super().__init__(reason)
        self.result = result
        self.reason = reason  # the dead-reckoned frame's: "not-found", "unsure" (a guess far off)
        # or "held" (a confident track held on odometry)


def _box(x: float, y: float, half: float) -> np.ndarray:
    """The search box ``[[x − half, x + half], [y − half, y + half]]``, metres."""
    return np.array([[x - half, x + half], [y - half, y + half]])


def _child(gen: np.random.Generator) -> int:
    """A seed for one matcher call, so that each call's stream is independent of the others'."""
    return int(gen.integers(2**63 - 1))
