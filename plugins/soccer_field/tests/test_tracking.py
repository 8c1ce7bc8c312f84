"""Tracking on rendered soccer frames: a walk, a kidnap, twins, determinism."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from mapmatch import MapmatchError, NoFeaturesError
from mapmatch.grid import MapGrid
from mapmatch.contracts import Capabilities
from mapmatch.result import AttitudeCorrection, LocateResult
from mapmatch.tracking import Symmetry, Tracker, kalman, map_symmetries, predict_pose
from mapmatch_soccer_field.plugin import default_camera, render

STEP = (0.15, 0.0, 3.0)  # odometry of the walk: 15 cm forward, 3° left per frame


def _walk(start, n, odo):
    poses = [np.asarray(start, float)]
    for _ in range(n - 1):
        poses.append(predict_pose(poses[-1], odo))
    return poses


@pytest.fixture(scope="module")
def walk():
    """10 frames of a walk, then a kidnap to the other half and 5 more frames."""
    cam = default_camera()
    poses = _walk((-1.5, 0.8, -20.0), 10, STEP) + _walk((2.5, -1.5, 120.0), 6, (0.1, 0.02, -2.0))
    frames = [render(cam, x=p[0], y=p[1], heading_deg=p[2], rng=100 + i) for i, p in enumerate(poses)]
    return poses, frames


def _noisy(gen, odo):
    return tuple(np.asarray(odo) + gen.normal(0, [0.02, 0.02, 1.0]))


def _run(loc, poses, frames, *, seed=0, **opts):
    gen = np.random.default_rng(seed)
    tr = Tracker(loc, rng=seed, **opts)
    out = []
    for i, (p, img) in enumerate(zip(poses, frames)):
        odo = None if i == 0 else _noisy(gen, STEP if i < 10 else (0.1, 0.02, -2.0))
        out.append(tr.step(img, heading_deg=p[2] + gen.normal(0, 10), odometry=odo, timestamp=0.1 * i))
    return out


def _err(r, p):
    return math.hypot(r.x - p[0], r.y - p[1])


def test_predict_pose_robot_frame():
    np.testing.assert_allclose(predict_pose([0.0, 0.0, 90.0], (1.0, 0.0, 0.0)), [0.0, 1.0, 90.0], atol=1e-12)
    np.testing.assert_allclose(predict_pose([1.0, 2.0, 0.0], (0.5, 0.25, 190.0)), [1.5, 2.25, -170.0])
    np.testing.assert_allclose(predict_pose([1.0, 2.0, 30.0], None), [1.0, 2.0, 30.0])
    with pytest.raises(MapmatchError):
        predict_pose([0, 0, 0], (1.0, float("nan"), 0.0))
    with pytest.raises(MapmatchError):
        predict_pose([0, 0, 0], (1.0, 2.0))


def test_symmetries_soccer_and_none(loc):
    syms = map_symmetries(loc.grid)
    assert [s.angle_deg for s in syms] == [180.0]
    np.testing.assert_allclose(syms[0].twin(np.array([1.0, -2.0, 30.0])), [-1.0, 2.0, -150.0], atol=1e-9)
    feats = np.zeros((40, 60), bool)
    feats[5, 3:20] = feats[10:30, 40] = True  # an L that no rotation maps onto itself
    assert map_symmetries(MapGrid.from_features(feats, cell_m=0.1, origin=(0.0, 0.0))) == ()


def test_walk_tracked_cheaply_then_kidnap_recovered(loc, walk):
    poses, frames = walk
    res = _run(loc, poses, frames)
    errs = [_err(r, p) for r, p in zip(res, poses)]
    # the walk: every frame within 30 cm, all but the first by the local search
    assert max(errs[:10]) < 0.30, errs[:10]
    assert [r.mode for r in res[:10]] == ["global"] + ["track"] * 9
    glob = res[0].evaluations
    track = [r.evaluations for r in res[1:10]]
    # a tracked step is cheap; every 8th also re-checks globally (the kidnap guard)
    assert float(np.median(track)) * 5 < glob, (track, glob)
    assert sum(t > glob for t in track) <= 2
    assert res[3].predicted is not None and res[3].timestamp == pytest.approx(0.3)
    # the kidnap at frame 10: the local search fails, the global search recovers
    recovered = next(k for k in range(10, 16) if errs[k] < 0.30)
    assert recovered - 10 <= 5
    assert res[10].mode == "global" and res[10].reason in ("score", "jump", "heading", "recheck")
    assert max(errs[recovered:]) < 0.30, errs[10:]
    assert [r.frame for r in res] == list(range(16))


def test_same_seed_same_track(loc, walk):
    poses, frames = walk
    a = _run(loc, poses[:4], frames[:4], seed=3)
    b = _run(loc, poses[:4], frames[:4], seed=3)
    key = [(r.x, r.y, r.heading_deg, r.score, r.evaluations, r.mode) for r in a]
    assert key == [(r.x, r.y, r.heading_deg, r.score, r.evaluations, r.mode) for r in b]


def test_twins_kept_until_compass_tells(loc, walk):
    poses, frames = walk
    tr = Tracker(loc, rng=1)
    # an unreliable compass (σ = 180°) never decides between the field's two halves
    for i in range(3):
        r = tr.step(frames[i], heading_deg=poses[i][2], odometry=None if i == 0 else STEP,
                    heading_sigma_deg=180.0)
        assert len(r.hypotheses) == 2
    a, b = r.hypotheses
    assert math.hypot(a.x + b.x, a.y + b.y) < 0.3  # (x, y) and (−x, −y) ...
    assert abs((a.heading_deg - b.heading_deg) % 360 - 180) < 10  # ... and h + 180°
    # the compass cannot say which twin is right: one of them must be the truth
    assert min(math.hypot(h.x - poses[2][0], h.y - poses[2][1]) for h in r.hypotheses) < 0.3
    # a trusted reading (σ = 10°) keeps the one facing its way
    r = tr.step(frames[3], heading_deg=poses[3][2] + 20, odometry=STEP, heading_sigma_deg=10.0)
    assert len(r.hypotheses) == 1 and _err(r, poses[3]) < 0.3


def test_tracked_covariance_is_the_fix_scaled_and_global_ones_are_not(loc, walk):
    poses, frames = walk
    runs = {}
    for scale in (1.0, 0.25):
        tr = Tracker(loc, rng=3, covariance_scale=scale, report_posterior=False)
        runs[scale] = [tr.step(frames[i], heading_deg=poses[i][2], odometry=None if i == 0 else STEP)
                       for i in range(3)]
    full, quarter = runs[1.0], runs[0.25]
    assert [r.mode for r in full] == ["global", "track", "track"]
    for a, b in zip(full, quarter):  # the scale changes what is reported, not what is tracked
        assert (a.x, a.y, a.heading_deg, a.score) == (b.x, b.y, b.heading_deg, b.score)
    np.testing.assert_array_equal(quarter[0].covariance, full[0].covariance)  # a global search's own
    for a, b in zip(full[1:], quarter[1:]):
        np.testing.assert_allclose(b.covariance, 0.25 * np.asarray(a.covariance), rtol=1e-12)
        assert np.all(np.linalg.eigvalsh(b.covariance) > 0)
    for bad in (0.0, -1.0, float("nan"), "1"):
        with pytest.raises(MapmatchError, match="covariance_scale"):
            Tracker(loc, covariance_scale=bad)


def test_bad_frame_dead_reckons_and_track_continues(loc, walk):
    poses, frames = walk
    tr = Tracker(loc, rng=2)
    tr.step(frames[0], heading_deg=poses[0][2])
    before = tr.hypotheses[0]
    cov0 = tr._cov.copy()
    blind = tr.step(np.zeros((480, 640, 3), np.uint8), heading_deg=None, odometry=STEP)  # no line in view
    moved = tr.hypotheses[0]
    expect = predict_pose([before.x, before.y, before.heading_deg], STEP)
    np.testing.assert_allclose([moved.x, moved.y, moved.heading_deg], expect, atol=1e-9)
    np.testing.assert_allclose([blind.x, blind.y, blind.heading_deg], expect, atol=1e-9)
    assert (blind.mode, blind.reason, blind.confident, blind.evaluations) == ("predict", "no-features", False, 0)
    assert math.isnan(blind.score) and blind.to_dict()["score"] is None  # strict JSON: null
    # one predicted frame: the last fix's covariance plus the odometry's process noise and predict_sigma² once
    q = kalman.motion_noise(STEP, tr.config.motion.odometry_sigma)
    np.testing.assert_allclose(blind.covariance, cov0 + q + np.diag([0.02 ** 2, 0.02 ** 2, 1.0]), atol=1e-12)
    assert q[0, 0] == pytest.approx((0.005 + 0.15 * 0.15) ** 2)  # 1-σ 5 mm + 15 % of the 15 cm step
    blind2 = tr.step(np.zeros((480, 640, 3), np.uint8), heading_deg=None, odometry=STEP)  # and again: twice
    np.testing.assert_allclose(blind2.covariance, cov0 + 2 * q + 2 * np.diag([0.02 ** 2, 0.02 ** 2, 1.0]),
                               atol=1e-12)
    # the blind frames' odometry ran two steps (30 cm) ahead of the walk's next frames: the soccer
    # tracker's innovation gate (3 σ) sets the first fixes aside, at most innovation_frames = 2 in
    # a row, then fuses the next, and the track continues (no compass: the track carries it)
    rs = [tr.step(f, heading_deg=None, odometry=STEP) for f in frames[1:4]]
    assert [(r.mode, r.reason) for r in rs[:2]] == [("predict", "innovation")] * 2
    assert rs[2].mode == "track" and _err(rs[2], poses[3]) < 0.1
    strict = Tracker(loc, rng=2, dead_reckon=False)
    strict.step(frames[0], heading_deg=poses[0][2])
    with pytest.raises(NoFeaturesError):
        strict.step(np.zeros((480, 640, 3), np.uint8), heading_deg=None, odometry=STEP)
    with pytest.raises(NoFeaturesError):  # no track yet: nothing to predict from
        Tracker(loc, rng=2).step(np.zeros((480, 640, 3), np.uint8), heading_deg=10.0)
    with pytest.raises(MapmatchError, match="predict_sigma"):
        Tracker(loc, predict_sigma=(0.1, -1.0, 1.0))


class _FakeMatcher:
    """What every scripted matcher shares: no grid, the tracking variant is itself."""

    grid = None
    capabilities = Capabilities()

    def for_tracking(self, **_):
        return self


class _NoBoxMatcher(_FakeMatcher):
    """A plugin matcher whose ``run`` has no local-search arguments."""

    def __init__(self):
        self.calls = 0

    def locate(self, image, *, heading_deg, rng=None):
        self.calls += 1
        return LocateResult(1.0, 2.0, float(heading_deg), 0.9, 100)

    def run(self, image, *, heading_deg, rng=None, record=False):
        return self.locate(image, heading_deg=heading_deg, rng=rng), None


def test_matcher_without_box_search_goes_global_every_frame():
    class Loc:
        matcher = _NoBoxMatcher()

    tr = Tracker(Loc(), symmetries=[Symmetry(180.0, (0.0, 0.0))], compass_sigma_deg=30.0)
    r0 = tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=10.0)
    r1 = tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=12.0, odometry=(0.1, 0, 0))
    assert (r0.reason, r1.reason, r1.mode) == ("start", "no-box-search", "global")
    assert Loc.matcher.calls == 2 and (r1.x, r1.y, r1.evaluations) == (1.0, 2.0, 100)
    assert len(r1.hypotheses) == 1  # the twin at heading −168° disagrees with the compass


class _ScriptedMatcher(_FakeMatcher):
    """Global answers and local scores by script: place ``"A"`` at x = 0, ``"B"`` at x = 3."""

    capabilities = Capabilities(search_box=True, seeds=True, position_prior=True)
    PLACES = {"A": (0.0, 0.0), "B": (3.0, 0.0)}

    def __init__(self, global_answers, local_scores):
        self.global_answers, self.local_scores = list(global_answers), local_scores
        self.frame = 0
        self.priors = []

    def locate(self, image, *, heading_deg, rng=None):
        name, score = self.global_answers.pop(0)
        x, y = self.PLACES[name]
        return LocateResult(x, y, 0.0, score, 1000)

    def run(self, image, *, heading_deg, rng=None, record=False, box=None, optimiser=None, seeds=None,
            position_prior=None):
        x, y = np.asarray(seeds, float)[0]
        name = min(self.PLACES, key=lambda k: math.hypot(x - self.PLACES[k][0], y - self.PLACES[k][1]))
        self.priors.append(position_prior)
        score = self.local_scores[int(image[0, 0, 0])][name]
        return LocateResult(x, y, float(heading_deg), score, 10), None


def _scripted(local_scores, recheck_answer, **opts):
    m = _ScriptedMatcher([("A", 0.9), recheck_answer], local_scores)

    class Loc:
        matcher = m

    # the scripts hold the rechecks every 4 frames, not those after a relocalisation
    opts.setdefault("recheck_unconfirmed", None)
    tr = Tracker(Loc(), symmetries=[], recheck_every=4, switch_margin=0.02, alpha=0.5, **opts)
    frames = [np.full((2, 2, 3), i, np.uint8) for i in range(len(local_scores))]
    out = [tr.step(f, heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0)) for i, f in enumerate(frames)]
    return out, m


def test_one_better_global_answer_elsewhere_becomes_a_rival_not_the_pose():
    steady = {"A": 0.9, "B": 0.6}
    out, m = _scripted([steady] * 4 + [{"A": 0.9, "B": 0.6}] * 3, ("B", 0.95))
    assert [r.x for r in out] == [0.0] * 7          # never reported B
    assert len(out[4].hypotheses) == 2               # the rival was tracked ...
    assert len(out[-1].hypotheses) == 1              # ... and dropped when it stopped fitting
    assert m.priors[0] is not None and m.priors[0][:2] == (0.0, 0.0)  # local search under the prediction's prior


def test_a_rival_that_keeps_fitting_better_takes_over_within_two_frames():
    """A kidnap onto lines that still fit a bit at the old place: the old track's score sags."""
    out, _ = _scripted([{"A": 0.9, "B": 0.6}] * 4 + [{"A": 0.65, "B": 0.95}] * 3, ("B", 0.95))
    assert [r.x for r in out[:4]] == [0.0] * 4
    assert out[4].x == 0.0 or out[5].x == 3.0
    assert out[5].x == 3.0 and out[6].x == 3.0
    # the rival that took over moved the reported pose 3 m: it waits for confirmation
    first = next(k for k in (4, 5) if out[k].x == 3.0)
    assert all(r.confident is False for r in out[first:first + 3])


def test_contested_track_is_flagged_not_confident():
    out, _ = _scripted([{"A": 0.9, "B": 0.6}] * 4 + [{"A": 0.9, "B": 0.6}] * 3, ("B", 0.95))
    assert out[3].confident is None and out[4].confident is False  # the rival runs level with the track
    assert out[-1].confident is None                   # ... until it stops fitting (None: the matcher has no flag)


class _FlaggedMatcher(_ScriptedMatcher):
    """The scripted matcher with confidence flags: global answers ``(place, score,
    confident)``, tracked frames always confident."""

    def locate(self, image, *, heading_deg, rng=None):
        name, score, confident = self.global_answers.pop(0)
        x, y = self.PLACES[name]
        return LocateResult(x, y, 0.0, score, 1000, confident=confident)

    def run(self, image, **kw):
        r, _ = super().run(image, **kw)
        return LocateResult(r.x, r.y, r.heading_deg, r.score, r.evaluations, confident=True), None


def _standing(matcher, frames, **opts):
    """A tracker of ``matcher`` (no symmetries) stepped over ``frames`` scripted frames
    (frame i's pixels hold i), standing still, compass 0°: the tracker and its results.
    The scripts hold the rechecks every ``recheck_every`` frames only (unless ``opts`` say
    ``recheck_unconfirmed``)."""
    opts.setdefault("recheck_unconfirmed", None)
    tr = Tracker(types.SimpleNamespace(matcher=matcher), symmetries=[], **opts)
    return tr, [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
                for i in range(frames)]


@pytest.mark.parametrize("start, recheck, flags", [
    (False, True, [False] * 4 + [True] * 4),   # an unsure start waits for a confident recheck ...
    (False, False, [False] * 8),               # ... and keeps waiting while the rechecks are unsure
    (True, True, [True] * 8),                  # a confident start is trusted at once
])
def test_an_unsure_global_fix_stays_unsure_until_a_confident_recheck_agrees(start, recheck, flags):
    m = _FlaggedMatcher([("A", 0.9, start), ("A", 0.9, recheck)], [{"A": 0.9, "B": 0.6}] * 8)
    tr, out = _standing(m, 8, recheck_every=4)
    assert [r.x for r in out] == [0.0] * 8
    assert [r.confident for r in out] == flags


@pytest.mark.parametrize("after, global_sure, hold, reported", [
    ({"A": 0.9, "B": 0.7}, False, True, [0.0, 0.0, 0.0]),   # the old place fits again: it takes over at once
    ({"A": 0.9, "B": 0.7}, False, False, [3.0, 3.0, 3.0]),  # not held: the guess stays
    ({"A": 0.9, "B": 0.7}, True, True, [3.0, 3.0, 3.0]),    # a confident answer elsewhere is not doubted
    ({"A": 0.3, "B": 0.9}, False, True, [3.0, 3.0, 3.0]),   # a kidnap: the old place fits worse, dropped
])
def test_a_track_lost_to_an_unsure_answer_elsewhere_is_held_as_a_rival(after, global_sure, hold, reported):
    """Frame 3: a ball rolls into the view and A's tracked score sags to 0.52 (below 0.6 × its
    recent 0.9, above ``lost_score``); the global search answers B, 3 m away, unsure."""
    scores = [{"A": 0.9, "B": 0.6}] * 3 + [{"A": 0.52, "B": 0.7}] + [after] * 3
    m = _FlaggedMatcher([("A", 0.9, True), ("B", 0.7, global_sure)], scores)
    tr, out = _standing(m, 7, recheck_every=None, hold_lost=hold)
    assert [r.x for r in out[:3]] == [0.0] * 3
    assert (out[3].mode, out[3].reason, out[3].x) == ("global", "score", 3.0)
    assert [r.x for r in out[4:]] == reported
    held = hold and not global_sure
    assert len(out[3].hypotheses) == (2 if held else 1)
    if after["A"] < after["B"]:
        assert len(out[-1].hypotheses) == 1  # the held place fell behind and was dropped


@pytest.mark.parametrize("hold, streak, modes, xs", [
    # held against the unsure answers for two frames, then the third is taken
    (2, False, ["global", "track", "track", "predict", "predict", "global"], [0.0] * 5 + [3.0]),
    (0, False, ["global", "track", "track", "global", "track", "track"], [0.0] * 3 + [3.0] * 3),  # never held
    # tracked fixes not confident: held once they tracked `hold` frames in a row (2), not before (3)
    (2, True, ["global", "track", "track", "predict", "predict", "global"], [0.0] * 5 + [3.0]),
    (3, True, ["global", "track", "track", "global", "track", "track"], [0.0] * 3 + [3.0] * 3),
])
def test_a_confident_track_is_held_against_unsure_answers_for_a_few_frames(hold, streak, modes, xs):
    """Frames 3–5: something unmapped near the camera (a cable) sinks A's tracked score to
    0.3, below lost_score; each global search answers B, 3 m off, unsure. A track whose last
    fix was confident (or that tracked ``hold`` frames in a row) reports the odometry's
    prediction for up to ``hold_confident_frames`` frames instead of the guess."""
    scores = [{"A": 0.9, "B": 0.6}] * 3 + [{"A": 0.3, "B": 0.7}] * 3
    m = _FlaggedMatcher([("A", 0.9, True)] + [("B", 0.7, False)] * 3, scores)
    if streak:  # tracked fixes not confident: only the streak of tracked frames counts
        m.run = lambda image, **kw: (lambda r: (LocateResult(r.x, r.y, r.heading_deg, r.score, r.evaluations,
                                                             confident=False), None))(
            _ScriptedMatcher.run(m, image, **kw)[0])
    tr, out = _standing(m, 6, recheck_every=None, hold_lost=False, hold_confident_frames=hold)
    assert [r.mode for r in out] == modes and [r.x for r in out] == xs
    held = [r for r in out if r.mode == "predict"]
    assert all(r.reason == "held" and r.confident is False for r in held)
    with pytest.raises(MapmatchError, match="hold_confident_frames"):
        Tracker(types.SimpleNamespace(matcher=m), hold_confident_frames=-1)


def test_relocalised_pose_waits_for_confirmation(loc, walk):
    """The kidnap at frame 10 moves the track: that result and the next two are flagged not
    confident (``confirm_frames = 3``), then the flag is the single-frame one again; with
    ``confirm_frames = 0`` the relocalised result keeps its own confidence."""
    poses, frames = walk
    res = _run(loc, poses, frames)
    assert res[10].mode == "global"
    assert [r.confident for r in res[10:13]] == [False, False, False]
    assert all(r.confident for r in res[13:16]), [r.confidence for r in res[13:16]]
    assert all(r.confident for r in res[1:10])  # a walk that never relocalised: no waiting
    plain = _run(loc, poses[:13], frames[:13], confirm_frames=0)
    # the relocalisation's own flag is the integrity model's (this frame sits near its
    # threshold): without confirm_frames it is that flag, and a confident one needs no wait
    at = loc.matcher.calibration.confident_at
    assert plain[10].mode == "global" and plain[10].confident == bool(plain[10].confidence >= at)
    if plain[10].confident:
        assert [r.confident for r in plain[10:13]] == [True, True, True]
    with pytest.raises(MapmatchError, match="confirm_frames"):
        Tracker(loc, confirm_frames=-1)


def test_a_rival_that_fits_only_a_little_better_does_not_take_over():
    """Two places that fit alike (one line in view): the place odometry followed stays
    reported unless the other runs ``takeover_margin`` ahead."""
    alike = [{"A": 0.9, "B": 0.6}] * 4 + [{"A": 0.9, "B": 0.915}] * 3
    out, _ = _scripted(alike, ("B", 0.95))
    assert [r.x for r in out] == [0.0] * 7
    assert all(r.confident is False for r in out[4:])  # contested all along
    eager, _ = _scripted(alike, ("B", 0.95), takeover_margin=0.0)
    assert eager[-1].x == 3.0


@pytest.mark.parametrize("recheck_sure, needs, rival", [
    (False, True, False),   # an unsure answer elsewhere (a lone line fits several places) proposes nothing
    (True, True, True),     # a confident one becomes a rival ...
    (False, False, True),   # ... and so does any, when the option is off
])
def test_only_a_confident_recheck_elsewhere_becomes_a_rival(recheck_sure, needs, rival):
    """The recheck of frame 4 answers B (3 m away) with a better score; B then keeps
    fitting better, so a rival B takes over, and no rival leaves the track at A."""
    m = _FlaggedMatcher([("A", 0.9, True), ("B", 0.95, recheck_sure)],
                        [{"A": 0.9, "B": 0.6}] * 4 + [{"A": 0.8, "B": 0.95}] * 4)
    tr, out = _standing(m, 8, recheck_every=4, rival_needs_confidence=needs)
    assert len(out[4].hypotheses) == (2 if rival else 1)
    assert out[-1].x == (3.0 if rival else 0.0)


@pytest.mark.parametrize("yields", [True, False])
def test_an_unsure_track_yields_at_once_to_a_confident_recheck(yields):
    """The start (A) was an unsure global fix; the recheck of frame 4 answers B confidently
    and better. With ``doubt_yields`` B is the pose from that frame on; without, B is a
    rival that has to build a lead while both fit alike, and A stays."""
    m = _FlaggedMatcher([("A", 0.9, False), ("B", 0.95, True)], [{"A": 0.9, "B": 0.9}] * 8)
    tr, out = _standing(m, 8, recheck_every=4, doubt_yields=yields)
    assert [r.x for r in out[:4]] == [0.0] * 4
    if yields:
        assert (out[4].x, out[4].mode, out[4].reason) == (3.0, "global", "recheck")
        assert [r.x for r in out[4:]] == [3.0] * 4
        assert [r.confident for r in out[4:7]] == [False] * 3  # a move: confirm_frames wait
    else:
        assert [r.x for r in out] == [0.0] * 8 and len(out[4].hypotheses) == 2


class _ConfidenceMatcher(_FlaggedMatcher):
    """The flagged matcher whose global answers carry a confidence: ``(place, score, confidence)``,
    flagged confident from 0.5 on, as the matcher's are."""

    def locate(self, image, *, heading_deg, rng=None):
        name, score, confidence = self.global_answers.pop(0)
        x, y = self.PLACES[name]
        return LocateResult(x, y, 0.0, score, 1000, confidence=confidence, confident=confidence >= 0.5)


@pytest.mark.parametrize("start, doubt_below, yields", [
    (0.6, 0.8, True),    # a barely confident start is a guess: a confident recheck elsewhere replaces it
    (0.6, 0.5, False),   # ... unless only unflagged answers are doubted
    (0.9, 0.8, False),   # a clearly confident start is not doubted
])
def test_a_barely_confident_start_is_doubted_below_doubt_below(start, doubt_below, yields):
    m = _ConfidenceMatcher([("A", 0.9, start), ("B", 0.95, 0.9)], [{"A": 0.9, "B": 0.9}] * 8)
    tr, out = _standing(m, 8, recheck_every=4, doubt_below=doubt_below)
    assert [r.x for r in out[:4]] == [0.0] * 4
    assert [r.confident for r in out[:4]] == [False] * 4 if yields else out[3].confident is True
    assert [r.x for r in out[4:]] == ([3.0] * 4 if yields else [0.0] * 4)
    assert (out[4].mode == "global") is yields
    for bad in (1.5, -0.1, float("nan"), "high"):
        with pytest.raises(MapmatchError, match="doubt_below"):
            Tracker(tr.locator, doubt_below=bad)


@pytest.mark.parametrize("b_fits, margin, taken", [
    (0.95, 0.1, True),    # an unsure answer that fits far better than the guess becomes a rival and takes over
    (0.95, None, False),  # ... not with the option off: an unsure search proposes no rival
    (0.82, 0.1, False),   # ... nor when it fits only a little better
])
def test_an_unsure_answer_that_fits_far_better_than_a_guess_becomes_a_rival(b_fits, margin, taken):
    """The start (A) was an unsure global fix and A fits 0.75 from frame 4 on; the recheck of
    frame 4 answers B, unsure too."""
    scores = [{"A": 0.9, "B": 0.6}] * 4 + [{"A": 0.75, "B": b_fits}] * 4
    m = _FlaggedMatcher([("A", 0.9, False), ("B", b_fits, False)], scores)
    tr, out = _standing(m, 8, recheck_every=4, doubt_rival_margin=margin)
    assert [r.x for r in out[:5]] == [0.0] * 5 and out[4].mode == "track"  # a rival, not a replacement
    assert len(out[4].hypotheses) == (2 if taken else 1)
    assert out[-1].x == (3.0 if taken else 0.0)
    for bad in (-0.1, float("inf"), "wide"):
        with pytest.raises(MapmatchError, match="doubt_rival_margin"):
            Tracker(tr.locator, doubt_rival_margin=bad)


class _TurningMatcher(_ScriptedMatcher):
    """Local fits that depend on the heading searched: place A fits (0.9) only within 20° of
    the frame's true heading (scripted per frame), B fits 0.92 from anywhere."""

    def __init__(self, global_answers, headings):
        super().__init__(global_answers, [{}] * len(headings))
        self.headings = headings

    def run(self, image, *, heading_deg, rng=None, record=False, box=None, optimiser=None, seeds=None,
            position_prior=None):
        x, y = np.asarray(seeds, float)[0]
        true = self.headings[int(image[0, 0, 0])]
        near_a = math.hypot(x, y) < 1.0
        ok = abs((float(heading_deg) - true + 180.0) % 360.0 - 180.0) < 20.0
        score = (0.9 if ok else 0.3) if near_a else 0.92
        return LocateResult(x, y, float(heading_deg), score, 10), None


@pytest.mark.parametrize("margin, stays", [(0.05, True), (None, False)])
def test_a_fall_relocalises_where_the_robot_stood(margin, stays):
    """At frame 3 the robot falls and gets up turned 90° (no odometry says so): the track's
    heading no longer fits, the global search answers B (3 m away, as good as A turned).
    The search around the lost track, heading from the compass, finds A turned: it wins."""
    headings = [0.0, 0.0, 0.0, 90.0, 90.0]
    m = _TurningMatcher([("A", 0.9), ("B", 0.92)], headings)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), symmetries=[], recheck_every=None, fall_margin=margin)
    out = [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=headings[i],
                   odometry=None if i == 0 else (0.0, 0.0, 0.0)) for i in range(5)]
    assert [r.x for r in out[:3]] == [0.0] * 3
    assert out[3].mode == "global" and out[3].reason in ("score", "heading")
    assert out[3].x == (0.0 if stays else 3.0)
    if stays:
        assert abs(out[3].heading_deg - 90.0) < 1e-9 and out[4].x == 0.0 and out[4].mode == "track"
    with pytest.raises(MapmatchError, match="fall_margin"):
        Tracker(Loc(), fall_margin="wide")


class _FlaggedTurningMatcher(_TurningMatcher):
    """:class:`_TurningMatcher` whose global answers carry a confidence flag."""

    locate = _FlaggedMatcher.locate


@pytest.mark.parametrize("start_sure, guess_no_fall, x", [(True, True, 0.0), (False, True, 3.0), (False, False, 0.0)])
def test_the_fall_search_trusts_only_a_track_that_was_no_guess(start_sure, guess_no_fall, x):
    """The fall of the test above, on a track that an unsure global search started: where
    the robot stood was itself a guess, so the search around it does not outrank the global
    answer (``guess_no_fall``); a track from a confident start keeps the fall search."""
    headings = [0.0, 0.0, 0.0, 90.0, 90.0]
    m = _FlaggedTurningMatcher([("A", 0.9, start_sure), ("B", 0.92, False)], headings)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), symmetries=[], recheck_every=50, fall_margin=0.05, guess_no_fall=guess_no_fall)
    out = [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=headings[i],
                   odometry=None if i == 0 else (0.0, 0.0, 0.0)) for i in range(4)]
    assert [r.x for r in out[:3]] == [0.0] * 3
    assert out[3].mode == "global" and out[3].x == x


class _RelocatingMatcher(_FlaggedMatcher):
    """:class:`_FlaggedMatcher` whose fall search (a box search without the odometry prior)
    stays where it started and fits ``near[frame]``."""

    def __init__(self, global_answers, local_scores, near):
        super().__init__(global_answers, local_scores)
        self.near = near

    def run(self, image, **kw):
        if kw.get("position_prior") is not None:
            return super().run(image, **kw)
        x, y = np.asarray(kw["seeds"], float)[0]
        return LocateResult(x, y, float(kw["heading_deg"]), self.near[int(image[0, 0, 0])], 10, confident=True), None


@pytest.mark.parametrize("guess_no_fall, x", [(True, 0.0), (False, 3.0)])
def test_the_fall_search_skips_a_relocalisation_not_yet_confirmed(guess_no_fall, x):
    """Frame 3 loses the track at A; a confident global search moves it to B (3 m away).
    Frame 4 loses B too and the global search answers A (0.95). Where the robot stood at
    B is one frame's answer, not yet confirmed (``confirm_frames``): the fall search around
    it (0.93, within ``fall_margin``) does not outrank the global answer (seed 0's kidnap at
    frame 1738 without an attitude sensor)."""
    local = [{"A": 0.9, "B": 0.5}] * 3 + [{"A": 0.3, "B": 0.5}, {"A": 0.5, "B": 0.3}]
    m = _RelocatingMatcher([("A", 0.9, True), ("B", 0.95, True), ("A", 0.95, True)], local, [0.0, 0.0, 0.0, 0.5, 0.93])
    _, out = _standing(m, 5, recheck_every=None, fall_margin=0.1, guess_no_fall=guess_no_fall)
    assert [(r.mode, r.x) for r in out[:4]] == [("global", 0.0), ("track", 0.0), ("track", 0.0), ("global", 3.0)]
    assert out[4].mode == "global" and out[4].reason == "score" and out[4].x == x


@pytest.mark.parametrize("every, evaluations", [(1, [1010, 1010, 1010, 10]), (None, [10, 10, 10, 10])])
def test_a_relocalisation_is_rechecked_every_frame_until_confirmed(every, evaluations):
    """Frame 3 loses the track at A and a global search moves it to B: the three results
    that wait for confirmation (``confirm_frames``) each run a recheck (1000 evaluations)
    with ``recheck_unconfirmed=1``; after them the rechecks are ``recheck_every`` apart."""
    local = [{"A": 0.9, "B": 0.5}] * 3 + [{"A": 0.3, "B": 0.9}] * 5
    m = _FlaggedMatcher([("A", 0.9, True), ("B", 0.95, True)] + [("B", 0.9, True)] * 3, local)
    _, out = _standing(m, 8, recheck_every=50, recheck_unconfirmed=every)
    assert [r.x for r in out] == [0.0] * 3 + [3.0] * 5
    assert [r.evaluations for r in out[4:]] == evaluations
    assert len(m.global_answers) == (0 if every else 3)
    with pytest.raises(MapmatchError, match="recheck_unconfirmed"):
        Tracker(types.SimpleNamespace(matcher=m), symmetries=[], recheck_unconfirmed=0)


class _SlidingMatcher(_ScriptedMatcher):
    """The fall search (a box search without the odometry prior) ends ``shift`` metres along
    +x from where it started, fitting 0.93."""

    def __init__(self, global_answers, local_scores, shift):
        super().__init__(global_answers, local_scores)
        self.shift = shift

    def run(self, image, *, heading_deg, rng=None, record=False, box=None, optimiser=None, seeds=None,
            position_prior=None):
        if position_prior is not None:
            return super().run(image, heading_deg=heading_deg, box=box, optimiser=optimiser, seeds=seeds,
                               position_prior=position_prior)
        x, y = np.asarray(seeds, float)[0]
        return LocateResult(x + self.shift, y, float(heading_deg), 0.93, 10), None


@pytest.mark.parametrize("shift, x", [(0.3, 0.3), (0.8, 3.0)])
def test_the_fall_search_wins_only_inside_its_box(shift, x):
    """Frame 3 loses the track at A (0.3); the global search answers B (0.95). The fall
    search fits 0.93, within ``fall_margin`` of it: it wins if it stayed within ``box_m``
    (0.6 m) of the track, not when its polish slid 0.8 m away (seed 9's kidnap at frame 1517)."""
    m = _SlidingMatcher([("A", 0.9), ("B", 0.95)], [{"A": 0.9, "B": 0.5}] * 3 + [{"A": 0.3, "B": 0.5}], shift)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), symmetries=[], recheck_every=None, fall_margin=0.1, box_m=0.6)
    out = [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
           for i in range(4)]
    assert [r.mode for r in out] == ["global", "track", "track", "global"] and out[3].reason == "score"
    assert out[3].x == pytest.approx(x)


@pytest.mark.parametrize("frames, lost", [(2, True), (0, False)])
def test_a_compass_far_from_every_hypothesis_ends_the_track(frames, lost):
    """From frame 4 the compass reads 120° against the track's 0° (more than 3 σ = 90°):
    on the second such frame the track is lost (reason "compass"); the search around it
    takes the compass heading (the view fits A turned as well as it did)."""
    m = _ScriptedMatcher([("A", 0.9), ("B", 0.9)], [{"A": 0.9, "B": 0.9}] * 7)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), symmetries=[], recheck_every=None, compass_sigma_deg=30.0, compass_lost_frames=frames)
    compass = [0.0] * 4 + [120.0] * 3
    out = [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=c, odometry=None if i == 0 else (0.0, 0.0, 0.0))
           for i, c in enumerate(compass)]
    assert out[4].mode == "track"  # one reading off: not yet
    if lost:
        assert (out[5].mode, out[5].reason, out[5].x) == ("global", "compass", 0.0)
        assert abs(out[5].heading_deg - 120.0) < 1e-9 and out[6].mode == "track"
    else:
        assert all(r.mode == "track" and r.heading_deg == 0.0 for r in out[1:])
    with pytest.raises(MapmatchError, match="compass_lost_frames"):
        Tracker(Loc(), compass_lost_frames=-1)


@pytest.mark.parametrize("gap_s, turned", [(1.0, True), (None, False)])
def test_a_gap_in_time_takes_the_heading_from_the_compass(gap_s, turned):
    """A fall: 5 s pass between frames 2 and 3, and the robot gets up turned 60° where it
    stood; the view fits A at any heading and the compass (60°) is within its 3 σ of the
    track, so only the gap tells. The frame is searched as for a lost track: the search
    around it, heading from the compass, answers A turned."""
    m = _ScriptedMatcher([("A", 0.9), ("A", 0.9)], [{"A": 0.9, "B": 0.5}] * 5)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), symmetries=[], recheck_every=None, compass_sigma_deg=30.0, gap_s=gap_s)
    compass, times = [0.0, 0.0, 0.0, 60.0, 60.0], [0.0, 0.1, 0.2, 5.2, 5.3]
    out = [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=c, odometry=None if i == 0 else (0.0, 0.0, 0.0),
                   timestamp=t) for i, (c, t) in enumerate(zip(compass, times))]
    assert [r.mode for r in out[:3]] == ["global", "track", "track"]
    if turned:
        assert (out[3].mode, out[3].reason, out[3].x) == ("global", "gap", 0.0)
        assert out[3].heading_deg == 60.0 and out[4].mode == "track" and out[4].heading_deg == 60.0
    else:
        assert all(r.mode == "track" and r.heading_deg == 0.0 for r in out[1:])


def test_a_gap_without_features_dead_reckons_with_the_compass_heading(loc, walk):
    """A fall onto a view of the stands: the track's position, the compass heading (and
    its twin, 180° about the centre, until the compass tells them apart)."""
    poses, frames = walk
    blank = np.zeros((480, 640, 3), np.uint8)
    for gap_s, t, expect in [(1.0, 4.0, 75.0), (1.0, -1.0, 75.0), (None, 4.0, None), (1.0, 0.5, None)]:
        tr = Tracker(loc, rng=2, gap_s=gap_s)
        first = tr.step(frames[0], heading_deg=poses[0][2], timestamp=0.0)
        r = tr.step(blank, heading_deg=75.0, odometry=(0.0, 0.0, 0.0), timestamp=t)
        assert (r.mode, r.reason) == ("predict", "no-features")
        assert (r.x, r.y) == (first.x, first.y)
        assert r.heading_deg == pytest.approx(first.heading_deg if expect is None else expect, abs=1e-9)
        if expect is not None:
            assert [round(h.heading_deg, 9) for h in r.hypotheses] == [75.0, -105.0]
            assert (r.hypotheses[1].x, r.hypotheses[1].y) == pytest.approx((-first.x, -first.y))
    with pytest.raises(MapmatchError, match="timestamp"):
        tr.step(frames[1], heading_deg=0.0, timestamp="noon")
    with pytest.raises(MapmatchError, match="gap_s"):
        Tracker(loc, gap_s=0.0)


@pytest.mark.parametrize("floor, moved", [(0.7, True), (None, False)])
def test_an_unsure_guess_that_fits_poorly_is_dropped_sooner(floor, moved):
    """An unsure start at A; from frame 2 A fits only 0.65 (above ``lost_score`` and the
    drop rule): with ``doubtful_lost_score`` 0.7 the guess is lost and the new global
    search answers B, confidently."""
    m = _FlaggedMatcher([("A", 0.9, False), ("B", 0.95, True)], [{"A": 0.9, "B": 0.95}] * 2
                        + [{"A": 0.65, "B": 0.95}] * 3)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), symmetries=[], recheck_every=50, recheck_unconfirmed=None,  # no recheck in 5 frames
                 doubtful_lost_score=floor)
    out = [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
           for i in range(5)]
    assert [r.x for r in out[:2]] == [0.0, 0.0]
    if moved:
        assert (out[2].mode, out[2].reason, out[2].x) == ("global", "score", 3.0) and out[4].x == 3.0
    else:
        assert [r.x for r in out] == [0.0] * 5


class _StallingMatcher(_FakeMatcher):
    """A matcher with a polish that fits (0.95, finding 1.2° of tilt) from frame 2 on only
    when started with more than 1° of tilt; from less it stalls where it started (0.1).
    Global searches answer A (x = 0) first, then B (x = 3)."""

    capabilities = Capabilities(search_box=True, seeds=True, position_prior=True, observe=True, tracking_look=True,
                                carry_attitude=True, attitude_reading=True, polish=True)

    def __init__(self):
        self.answers, self.starts = [0.0, 3.0, 3.0], []

    def observe(self, image, *, attitude=None, tracking=False, attitude_reading=None):
        return types.SimpleNamespace(attitude=attitude or (0.0, 0.0), reading=None, frame=int(image[0, 0, 0]))

    def run(self, image, *, heading_deg, rng=None, observed=None, box=None, optimiser=None, seeds=None,
            position_prior=None, record=False):
        return LocateResult(self.answers.pop(0), 0.0, 0.0, 0.9, 1000, confident=True), None

    def polish(self, image, *, pose, attitude=None, position_prior=None, observed=None):
        self.starts.append((observed.frame, attitude))
        good = observed.frame < 2 or (attitude is not None and attitude[0] > 1.0)
        found = AttitudeCorrection(1.2 if good else float(attitude[0]), 0.0)
        return LocateResult(*pose, 0.95 if good else 0.1, 10, confident=True, attitude=found)


@pytest.mark.parametrize("retry, x", [(1.5, 0.0), (None, 3.0)])
def test_a_stalled_polish_is_retried_from_other_attitudes_before_the_track_is_lost(retry, x):
    """Frame 2's polish from the carried attitude (0.8 × 1.2° of tilt) stalls, and so does
    the wide one: without ``attitude_retry_deg`` the track is lost and the global search
    answers B. With it, the polish from 1.5° more tilt fits, and the track holds at A."""
    m = _StallingMatcher()
    tr = Tracker(types.SimpleNamespace(matcher=m), symmetries=[], recheck_every=None, attitude_retry_deg=retry)
    out = [tr.step(np.full((2, 2, 3), i, np.uint8), heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
           for i in range(3)]
    assert [r.mode for r in out[:2]] == ["global", "track"] and out[2].x == x
    frame2 = [a for f, a in m.starts if f == 2]
    if retry:
        assert out[2].mode == "track" and out[2].score == 0.95
        expected = [(0.96, 0.0), (0.96, 0.0), (2.46, 0.0), (-0.54, 0.0), (0.96, 1.5), (0.96, -1.5)]
        np.testing.assert_allclose(np.array(frame2, float), expected, atol=1e-9)
    else:
        assert (out[2].mode, out[2].reason) == ("global", "score") and len(frame2) == 2
    for bad in (0.0, -1.0, float("nan"), "wide"):
        with pytest.raises(MapmatchError, match="attitude_retry_deg"):
            Tracker(types.SimpleNamespace(matcher=m), symmetries=[], attitude_retry_deg=bad)


def test_fusion_is_the_kalman_update_and_odometry_holds_the_flat_direction():
    """Prediction (0, 0, 10°) with σ = (1 cm, 1 cm, 1°); the fix (2 cm, 50 cm, 12°) is sure
    in x (1 cm), says nothing in y (1 m: a line along y) and has σ 1° in heading."""
    x, P = kalman.update(np.array([0.0, 0.0, 10.0]), np.diag([1e-4, 1e-4, 1.0]), np.array([0.02, 0.5, 12.0]),
                         np.diag([1e-4, 1.0, 1.0]))
    assert x[0] == pytest.approx(0.01)                    # equal weights: half-way
    assert x[1] == pytest.approx(0.5 * 1e-4 / 1.0001)     # odometry holds y
    assert x[2] == pytest.approx(11.0)
    assert np.allclose(np.diag(P), [5e-5, 1e-4 / 1.0001, 0.5]) and np.allclose(P, P.T)
    # headings across ±180° fuse the short way round
    x, _ = kalman.update(np.array([0.0, 0.0, 179.0]), np.diag([1e-4, 1e-4, 1.0]), np.array([0.0, 0.0, -179.0]),
                         np.diag([1e-4, 1e-4, 1.0]))
    assert abs(abs(x[2]) - 180.0) < 1e-9
    # no covariance to weigh: the fix as it is
    x, P = kalman.update(np.array([0.0, 0.0, 0.0]), None, np.array([0.3, 0.2, 5.0]), np.diag([1e-4, 1e-4, 1.0]))
    assert np.allclose(x, [0.3, 0.2, 5.0]) and np.allclose(P, np.diag([1e-4, 1e-4, 1.0]))


def test_fusion_takes_the_fix_when_the_update_would_overshoot_it():
    """A prediction whose y is sure to 1 cm and correlated with x (a view along the line at
    y = 1.4); the fix lies 15 cm along y. The Kalman update would move x by 1.4 m, ten
    times as far as the fix is: an extrapolation of a correlation the prediction learned
    from earlier fixes. The fix is taken instead."""
    P = np.array([[0.0979, 0.0023, -0.0454], [0.0023, 1e-4, -0.0009], [-0.0454, -0.0009, 0.3666]])
    R = np.diag([7.0, 1e-4, 0.2591])
    z, x0 = np.array([-1.913, 1.558, 93.37]), np.array([-1.912, 1.412, 94.296])
    K = np.linalg.solve(P + R, P).T
    assert math.hypot(*(K @ (z - x0))[:2]) > 1.0  # the plain update's step
    x, Pn = kalman.update(x0, P.copy(), z, R)
    assert np.allclose(x, z) and np.allclose(Pn, R)
    # without the correlation the update stays short of the fix, and is kept
    x, _ = kalman.update(x0, np.diag(np.diag(P)), z, R)
    assert x[1] == pytest.approx(1.412 + 0.146 * 0.5, abs=1e-3) and x[0] == pytest.approx(-1.912, abs=1e-3)


def test_odometry_noise_grows_with_the_motion(loc):
    q = kalman.motion_noise((0.06, 0.08, -10.0), (0.005, 0.15, 0.5, 0.1))  # 10 cm, 10° turned
    assert np.allclose(np.diag(q), [0.02 ** 2, 0.02 ** 2, 1.5 ** 2]) and np.count_nonzero(q - np.diag(np.diag(q))) == 0
    assert np.allclose(np.diag(kalman.motion_noise(None, (0.005, 0.15, 0.5, 0.1))), [0.005 ** 2, 0.005 ** 2, 0.25])
    for bad in ((0.1, 0.1, 0.1), (0.1, -0.1, 0.1, 0.1), "x", (0.1, float("nan"), 0.1, 0.1)):
        with pytest.raises(MapmatchError, match="odometry_sigma"):
            Tracker(loc, odometry_sigma=bad)


class _OffMapMatcher(_FakeMatcher):
    """Place A at the origin; a box search with no prior (the search around a lost track)
    off the map raises, as the real matcher does."""

    capabilities = Capabilities(search_box=True, seeds=True, position_prior=True)

    def locate(self, image, *, heading_deg, rng=None):
        return LocateResult(0.0, 0.0, 0.0, 0.9, 1000)

    def run(self, image, *, heading_deg, rng=None, record=False, box=None, optimiser=None, seeds=None,
            position_prior=None):
        x, y = np.asarray(seeds, float)[0]
        if x > 10.0 and position_prior is None:
            raise MapmatchError("search box does not overlap the map's search bounds")
        return LocateResult(x, y, float(heading_deg), 0.9 if x < 10.0 else 0.1, 10), None


def test_a_lost_track_off_the_map_still_relocalises():
    """Odometry (a camera allowed to move that fast) carried the track 20 m off the map; its
    fit fails, and the search around where it was has nothing to look at: the global
    answer stands (no error every frame)."""

    class Loc:
        matcher = _OffMapMatcher()

    tr = Tracker(Loc(), symmetries=[], recheck_every=None, max_speed_mps=1000.0)
    tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=0.0)
    r = tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=0.0, odometry=(20.0, 0.0, 0.0))
    assert (r.mode, r.reason, r.x, r.y) == ("global", "score", 0.0, 0.0)


def test_an_odometry_reading_no_camera_could_make_is_rejected():
    """A 20 m jump in one frame from a camera that moves at most 1 m/s: the reading is an
    outlier; the frame is predicted without it and the track holds where it was."""

    class Loc:
        matcher = _OffMapMatcher()

    tr = Tracker(Loc(), symmetries=[], recheck_every=None, max_speed_mps=1.0)
    tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=0.0)
    r = tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=0.0, odometry=(20.0, 0.0, 0.0))
    assert (r.mode, r.x, r.y, r.odometry_rejected) == ("track", 0.0, 0.0, True)
    r = tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=0.0, odometry=(0.05, 0.0, 0.0))
    assert r.mode == "track" and not r.odometry_rejected


@pytest.mark.parametrize("start, half", [("own_half", -1), ("opponent_half", 1), ((-1.4, 0.9, -25.0), -1),
                                         ((1.4, -0.9, 155.0), 1)])
def test_without_a_compass_the_start_region_picks_the_twin(loc, walk, start, half):
    """The walk starts at (−1.5, 0.8) in the own half; its twin (1.5, −0.8) is in the other.
    No compass at all: the start region (a half, or a start pose) decides which is tracked."""
    poses, frames = walk
    gen = np.random.default_rng(4)
    tr = Tracker(loc, rng=4, start=start)
    for i in range(6):
        odo = None if i == 0 else _noisy(gen, STEP)
        r = tr.step(frames[i], heading_deg=None, odometry=odo)
        want = poses[i] if half < 0 else np.array([-poses[i][0], -poses[i][1], poses[i][2] + 180.0])
        assert _err(r, want) < 0.3 and abs(float(np.degrees(np.angle(np.exp(1j * np.radians(r.heading_deg - want[2])))))) < 10
        assert r.x * half > 0


def test_bad_start_regions_are_refused(loc):
    for bad in ("left", (1.0, 2.0), (2.0, 1.0, 0.0, 1.0), ("a", 1, 2)):
        with pytest.raises(MapmatchError, match="start region"):
            Tracker(loc, start=bad)


def test_without_a_compass_a_relocalisation_keeps_no_twin_turned_half_round(loc, walk):
    """The first frame has a compass, the others none; a gap in the timestamps sends frame 5
    to a global search at the track's own heading. Its twin under the field's half turn faces
    the other way from the heading the odometry carried: it is not kept (it could take the
    track over on noise later), and the walk goes on right."""
    poses, frames = walk
    gen = np.random.default_rng(2)
    tr = Tracker(loc, rng=2)
    for i in range(9):
        odo = None if i == 0 else _noisy(gen, STEP)
        r = tr.step(frames[i], heading_deg=poses[0][2] if i == 0 else None, odometry=odo,
                    timestamp=0.1 * i + (3.0 if i >= 5 else 0.0))
        assert _err(r, poses[i]) < 0.3, (i, r.x, r.y)
        if i == 5:
            assert r.mode == "global" and r.reason == "gap"
        if i >= 5:
            assert all(abs((h.heading_deg - poses[i][2] + 180) % 360 - 180) < 90 for h in tr.hypotheses)


def _run_blind(loc, poses, frames, n, **opts):
    """The walk's first ``n`` frames without odometry."""
    tr = Tracker(loc, rng=5, **opts)
    return [tr.step(frames[i], heading_deg=poses[i][2], timestamp=0.1 * i) for i in range(n)]


def test_without_odometry_the_constant_velocity_model_predicts_the_walk(loc, walk):
    """15 cm and 3° a frame: the last fixes' motion predicts the next pose; without the
    model the prediction stays where the last fix was, a step behind."""
    poses, frames = walk
    still = _run_blind(loc, poses, frames, 8, constant_velocity=False)
    moving = _run_blind(loc, poses, frames, 8, constant_velocity=True)
    for runs in (still, moving):
        assert all(r.mode == "track" for r in runs[1:]) and max(_err(r, p) for r, p in zip(runs, poses)) < 0.1
    lag = [math.hypot(r.predicted.x - p[0], r.predicted.y - p[1]) for r, p in zip(still[3:], poses[3:])]
    ahead = [math.hypot(r.predicted.x - p[0], r.predicted.y - p[1]) for r, p in zip(moving[3:], poses[3:])]
    assert min(lag) > 0.1 and max(ahead) < 0.05, (lag, ahead)
    with pytest.raises(MapmatchError, match="constant_velocity"):
        Tracker(loc, constant_velocity="yes")


def test_a_tracked_answer_is_confident_only_where_its_covariance_says_it_is_near(loc, walk):
    poses, frames = walk
    # (without the constant-velocity model, which moves on only from confident fixes)
    plain = _run_blind(loc, poses, frames, 4, confident_within_m=None, constant_velocity=False)
    strict = _run_blind(loc, poses, frames, 4, confident_within_m=0.001, constant_velocity=False)  # 1 mm: none
    assert all(r.confident for r in plain[1:])
    for a, b in zip(plain[1:], strict[1:]):
        assert (a.x, a.y) == (b.x, b.y) and not b.confident and b.confidence < 0.01 * a.confidence
    for bad in (0.0, -1.0, "far"):
        with pytest.raises(MapmatchError, match="confident_within_m"):
            Tracker(loc, confident_within_m=bad)


def _judged_alone(loc, confidence, sigma_m=0.01):
    """``loc`` whose polished fixes say they would be ``confidence`` confident alone, their
    covariance with the camera known to its priors alone ``sigma_m`` wide."""
    import copy
    from dataclasses import replace

    class Alone(type(loc.matcher)):
        def polish(self, image, **kw):
            r = super().polish(image, **kw)
            return replace(r, extra={**r.extra, "confidence_alone": confidence, "confident_alone": confidence >= 0.8,
                                     "covariance_alone": np.diag([sigma_m ** 2, sigma_m ** 2, 1.0])})

    out = copy.copy(loc)
    out.matcher = copy.copy(loc.matcher)
    out.matcher.__class__ = Alone
    return out


def test_a_frame_without_odometry_is_reported_as_sure_as_it_would_be_alone(loc, walk):
    """Without odometry only the frame says where the camera is: a fix that the integrity
    model would not call confident as a single frame's answer (``extra["confident_alone"]``)
    is not reported confident, and its confidence is at most that one's, while the track
    (its poses and covariance) is the same; with odometry the prediction vouches for it."""
    poses, frames = walk
    unsure = _judged_alone(loc, 0.3)
    off = _run_blind(unsure, poses, frames, 5, unaided_alone=False)
    on = _run_blind(unsure, poses, frames, 5, unaided_alone=True)
    assert sum(r.confident for r in off[1:]) >= 3
    for a, b in zip(off[1:], on[1:]):
        assert b.mode == "track" and (a.x, a.y, a.heading_deg) == (b.x, b.y, b.heading_deg)
        assert np.array_equal(a.covariance, b.covariance)
        assert not b.confident and b.confidence <= 0.3
    tr = Tracker(unsure, rng=5, unaided_alone=True)
    aided = [tr.step(frames[i], heading_deg=poses[i][2], odometry=None if i == 0 else STEP, timestamp=0.1 * i)
             for i in range(5)]
    assert all(r.confident for r in aided[1:])
    sure = _run_blind(_judged_alone(loc, 0.95), poses, frames, 5, unaided_alone=True)
    assert [r.confident for r in sure] == [r.confident for r in off]
    # sure of its fit, but a tilt within the camera's prior would move it 20 cm (1-σ): not
    # within 30 cm with 90 % chance
    loose = _run_blind(_judged_alone(loc, 0.95, sigma_m=0.2), poses, frames, 5, unaided_alone=True)
    assert not any(r.confident for r in loose[1:]) and max(r.confidence for r in loose[1:]) < 0.7
    with pytest.raises(MapmatchError, match="unaided_alone"):
        Tracker(loc, unaided_alone="yes")


def test_a_frame_without_odometry_is_bounded_as_its_view_alone_is(loc, walk):
    """A confident frame without odometry has a protection radius of at least
    ``unaided_protection_k`` σ of its fix's covariance with the camera known to its priors
    alone: the track's own covariance, narrowed by the fixes before, bounds nothing the
    frame's view cannot; the poses and the flags are the same."""
    poses, frames = walk
    sure = _judged_alone(loc, 0.95, sigma_m=0.12)
    plain = _run_blind(sure, poses, frames, 5, unaided_alone=True)
    bounded = _run_blind(sure, poses, frames, 5, unaided_alone=True, unaided_protection_k=4.0)
    assert sum(r.confident for r in plain[1:]) >= 3
    for a, b in zip(plain[1:], bounded[1:]):
        assert (a.x, a.y, a.heading_deg, a.confident) == (b.x, b.y, b.heading_deg, b.confident)
        if a.confident:
            assert b.protection_radius_m == pytest.approx(max(a.protection_radius_m, 4.0 * 0.12))
        else:  # not confident: the map's diagonal either way
            assert b.protection_radius_m == a.protection_radius_m
    with pytest.raises(MapmatchError, match="unaided_protection_k"):
        Tracker(loc, unaided_protection_k=0.5)


def test_the_tracker_asks_for_the_single_frame_verdict_only_without_odometry(walk):
    """The verdict costs a polish about a millisecond: the tracker asks for it
    (``polish(alone=True)``) on the frames it reads it on, those without odometry, and the
    fixes of frames with odometry come without it; the track is the same either way."""
    import copy

    from mapmatch import Locator

    poses, frames = walk
    loc = Locator("soccer_field")
    asked: list[tuple[int, bool]] = []
    frame = [0]

    class Asked(type(loc.matcher)):
        def polish(self, image, **kw):
            asked.append((frame[0], kw["alone"]))
            return super().polish(image, **kw)

    spy = copy.copy(loc)
    spy.matcher = copy.copy(loc.matcher)
    spy.matcher.__class__ = Asked
    runs = []
    for tracker_loc in (spy, loc):
        tr, out = Tracker(tracker_loc, rng=5), []
        for i in range(8):
            frame[0] = i
            odo = None if i in (0, 5, 6) else STEP
            out.append(tr.step(frames[i], heading_deg=poses[i][2], odometry=odo, timestamp=0.1 * i))
        runs.append(out)
    by_frame = {i: {a for f, a in asked if f == i} for i in range(1, 8)}
    assert by_frame == {1: {False}, 2: {False}, 3: {False}, 4: {False}, 5: {True}, 6: {True}, 7: {False}}
    for a, b in zip(*runs):
        assert (a.x, a.y, a.heading_deg, a.confident) == (b.x, b.y, b.heading_deg, b.confident)
    assert all(r.mode == "track" for r in runs[0][1:])
    assert "covariance_alone" in runs[0][5].extra and "covariance_alone" not in runs[0][4].extra


def test_a_polished_fix_says_how_sure_it_would_be_alone(loc):
    """The polish of the true pose explains its view and would be a confident single-frame
    answer; polished from 1.5 m along the field and 20° off it settles where it explains
    little, and would not be. Facing the touch line 2.5 m ahead, the view fits as well as a
    near one, but a tilt error δ would move that line by (d² + h²)/h · δ (29 cm for the
    polish's prior 1.5°): with the camera known to its prior alone the fix is unsure across
    the line, not within 30 cm with 90 % chance."""
    from mapmatch.uncertainty import within_probability

    cam, m = loc.camera, loc.matcher.for_tracking(heading_gate_deg=30.0)
    judge = loc.matcher.calibration.integrity.confidence

    def polished(truth, start):
        return m.polish(render(cam, x=truth[0], y=truth[1], heading_deg=truth[2], rng=4), pose=start)

    pose = (-1.0, 0.5, 30.0)
    right = polished(pose, pose)
    assert right.extra["confident_alone"] and right.extra["confidence_alone"] == pytest.approx(judge(right.evidence))
    assert within_probability(right.extra["covariance_alone"], 0.3) > 0.9
    wrong = polished(pose, (pose[0] + 1.5, pose[1], pose[2] + 20.0))
    assert math.hypot(wrong.x - pose[0], wrong.y - pose[1]) > 0.5
    assert not wrong.extra["confident_alone"] and wrong.extra["confidence_alone"] < 0.5
    far = polished((2.0, 0.5, 90.0), (2.0, 0.5, 90.0))
    assert math.hypot(far.x - 2.0, far.y - 0.5) < 0.02 and far.extra["confident_alone"]
    cov = np.asarray(far.extra["covariance_alone"])[:2, :2]
    w, v = np.linalg.eigh(cov)
    assert abs(v[1, 1]) > 0.9  # the unsure axis runs across the touch line (y)
    assert math.sqrt(w[1]) > 0.1 and within_probability(cov, 0.3) < 0.9
    held = np.asarray(far.covariance)[:2, :2]
    assert math.sqrt(np.linalg.eigvalsh(held).max()) < 0.05  # the fix's own covariance holds the camera

def test_a_poor_tracked_fix_is_polished_again_on_the_full_look(loc):
    """Frames 64–69 of the integrity bench's seed-3 match, odometry exact: at frame 68 the
    half-size tracking look, polished from the attitude carried from the last fix, ends
    25 cm off at score 0.87 (the far lines pay for a degree of tilt with a shift); polished
    again on the full look, levelled afresh (``full_look_below``), it ends within 2 cm."""
    from mapmatch_soccer_field.bench.config import BenchConfig
    from mapmatch_soccer_field.bench.frames import FrameWorker, make_match

    cfg = BenchConfig(frames=70, seed=3, track=True, kidnaps=0)
    match = make_match(cfg)
    worker = FrameWorker(cfg, locate=False)
    poses = [(f.x, f.y, f.heading_deg) for f in match[64:70]]
    frames = [worker.render(f) for f in match[64:70]]

    def errors(**opts):
        tr = Tracker(loc, rng=0, **opts)
        out = []
        for i, (f, p) in enumerate(zip(match[64:70], poses)):
            odo = None if i == 0 else kalman.relative_motion(poses[i - 1], p)
            out.append(_err(tr.step(frames[i], heading_deg=f.prior_deg, odometry=odo, rng=i), p))
        return out

    # (without the soccer tracker's innovation gate, which sets that fix aside by itself)
    assert max(errors(full_look_below=None, innovation_sigmas=None)[4:]) > 0.1
    assert max(errors(full_look_below=0.9)) < 0.03
    with pytest.raises(MapmatchError, match="full_look_below"):
        Tracker(loc, full_look_below=1.5)


def test_the_posterior_covariance_reported_is_no_wider_than_the_fix(loc, walk):
    """Fused with the prediction, a tracked frame knows at least what its fix knows."""
    poses, frames = walk
    # (the update weighing each fix as its covariance says: fix_noise_scale 1)
    fix = _run(loc, poses[:6], frames[:6], report_posterior=False, confident_within_m=None, fix_noise_scale=1.0)
    post = _run(loc, poses[:6], frames[:6], report_posterior=True, confident_within_m=None, fix_noise_scale=1.0)
    for a, b in zip(fix[1:], post[1:]):
        assert (a.x, a.y, a.heading_deg) == (b.x, b.y, b.heading_deg) and b.mode == "track"
        gap = np.linalg.eigvalsh(np.asarray(a.covariance) - np.asarray(b.covariance))
        assert gap.min() > -1e-12 and not np.allclose(a.covariance, b.covariance)


def test_fix_noise_scale_weighs_the_fixes_in_the_update(loc, walk):
    """A fix worth nothing (its covariance a million times wider) leaves the track on the
    odometry's prediction; at 1 the update moves the track onto the fix."""
    poses, frames = walk
    deaf = _run(loc, poses[:5], frames[:5], fix_noise_scale=1e6)
    for r in deaf[1:]:
        assert r.mode == "track" and math.hypot(r.x - r.predicted.x, r.y - r.predicted.y) < 2e-3
    heard = _run(loc, poses[:5], frames[:5], fix_noise_scale=1.0)
    assert max(math.hypot(r.x - r.predicted.x, r.y - r.predicted.y) for r in heard[1:]) > 0.01
    with pytest.raises(MapmatchError, match="fix_noise_scale"):
        Tracker(loc, fix_noise_scale=0.0)


class _ExtentMatcher(_FlaggedMatcher):
    """The flagged matcher whose global answers also say how much ground their view spans:
    ``(place, score, confident, view_extent_m)``."""

    def locate(self, image, *, heading_deg, rng=None):
        name, score, confident, extent = self.global_answers.pop(0)
        x, y = self.PLACES[name]
        return LocateResult(x, y, 0.0, score, 1000, confident=confident, extra={"view_extent_m": extent})


@pytest.mark.parametrize("recheck_extent, sure_extent, flags", [
    (0.8, 1.5, [False] * 8),               # another look at the same 0.8 m of paint confirms nothing
    (4.0, 1.5, [False] * 4 + [True] * 4),  # a sure recheck (a view of 4 m) near the track confirms it
    (0.8, None, [True] * 8),               # without sure_extent_m the matcher's flag is taken as it is
])
def test_a_start_from_a_view_too_small_to_be_sure_stays_unconfident(recheck_extent, sure_extent, flags):
    """The start's global answer is flagged confident but its view spans 0.8 m (a bottom
    camera's); the recheck of frame 4 answers the same place."""
    m = _ExtentMatcher([("A", 0.95, True, 0.8), ("A", 0.95, True, recheck_extent)], [{"A": 0.9, "B": 0.6}] * 8)
    tr, out = _standing(m, 8, recheck_every=4, sure_extent_m=sure_extent)
    assert [r.x for r in out] == [0.0] * 8
    assert [r.confident for r in out] == flags


@pytest.mark.parametrize("extent, sure_extent, flags", [
    (0.8, 1.5, [False] * 5),                  # re-anchored on 0.8 m of paint: never confident again
    (4.0, 1.5, [False] * 3 + [True] * 2),     # on a view of 4 m: confident once confirm_frames passed
    (0.8, None, [False] * 3 + [True] * 2),    # the option off: as before
])
def test_a_track_reanchored_on_an_unsure_global_answer_stays_unconfident(extent, sure_extent, flags):
    """Frames 0–2 track A (a sure start, a view of 4 m); from frame 3 on A fits 0.3 and B,
    3 m away, 0.9: the track is lost and the global search answers B, flagged confident."""
    scores = [{"A": 0.9, "B": 0.6}] * 3 + [{"A": 0.3, "B": 0.9}] * 5
    m = _ExtentMatcher([("A", 0.95, True, 4.0), ("B", 0.9, True, extent)], scores)
    tr, out = _standing(m, 8, recheck_every=None, sure_extent_m=sure_extent)
    assert [r.confident for r in out[:3]] == [True] * 3
    assert (out[3].mode, out[3].reason) == ("global", "score")
    assert [r.x for r in out[3:]] == [3.0] * 5  # the tracker follows B either way: only the flag differs
    assert [r.confident for r in out[3:]] == flags
    with pytest.raises(MapmatchError, match="sure_extent_m"):
        Tracker(types.SimpleNamespace(matcher=m), sure_extent_m=0.0)


def test_refusing_and_holding_keep_the_prediction_no_longer_than_either(loc, walk):
    """After the walk's kidnap (frame 10, 3.4 m away) the soccer tracker refuses the unsure answers
    far from its anchored prediction (``unsure_predicts``) and then holds it (``hold_confident_frames``
    5): with ``refuse_frames`` the refused frames count as held, so the prediction stands for 5
    frames in all and frame 15 is searched afresh; without it the prediction would stand for good."""
    poses, frames = walk

    def modes(**opts):
        tr = Tracker(loc, rng=0, **opts)
        out = []
        for k, (p, f) in enumerate(zip(poses, frames)):
            odo = None if k == 0 else (STEP if k < 10 else (0.1, 0.02, -2.0))
            r = tr.step(f, heading_deg=p[2] if k == 0 else None, odometry=odo)
            out.append((r.mode, r.reason))
        return out

    assert loc.tracker_config().recovery.refuse_frames == 3
    # (confirm_far_m off: the unsure answers of the new place would otherwise be taken once two agree)
    capped = modes(refuse_frames=2, confirm_far_m=None)
    assert capped[10:15] == [("predict", "unsure")] * 2 + [("predict", "held")] * 3
    assert capped[15][0] != "predict"
    assert modes(refuse_frames=None, confirm_far_m=None)[10:16] == [("predict", "unsure")] * 6
    # without confirm_far_m, refuse_frames (3) and the holding (5) end them, counted together
    assert modes(confirm_far_m=None)[10:16] == [("predict", "unsure")] * 3 + [("predict", "held")] * 2 + \
        [("global", "score")]
    # the plugin's settings: the new place's unsure answers (3.7-4.3 m off, 90° turned: with no
    # compass the view fits a turned place) agree once the odometry's step carries one to the
    # next, so the third frame's confirms the second's a frame before refuse_frames would end it
    assert modes()[10:14] == [("predict", "unsure")] * 2 + [("global", "score")] * 2
