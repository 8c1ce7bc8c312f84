"""A lost track's own fix and far answers against an unsure global search, on a scripted matcher.

The matcher's answers are scripted per frame (x metres along the field's axis, y = 0, heading
0): a track confident at x = 0 for five frames, then frames whose polish leaves the
prediction or loses the track. Which answer the tracker reports on that frame is checked against the script.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from mapmatch import MapmatchError
from mapmatch.contracts import Capabilities
from mapmatch.result import LocateResult
from mapmatch.tracking import Tracker, TrackerConfig

STEADY = {"polish": (0.0, 0.95, True), "global": (0.0, 0.95, True), "near": (0.0, 0.95, True)}


class _Scripted:
    """Per frame: the polish's, the global search's and the near look's answer (x, score, confident)."""

    grid = None
    capabilities = Capabilities(search_box=True, seeds=True, position_prior=True, observe=True, polish=True)

    def __init__(self, script):
        self.script = script

    def for_tracking(self, **_):
        return self

    def observe(self, image, **_):
        return types.SimpleNamespace(frame=int(image[0, 0, 0]))

    def _answer(self, observed, kind):
        x, score, confident = self.script[observed.frame][kind]
        return LocateResult(x, 0.0, 0.0, score, 10, confident=confident)

    def run(self, image, *, heading_deg, rng=None, observed=None, box=None, optimiser=None, seeds=None,
            position_prior=None, record=False):
        return self._answer(observed, "global" if box is None else "near"), None

    def polish(self, image, *, pose, attitude=None, position_prior=None, observed=None):
        return self._answer(observed, "polish")


def _track(*last, **options):
    """The results of five steady frames at x = 0 and then ``last``; no rechecks, no gate."""
    script = [STEADY] * 5 + list(last)
    tr = Tracker(types.SimpleNamespace(matcher=_Scripted(script)), symmetries=[], recheck_every=None, **options)
    return [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
            for i in range(len(script))]


def test_the_global_search_not_the_near_look_says_whether_a_jumped_fix_is_held():
    """The fix jumps 0.8 m (score 0.99); the global search, unsure, answers 0.3 m off (0.9), the near
    look in the lost track's box 0.1 m off, confident (0.95). The fix beats both on score. With
    hold_unsure_search the unsure global search holds the prediction whatever the near look's flag;
    without it the near look's confident flag lets the fix through, 0.8 m off."""
    jumped = {"polish": (0.8, 0.99, True), "global": (0.3, 0.9, False), "near": (0.1, 0.95, True)}
    held = _track(jumped, hold_confident_frames=5, hold_unsure_search=True)
    assert [r.mode for r in held[:5]] == ["global"] + ["track"] * 4 and held[4].confident
    assert (held[5].mode, held[5].reason, held[5].x) == ("predict", "held", 0.0)
    taken = _track(jumped, hold_confident_frames=5, hold_unsure_search=False)
    assert (taken[5].mode, taken[5].reason, taken[5].x) == ("global", "jump", 0.8)
    # a confident global search vouches for the fix
    sure = _track({**jumped, "global": (0.3, 0.9, True)}, hold_confident_frames=5, hold_unsure_search=True)
    assert (sure[5].mode, sure[5].x) == ("global", 0.8)


@pytest.mark.parametrize("option, mode, x", [(True, "predict", 0.0), (False, "global", 0.8)])
def test_a_lost_fix_no_surer_than_an_unsure_search_is_refused_far_from_an_anchored_track(option, mode, x):
    """The fix loses the track on its score (0.30) 0.8 m off; the unsure global search does worse
    (0.25, 0.9 m off), and the near look finds nothing (0.05). Nothing holds it (hold 0): with
    unsure_fix_predicts the fix is refused like that search's answer (farther than jump_m 0.5 m
    from the anchored prediction) and the prediction stands."""
    lost = {"polish": (0.8, 0.30, True), "global": (0.9, 0.25, False), "near": (0.0, 0.05, False)}
    out = _track(lost, unsure_predicts=True, unsure_fix_predicts=option, hold_confident_frames=0)
    assert (out[5].mode, out[5].x) == (mode, x)
    if option:
        assert out[5].reason == "unsure" and not out[5].confident
    # within jump_m of the prediction the fix is taken either way
    near = _track({**lost, "polish": (0.4, 0.30, True)}, unsure_predicts=True, unsure_fix_predicts=option,
                  hold_confident_frames=0)
    assert (near[5].mode, near[5].x) == ("global", 0.4)


KIDNAP = {"polish": (0.0, 0.10, True), "global": (3.0, 0.9, False), "near": (0.0, 0.05, False)}
SOCCER = {"unsure_predicts": True, "hold_confident_frames": 5, "refuse_frames": 3}


def test_a_far_answer_two_frames_agree_on_is_taken_at_once():
    """Kidnapped to x = 3 m: the polish at the prediction loses on its score (0.10), the global
    search answers x = 3 m, unsure, every frame. Refused for 3 frames and held for 2 more (the
    soccer plugin's caps) it is taken on the sixth; with confirm_far_m 1 m on the second, when
    the first frame's answer agrees with it."""
    slow = _track(*[KIDNAP] * 6, **SOCCER)
    assert [(r.mode, r.reason) for r in slow[5:]] == [("predict", "unsure")] * 3 + [("predict", "held")] * 2 + \
        [("global", "score")]
    assert slow[-1].x == 3.0 and all(r.x == 0.0 for r in slow[5:-1])
    quick = _track(*[KIDNAP] * 2, confirm_far_m=1.0, **SOCCER)
    assert [(r.mode, r.x) for r in quick[5:]] == [("predict", 0.0), ("global", 3.0)]
    # answers that move from frame to frame (3 m, then 3.5 m) are no confirmation
    moving = _track(KIDNAP, {**KIDNAP, "global": (3.5, 0.9, False)}, confirm_far_m=1.0, **SOCCER)
    assert [(r.mode, r.x) for r in moving[5:]] == [("predict", 0.0)] * 2
    # nor are two answers closer to the prediction than confirm_far_m
    near = {**KIDNAP, "global": (0.8, 0.9, False)}
    assert [r.mode for r in _track(near, near, confirm_far_m=1.0, **SOCCER)[5:]] == ["predict"] * 2


def test_the_new_recovery_options_are_declared_off_by_default():
    c = TrackerConfig()
    assert c.recovery.unsure_fix_predicts is False and c.recovery.confirm_far_m is None
    assert c.recovery.confirm_rejected is False
    for name in ("unsure_fix_predicts", "confirm_far_m", "confirm_rejected", "confirm_agree_m", "confirm_agree_deg"):
        assert c.names()[name] == "recovery"
    for name, bad in (("unsure_fix_predicts", "yes"), ("unsure_fix_predicts", None), ("confirm_far_m", 0.0),
                      ("confirm_rejected", "yes"),
                      ("confirm_far_m", -1.0), ("confirm_agree_m", 0.0), ("confirm_agree_deg", 200.0),
                      ("confirm_agree_deg", float("nan"))):
        with pytest.raises(MapmatchError, match=name):
            c.with_values(**{name: bad})


class _WithCovariance(_Scripted):
    """The scripted answers with a covariance (0.3 m, 2° 1-σ), which fusing them needs."""

    def _answer(self, observed, kind):
        x, score, confident = self.script[observed.frame][kind]
        return LocateResult(x, 0.0, 0.0, score, 10, confident=confident, covariance=np.diag([0.09, 0.09, 4.0]))


def _track_cov(*last, **options):
    script = [STEADY] * 5 + list(last)
    tr = Tracker(types.SimpleNamespace(matcher=_WithCovariance(script)), symmetries=[], recheck_every=None,
                 hold_confident_frames=0, **options)
    return [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
            for i in range(len(script))]


@pytest.mark.parametrize("x", [0.4, 0.8])
def test_a_lost_tracks_answer_within_its_sigmas_is_fused_unless_the_track_refuses_it(x):
    """The polish loses the track (0.10); the global search answers x m off, unsure (0.9). Within
    fuse_within_sigmas (here any distance) the answer is fused with the prediction at x = 0: the
    track lands between the two, not on the answer. Farther than jump_m (0.5 m) with
    unsure_predicts the track refuses it, and a refused answer is not fused: the prediction stands."""
    lost = {"polish": (0.0, 0.10, False), "global": (x, 0.9, False), "near": (0.0, 0.05, False)}
    restarted = _track_cov(lost, fuse_within_sigmas=None, unsure_predicts=False)[5]
    assert (restarted.mode, restarted.x) == ("global", x)
    fused = _track_cov(lost, fuse_within_sigmas=100.0, unsure_predicts=False)[5]
    assert fused.mode == "global" and 0.0 < fused.x < x / 2 and not fused.confident
    guarded = _track_cov(lost, fuse_within_sigmas=100.0, unsure_predicts=True)[5]
    if x > 0.5:
        assert (guarded.mode, guarded.reason, guarded.x) == ("predict", "unsure", 0.0)
    else:
        assert (guarded.mode, guarded.x) == ("global", fused.x)


class _Posed(_Scripted):
    """Per frame: full poses (x, y, heading_deg, score, confident), or for the global search
    ``None`` and a rejected place (x, y, heading_deg): a search that found nothing there."""

    def _answer(self, observed, kind):
        a = self.script[observed.frame][kind]
        if a[0] is None:
            x, y, h = a[1]
            return LocateResult(math.nan, math.nan, math.nan, 0.5, 10, confident=False, found=False,
                                extra={"rejected_pose": {"x": x, "y": y, "heading_deg": h, "score": 0.5}})
        return LocateResult(a[0], a[1], a[2], a[3], 10, confident=a[4])


def _turning(found: list[bool], **options):
    """Five steady frames at the origin, then a kidnap to (3, 1) while the robot turns in place
    4° a frame (the odometry says so): the polish at the prediction loses (0.10), the global
    search answers the truth, unsure, or (``found`` False) finds nothing but has it as its best place."""
    script = [{k: (0.0, 0.0, 4.0 * i, 0.95, True) for k in ("polish", "global", "near")} for i in range(5)]
    for j, ok in enumerate(found):
        h = 30.0 + 4.0 * (5 + j)
        script.append({"polish": (0.0, 0.0, 4.0 * (5 + j), 0.10, True), "near": (0.0, 0.0, 0.0, 0.05, False),
                       "global": (3.0, 1.0, h, 0.9, False) if ok else (None, (3.0, 1.0, h))})
    tr = Tracker(types.SimpleNamespace(matcher=_Posed(script)), symmetries=[], recheck_every=None,
                 confirm_far_m=1.0, **SOCCER, **options)
    return [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=None, odometry=None if i == 0 else (0.0, 0.0, 4.0))
            for i in range(len(script))]


def test_a_kidnapped_robot_turning_in_place_is_confirmed_and_a_rejected_place_counts_when_asked():
    """The two answers agree once the previous one is turned by the odometry's 4°: taken on the
    second frame (compared in the prediction's frame instead, they would lie 0.22 m apart, over
    confirm_agree_m's 0.15 m). A first search that found nothing leaves its best place to agree
    with only under confirm_rejected; either way the frame that found nothing predicts."""
    quick = _turning([True, True])
    assert [(r.mode, r.x) for r in quick[5:]] == [("predict", 0.0), ("global", 3.0)]
    assert quick[-1].heading_deg == pytest.approx(30.0 + 4.0 * 6)
    late = _turning([False, True])
    assert [(r.mode, r.reason) for r in late[5:]] == [("predict", "not-found"), ("predict", "unsure")]
    asked = _turning([False, True], confirm_rejected=True)
    assert [(r.mode, r.reason, r.x) for r in asked[5:]] == [("predict", "not-found", 0.0), ("global", "score", 3.0)]
    # the rejected place is no confirmation by itself: the next search must find the same place
    moved = _turning([False, False], confirm_rejected=True)
    assert [r.mode for r in moved[5:]] == ["predict", "predict"]


class _Charged(_Scripted):
    """Global answers charged for a camera's σ: unsure as reported, confident as fitted."""

    def __init__(self, script, *, charged):
        super().__init__(script)
        self.charged = charged

    def _answer(self, observed, kind):
        r = super()._answer(observed, kind)
        if kind != "global":
            return r
        extra = {"camera_charge": {"factor": 0.5, "confidence": 0.95, "confident": r.confident}} \
            if self.charged else {}
        return LocateResult(r.x, r.y, r.heading_deg, r.score, r.evaluations, confidence=0.475, confident=False,
                            extra=extra)


@pytest.mark.parametrize("charged", [True, False])
def test_a_track_judges_a_global_answer_by_its_fit_not_the_cameras_charge(charged):
    """A plugin that charges a global answer for its camera's σ (``extra["camera_charge"]``)
    reports it unsure; the tracker takes the fit's own verdict (the track's covariance says how
    near it is): the start is confident as fitted. Without the record the answer is unsure."""
    from mapmatch.tracking.policies import fit_verdict

    tr = Tracker(types.SimpleNamespace(matcher=_Charged([STEADY] * 3, charged=charged)), symmetries=[],
                 recheck_every=None)
    first = tr.step(np.full((2, 2, 3), 0, np.uint8), heading_deg=0.0)
    assert first.mode == "global"
    assert first.confident is charged and first.confidence == pytest.approx(0.95 if charged else 0.475)
    plain = LocateResult(1.0, 2.0, 3.0, 0.9, 10, confidence=0.4, confident=False)
    assert fit_verdict(plain) is plain
