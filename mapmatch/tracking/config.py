"""The tracker's configuration: a few groups of declared parameters.

Every parameter carries its type, unit, range and meaning (:func:`mapmatch.params.param`);
one validator checks them all. A parameter's name is unique across the groups, so a flat
``Tracker(locator, lost_score=0.5)`` or ``-T lost_score=0.5`` reaches its group.

Groups, in the order a frame meets them:

* :class:`LocalSearch` — how a tracked frame is searched around its prediction;
* :class:`LostGate` — the innovation gate: when a fix means the track is lost;
* :class:`HypothesisSet` — twins and rivals, and the sequential test between them;
* :class:`Recheck` — the periodic global search, and doubt of a fresh relocalisation;
* :class:`Recovery` — what a lost track or a lineless frame falls back to;
* :class:`MotionModel` — odometry noise, the Kalman update and the reported covariance;
* :class:`AttitudeSensor` — an attitude sensor's readings and their bias.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from typing import Any

from ..errors import MapmatchError
from ..params import describe, fields_of, param, validate

__all__ = ["LocalSearch", "LostGate", "HypothesisSet", "Recheck", "Recovery", "MotionModel", "AttitudeSensor",
           "TrackerConfig"]


@dataclass(frozen=True)
class LocalSearch:
    """How a tracked frame is searched: a polish (or a small swarm) from the prediction."""

    box_m: float = param(0.6, float, "m", low=0, low_open=True,
                         doc="half-size of the search box around the prediction")
    max_miss_growth_m: float = param(1.8, float, "m", low=0,
                                     doc="the box grows by box_m per frame without a fix, up to this much")
    local_search: str = param("polish", str, choices=("polish", "swarm"),
                              doc="polish: the matcher's polish alone from the prediction; swarm: a small swarm "
                                  "in the box, then the polish (matchers without a polish: always the swarm)")
    particles: int = param(10, int, low=1, high=1000, doc="particles of the local swarm")
    iterations: int = param(5, int, low=1, high=1000, doc="iterations of the local swarm")
    heading_gate_deg: float = param(12.0, float, "deg", low=0, high=180,
                                    doc="a line heading farther than this from the prediction is ignored")
    prior_sigma_m: float | None = param(0.15, float, "m", low=0, nullable=True,
                                        doc="1-σ of the odometry prediction the search pays for leaving "
                                            "(None or 0: a pure box search)")
    prior_sigma_deg: float | None = param(4.0, float, "deg", low=0, nullable=True,
                                          doc="1-σ of the predicted heading (None or 0: no heading prior)")
    prior_weight: float | None = param(0.2, float, low=0, nullable=True,
                                       doc="weight of that prior: a 1-σ offset costs half this (eq. 11 units; "
                                           "None: the matcher's)")
    repolish_below: float | None = param(0.85, float, nullable=True,
                                         doc="a tracked polish scoring below this is run again with the whole "
                                             "ladder of loss scales (None: never)")
    attitude_retry_deg: float | None = param(1.5, float, "deg", low=0, low_open=True, high=10, nullable=True,
                                             doc="a fix about to lose the track is polished again from this much "
                                                 "more and less tilt and roll (None: no retry)")
    carry_attitude: float = param(0.8, float, "fraction", low=0, high=1,
                                  doc="rectify tracked frames with this fraction of the last confident fix's "
                                      "tilt and roll (0: level every frame)")
    full_look_below: float | None = param(None, float, low=0, high=1, nullable=True,
                                          doc="a tracked fix on the matcher's cheaper tracking look scoring below "
                                              "this is polished again on the full look (a half-size image loses "
                                              "thin far lines), the better fit kept (None: never)")


@dataclass(frozen=True)
class LostGate:
    """The innovation gate: when a tracked fix says the track is lost (a kidnap, a fall)."""

    lost_score: float = param(0.45, float, doc="a tracked score (eq. 11) below this loses the track")
    score_drop: float = param(0.6, float, "fraction", low=0, high=1,
                              doc="a score below this fraction of the recent mean also loses it")
    jump_m: float = param(0.5, float, "m", low=0, low_open=True,
                          doc="a fix farther than this from its prediction is a jump")
    heading_box_deg: float = param(25.0, float, "deg", low=0, high=180,
                                   doc="a fix turned farther than this from its prediction is a jump")
    doubtful_lost_score: float | None = param(0.7, float, nullable=True,
                                              doc="while the track is an unsure guess, a score below this loses it "
                                                  "(None: lost_score)")
    compass_lost_frames: int = param(2, int, low=0, high=10_000,
                                     doc="this many frames in a row of a compass 3 σ from every hypothesis end "
                                         "the track (0: never)")
    gap_s: float | None = param(1.0, float, "s", low=0, low_open=True, nullable=True,
                                doc="a frame this long after the previous one breaks the odometry: the heading "
                                    "comes from the compass (None: timestamps unused)")
    innovation_sigmas: float | None = param(None, float, "σ", low=0, low_open=True, nullable=True,
                                            doc="with fuse and dead_reckon, a tracked fix whose position lies farther "
                                                "than this many σ from its prediction (Mahalanobis under the "
                                                "prediction's covariance plus the fix's noise, fix_noise_scale) is set "
                                                "aside: the prediction stands (mode 'predict', reason 'innovation'); "
                                                "None: every fix that holds the track is fused")
    innovation_frames: int = param(2, int, "frames", low=0, high=1000,
                                   doc="after this many fixes in a row set aside by innovation_sigmas the next is "
                                       "fused whatever its innovation: the prediction, not the view, has drifted")


@dataclass(frozen=True)
class HypothesisSet:
    """Twins and rivals: which hypotheses live, and when another is reported."""

    max_hypotheses: int = param(4, int, low=1, high=64, doc="most hypotheses kept")
    alpha: float = param(0.5, float, "fraction", low=0, high=1,
                         doc="weight of the newest frame in each hypothesis's running score")
    view_margin: float = param(0.2, float, low=0, doc="a hypothesis this far below the best is dropped")
    rival_margin: float = param(0.05, float, low=0,
                                doc="not confident while another hypothesis runs within this of the reported one")
    takeover_margin: float = param(0.1, float, low=0,
                                   doc="another hypothesis is reported once its summed lead passes this")
    rival_drift: float = param(0.01, float, low=0, doc="what a non-reported hypothesis pays per frame in its lead")
    rival_drop: float = param(0.15, float, low=0, doc="a rival whose lead falls below minus this is dropped")
    compass_sigma_deg: float | None = param(30.0, float, "deg", low=0, low_open=True, high=180, nullable=True,
                                            doc="1-σ of the compass: a hypothesis 3 σ from it is dropped "
                                                "(None: the compass never decides)")


@dataclass(frozen=True)
class Recheck:
    """The periodic global search, and how much a fresh relocalisation is doubted."""

    recheck_every: int | None = param(4, int, low=1, high=1_000_000, nullable=True,
                                      doc="every this many tracked frames, also search globally (None: never)")
    recheck_unconfirmed: int | None = param(1, int, low=1, high=1_000_000, nullable=True,
                                            doc="while a relocalisation waits for confirmation, recheck this often "
                                                "(None: recheck_every)")
    switch_margin: float = param(0.02, float, low=0,
                                 doc="a global answer elsewhere must fit this much better to become a rival")
    rival_needs_confidence: bool = param(True, bool,
                                         doc="only a confident global search elsewhere becomes a rival")
    confirm_frames: int = param(3, int, low=0, high=1_000_000,
                                doc="results after a relocalisation flagged not confident until tracking confirms")
    doubt_yields: bool = param(True, bool,
                               doc="an unsure guess gives way at once to a confident, better recheck")
    doubt_rival_margin: float | None = param(0.1, float, low=0, nullable=True,
                                             doc="while the track is a guess, an unsure recheck fitting this much "
                                                 "better still becomes a rival (None: off)")
    doubt_below: float = param(0.8, float, "fraction", low=0, high=1,
                               doc="a relocalisation less confident than this counts as an unsure guess")
    sure_extent_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                        doc="a global answer whose view's features span less than this (the "
                                            "matcher's extra['view_extent_m']) is unsure whatever its confidence: "
                                            "a view of a few decimetres of paint fits every repeat of its corner "
                                            "or line on the map, and neither starts a confident track nor "
                                            "confirms one (None: its confidence alone)")


@dataclass(frozen=True)
class Recovery:
    """What a lost track, or a frame without features, falls back to."""

    fall_margin: float | None = param(0.1, float, nullable=True,
                                      doc="a lost track's search around where it stood wins unless the global "
                                          "answer fits better by this (None: global only)")
    guess_no_fall: bool = param(True, bool, doc="no search around a lost track that was itself a guess")
    hold_lost: bool = param(True, bool,
                            doc="a track lost on its score to an unsure answer elsewhere is held as a rival")
    dead_reckon: bool = param(True, bool,
                              doc="a frame without features returns the odometry's prediction (mode 'predict')")
    jump_fuses: bool = param(False, bool,
                             doc="with fuse, an anchored track's fix that jumped (farther than jump_m or the box "
                                 "from its prediction) and that the global search does not beat is fused with the "
                                 "prediction as a tracked fix is (its noise fix_noise_scale) instead of restarting "
                                 "the track where it landed")
    global_anchors: bool = param(False, bool,
                                 doc="a blind start's global answer that is sure (confident, and not too small a "
                                     "view: sure_extent_m) anchors the track as a confident tracked frame does "
                                     "(reacquire_m, unsure_predicts): an unsure answer elsewhere later does not "
                                     "replace what the odometry carried from it (False: only a confident tracked "
                                     "frame anchors)")
    fuse_within_sigmas: float | None = param(None, float, "σ", low=0, low_open=True, nullable=True,
                                             doc="with fuse, a lost anchored track's answer (the global search's, or "
                                                 "its own fix that the search did not beat) whose position lies "
                                                 "within this many σ of the prediction (Mahalanobis under the "
                                                 "prediction's covariance plus the answer's noise, as a tracked fix's) "
                                                 "is fused with the prediction as a tracked fix is, instead of "
                                                 "restarting the track there: it agrees with the odometry, and a "
                                                 "restart would forget what the track knew; an answer the track "
                                                 "refuses (unsure_predicts, reacquire_m) is not fused, however wide "
                                                 "the prediction has grown (None: answers restart the track)")
    start_sigma_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                        doc="with a start pose (Tracker(start=(x, y, heading))), the track starts "
                                            "there with this 1-σ (the heading's: compass_sigma_deg, or 30° "
                                            "without): the first frame is tracked from it, and the start anchors "
                                            "the track as a confident tracked frame does (a GNSS fix before the "
                                            "signal was lost, a take-off point); None: the start pose only picks "
                                            "the first global search's twin")
    hold_confident_frames: int = param(0, int, "frames", low=0, high=1000,
                                       doc="a track whose last fix was confident, or that held through this many "
                                           "tracked frames in a row, once lost to an unsure answer (the global "
                                           "search's, or its own fix's) returns the odometry's prediction instead "
                                           "(mode 'predict', reason 'held') for up to this many frames in a row "
                                           "(with dead_reckon; 0: never): unmapped white near the camera (a cable, "
                                           "a foot) pulls a frame's fit away without the robot moving")
    hold_unsure_search: bool = param(False, bool,
                                     doc="with hold_confident_frames, a lost track's own fix that beat the global "
                                         "search is held against too when that search was unsure (its own verdict, "
                                         "not the near look's in the lost track's box): the local "
                                         "polish's confidence is no integrity test, and a fix that left the "
                                         "prediction (a jump, a low score) for where nothing sure agrees is what "
                                         "unmapped white near the camera makes")
    unsure_predicts: bool = param(False, bool,
                                  doc="a lost track whose global search is unsure (not confident) elsewhere "
                                      "(farther than jump_m from the prediction, the track anchored by a "
                                      "confident tracked frame) returns the odometry's "
                                      "prediction instead (with dead_reckon; mode 'predict', reason 'unsure'): a "
                                      "view of no line, or of unmapped white, says nothing of where the robot went")
    unsure_fix_predicts: bool = param(False, bool,
                                      doc="with unsure_predicts, a lost track's own fix that beat an unsure global "
                                          "search (its score, or a jump, lost the track) is refused as that "
                                          "search's answer would be, farther than jump_m from an anchored track's "
                                          "prediction (counted by refuse_frames): the polish's own confidence is no "
                                          "integrity test, and a fix pulled off by unmapped white (a cable) fits "
                                          "about as well as the search's guess")
    confirm_far_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                        doc="a lost track's global answer farther than this from the prediction "
                                            "that unsure_predicts or reacquire_m would refuse or "
                                            "hold_confident_frames hold is "
                                            "taken once the previous frame's global answer agrees with it "
                                            "(confirm_agree_m, confirm_agree_deg; the previous answer moved by "
                                            "the prediction's own step between the two frames): two views "
                                            "in a row of the same far place are where a kidnapped robot went, "
                                            "a guess moves from frame to frame (None: never)")
    confirm_rejected: bool = param(False, bool,
                                   doc="with confirm_far_m, a lost track's global search that found nothing "
                                       "(its best place failed the found tests: say the view showed too little "
                                       "of what the map holds there) still leaves that place for the next "
                                       "frame's answer to agree with; that answer must be found itself: a "
                                       "kidnapped robot's first views are often too poor to pass alone")
    confirm_agree_m: float = param(0.15, float, "m", low=0, low_open=True,
                                   doc="how close two frames' far answers lie to agree (confirm_far_m)")
    confirm_agree_deg: float = param(5.0, float, "deg", low=0, low_open=True, high=180,
                                     doc="how far their headings differ at most to agree (confirm_far_m)")
    refuse_frames: int | None = param(None, int, "frames", low=1, high=100_000, nullable=True,
                                      doc="unsure_predicts and reacquire_m refuse a lost track's far answer for at "
                                          "most this many frames in a row, counted with hold_confident_frames' "
                                          "held frames (neither extends the other); then the answer is taken: a "
                                          "robot that was carried off (a kidnap, a referee) is found again (None: "
                                          "no limit, and refusals are not counted as held)")
    reacquire_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                      doc="with dead_reckon, a lost track's global answer farther than this from "
                                          "the prediction (plus the box's growth since the last fix) is refused "
                                          "once a confident tracked frame has anchored the track, "
                                          "confident or not: the prediction stands (mode 'predict', reason "
                                          "'unsure'); a vehicle with odometry is not kidnapped, and a better "
                                          "place elsewhere comes as a recheck's rival (None: any distance)")


@dataclass(frozen=True)
class MotionModel:
    """Odometry noise, the Kalman update of each fix and the covariance reported."""

    fuse: bool = param(True, bool, doc="fuse each tracked fix with its odometry prediction (a Kalman update)")
    odometry_sigma: tuple[float, float, float, float] = param(
        (0.005, 0.15, 0.5, 0.1), tuple, length=4, low=0,
        doc="1-σ odometry adds per frame: metres, fraction of the distance, degrees, fraction of the turn")
    predict_sigma: tuple[float, float, float] = param(
        (0.02, 0.02, 1.0), tuple, length=3, low=0,
        doc="1-σ growth of the reported covariance per predicted frame: m, m, deg")
    fix_noise_scale: float = param(1.0, float, low=0, low_open=True, high=1e6,
                                   doc="the Kalman update takes a fix's covariance times this as its noise: "
                                       "fixes of consecutive frames share their errors (the same lines, the same "
                                       "camera), so each is worth less than its own covariance says")
    odometry_scale_sigma: float | None = param(None, float, "fraction", low=0, low_open=True, high=0.5,
                                               nullable=True,
                                               doc="1-σ of the odometry's distance scale error (a bias of the "
                                                   "velocity × dt a vehicle reports): the Kalman filter estimates "
                                                   "it with the pose, as a fourth state (kept within 4 σ), and moves "
                                                   "each hypothesis by the odometry corrected with it (with fuse; "
                                                   "TrackResult.extra['odometry_scale_error']: the true distance is "
                                                   "1 + it times the reported one); None: the "
                                                   "odometry's scale is exact, its errors only odometry_sigma's")
    fuse_compass: bool = param(False, bool,
                               doc="fuse each frame's compass reading into every hypothesis's heading (a Kalman "
                                   "update with the reading's σ: the step's heading_sigma_deg, else "
                                   "compass_sigma_deg; with fuse): the odometry then carries a track the views "
                                   "cannot fix along the compass, not along the last fix's heading")
    fix_noise_score: float | None = param(None, float, low=0, low_open=True, high=1, nullable=True,
                                          doc="a tracked fix scoring (eq. 11) below this is fused with its noise "
                                              "times (this / score)², at most 100 times (a score ≤ 0: 100 times): "
                                              "a poor fit's curvature says how sharp its peak is, not whether it is "
                                              "the right peak (None: every fix its fix_noise_scale)")
    heading_jacobian: bool = param(False, bool,
                                   doc="with fuse, the prediction's covariance is the extended Kalman filter's "
                                       "F P Fᵀ + Q: the heading's uncertainty spreads the position across the "
                                       "odometry's translation (1° over a 90 m step is 1.6 m), and a fix that moves "
                                       "the position across the motion corrects the heading with it (False: P + Q, "
                                       "the heading's uncertainty stays out of the position's)")
    start_noise_scaled: bool = param(False, bool,
                                     doc="a global search's answer starts the hypotheses with its covariance times "
                                         "fix_noise_scale, the noise a tracked fix is fused with (False: its own "
                                         "covariance; the next fixes then pull a start that was off slowly)")
    covariance_scale: float | None = param(None, float, low=0, low_open=True, nullable=True,
                                           doc="a tracked fix's covariance is its peak covariance times this "
                                               "(None: covariance_scale_fused or _raw)")
    covariance_scale_fused: float = param(1.0, float, low=0, low_open=True,
                                          doc="that scale with fuse (a plugin calibrates it on its bench)")
    covariance_scale_raw: float = param(1.0, float, low=0, low_open=True,
                                        doc="that scale without fuse (a plugin calibrates it on its bench)")
    protection_k: float = param(3.5, float, low=1, high=100,
                                doc="the protection radius of a confident tracked answer is this many σ of its "
                                    "position covariance's larger axis")
    max_speed_mps: float = param(1.0, float, "m/s", low=0, low_open=True, high=1000,
                                 doc="the fastest the camera moves: without odometry a frame's process noise "
                                     "covers it, and odometry claiming more is rejected")
    max_turn_dps: float = param(180.0, float, "deg/s", low=0, low_open=True, high=3600,
                                doc="the fastest the camera turns (as max_speed_mps, for the heading)")
    frame_s: float = param(0.08, float, "s", low=1e-4, high=60,
                           doc="the time between frames when the steps carry no timestamps")
    constant_velocity: bool = param(False, bool,
                                    doc="without odometry, move each hypothesis by the motion between the last "
                                        "two tracked fixes (per second); the process noise still covers the "
                                        "fastest motion of a frame")
    confident_within_m: float | None = param(None, float, "m", low=0, low_open=True, nullable=True,
                                             doc="a tracked answer's confidence is multiplied by the chance its "
                                                 "covariance gives the truth of lying within this radius (a view "
                                                 "that fixes only some directions is not confident); None: not")
    confident_within_share: float = param(0.9, float, "fraction", low=0, high=1,
                                          doc="the chance (of confident_within_m) a confident tracked answer needs")
    unaided_alone: bool = param(False, bool,
                                doc="a frame predicted without odometry (none given, or refused) is confident only "
                                    "if its fix would be as a single frame's answer (the matcher's "
                                    "extra['confident_alone']) and its extra['covariance_alone'] passes "
                                    "confident_within_m; its confidence at most that one's times that chance")
    unaided_protection_k: float | None = param(None, float, "σ", low=1, high=100, nullable=True,
                                               doc="with unaided_alone, a confident frame without odometry has a "
                                                   "protection radius of at least this many σ of the larger axis "
                                                   "of its fix's extra['covariance_alone'] (None: the reported "
                                                   "covariance's protection_k alone)")
    report_posterior: bool = param(False, bool,
                                   doc="report a tracked frame's posterior covariance (the fix fused with the "
                                       "prediction: what odometry adds along a line the view cannot fix) instead of "
                                       "the fix's own; both times covariance_scale")
    odometry_gate: float = param(3.0, float, low=1, high=1000,
                                 doc="odometry moving more than this many times the fastest motion in a frame is "
                                     "rejected as an outlier (the frame is predicted without it)")


@dataclass(frozen=True)
class AttitudeSensor:
    """An attitude sensor's readings (an IMU with the head's joint angles)."""

    attitude_sigma_deg: float = param(0.5, float, "deg", low=0.001, high=90,
                                      doc="1-σ of the readings, unless a step says otherwise")
    attitude_bias_rate: float = param(0.05, float, "fraction", low=0, high=1,
                                      doc="how far each confident fix moves the estimate of the readings' bias")


_GROUPS = {"search": LocalSearch, "gate": LostGate, "hypotheses": HypothesisSet, "recheck": Recheck,
           "recovery": Recovery, "motion": MotionModel, "attitude": AttitudeSensor}


@dataclass(frozen=True)
class TrackerConfig:
    """Everything a :class:`~mapmatch.tracking.Tracker` can be told, in groups.

    Examples
    --------
    >>> c = TrackerConfig().with_values(lost_score=0.3, box_m=1.0)
    >>> c.gate.lost_score, c.search.box_m
    (0.3, 1.0)
    >>> TrackerConfig().with_values(box=1.0)
    Traceback (most recent call last):
    ...
    mapmatch.errors.MapmatchError: unknown tracker option 'box' (did you mean 'box_m'?)
    """

    search: LocalSearch = field(default_factory=LocalSearch)
    gate: LostGate = field(default_factory=LostGate)
    hypotheses: HypothesisSet = field(default_factory=HypothesisSet)
    recheck: Recheck = field(default_factory=Recheck)
    recovery: Recovery = field(default_factory=Recovery)
    motion: MotionModel = field(default_factory=MotionModel)
    attitude: AttitudeSensor = field(default_factory=AttitudeSensor)

    def __post_init__(self) -> None:
        for name, cls in _GROUPS.items():
            group = getattr(self, name)
            if not isinstance(group, cls):
                raise MapmatchError(f"TrackerConfig.{name} must be a {cls.__name__}, got {type(group).__name__}")
            validate(group)

    @staticmethod
    def names() -> dict[str, str]:
        """Every option's name and the group that holds it."""
        return {n: g for g, cls in _GROUPS.items() for n in fields_of(cls)}

    def with_values(self, **values: Any) -> TrackerConfig:
        """A copy with the named options (flat names, any group) changed.

        Raises
        ------
        MapmatchError
            On an unknown name or a value outside its declaration.
        """
        where = self.names()
        unknown = sorted(set(values) - set(where))
        if unknown:
            close = difflib.get_close_matches(unknown[0], where, n=1)
            hint = f"did you mean {close[0]!r}?" if close else "known: " + ", ".join(sorted(where))
            raise MapmatchError(f"unknown tracker option {unknown[0]!r} ({hint})")
        groups: dict[str, dict[str, Any]] = {}
        for k, v in values.items():
            groups.setdefault(where[k], {})[k] = v
        return dataclasses.replace(self, **{g: dataclasses.replace(getattr(self, g), **kw) for g, kw in groups.items()})

    def flat(self) -> dict[str, Any]:
        """Every option by its flat name."""
        return {n: getattr(getattr(self, g), n) for n, g in self.names().items()}

    @staticmethod
    def describe() -> list[dict[str, Any]]:
        """Every option with its group, default, type, unit, valid values and meaning."""
        return [{"group": g, **d} for g, cls in _GROUPS.items() for d in describe(cls)]
