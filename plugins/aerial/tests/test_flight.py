"""Simulated flights, and the tracker following one with the aerial plugin's options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.contracts import Capabilities
from mapmatch.errors import MapError, MapmatchError
from mapmatch.geometry import Camera, angle_diff_deg
from mapmatch.result import LocateResult
from mapmatch.tracking import Tracker, TrackerConfig
from mapmatch.tracking.kalman import predict_pose

pytest.importorskip("rasterio")

from mapmatch_aerial.plugin import make_ortho  # noqa: E402
from mapmatch_aerial.sim import demo_map  # noqa: E402
from mapmatch_aerial.sim.flight import FlightPlan, flight_path, simulate_flight  # noqa: E402
from mapmatch_aerial.tuning import TRACKER  # noqa: E402

CAM = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, 500.0, 80.0, height_sigma_m=37.5, tilt_sigma_deg=1.5,
             roll_sigma_deg=1.5)  # as an aircraft knows it: 7.5 % of the height, 1.5°


def test_a_survey_holds_its_lines_crabbed_into_the_wind():
    plan = FlightPlan(lines=3, line_spacing_m=400.0, airspeed_mps=40.0, frame_s=1.0)
    wind = np.array([0.0, 10.0])  # across lines that run along x
    poses = flight_path(plan, np.array([[0.0, 3000.0], [0.0, 1000.0]]), wind=wind, rng=0)
    ys = np.round(poses[:, 1])
    lines = [v for v in (100.0, 500.0, 900.0) if np.sum(ys == v) > 20]
    assert len(lines) == 3  # three straight lines 400 m apart, centred in the region
    on = np.isin(ys, lines)
    step = np.diff(poses[:, :2], axis=0)
    track = np.degrees(np.arctan2(step[:, 1], step[:, 0]))[on[:-1] & on[1:]]
    crab = np.asarray(angle_diff_deg(poses[:-1, 2][on[:-1] & on[1:]], track))
    # holding a line against a 10 m/s cross wind at 40 m/s: asin(10/40) = 14.5° into it
    assert np.allclose(np.abs(crab), math.degrees(math.asin(10 / 40)), atol=0.01)
    with pytest.raises(MapError, match="do not fit"):
        flight_path(FlightPlan(lines=9), np.array([[0.0, 3000.0], [0.0, 1000.0]]), wind=wind, rng=0)


def test_the_reported_odometry_carries_each_frame_to_the_next():
    plan = FlightPlan(kind="transect", odometry_noise=(0.0, 0.0, 0.0), odometry_bias=0.0, compass_sigma_deg=0.0)
    fl = simulate_flight(demo_map(season=1), CAM, plan, rng=1, max_frames=6)
    for a, b in zip(fl[:-1], fl[1:]):
        p = predict_pose(np.array([a.x, a.y, a.heading_deg]), b.odometry)
        assert p == pytest.approx([b.x, b.y, b.heading_deg], abs=1e-6)
        assert b.timestamp - a.timestamp == plan.frame_s and b.compass_deg == pytest.approx(b.heading_deg)
    assert fl[0].odometry is None and fl[0].image.shape == (480, 640, 3)


class _Holder:
    def __init__(self, matcher):
        self.matcher = matcher


def test_the_tracker_follows_a_flight_on_another_season():
    from mapmatch_aerial.bench.crossepoch import _matcher

    ortho = make_ortho("demo")
    fl = simulate_flight(demo_map(season=1), CAM, FlightPlan(kind="transect", airspeed_mps=60.0), rng=2,
                         also_on=ortho.raster, max_frames=16)
    tr = Tracker(_Holder(_matcher(ortho, CAM, "pso", {})), config=TrackerConfig().with_values(**TRACKER), rng=0)
    out = [tr.step(f.image, heading_deg=f.compass_deg, odometry=f.odometry, timestamp=f.timestamp) for f in fl]
    errs = [math.hypot(r.x - f.x, r.y - f.y) for r, f in zip(out, fl)]
    assert max(errs) < 25.0
    assert sum(r.mode == "track" for r in out) >= len(out) - 3  # tracked, not searched globally every frame
    # soccer's gate loses a cross-epoch aerial track at once: every frame is a global search
    soccer = Tracker(_Holder(_matcher(ortho, CAM, "pso", {})), rng=0)
    modes = [soccer.step(f.image, heading_deg=f.compass_deg, odometry=f.odometry, timestamp=f.timestamp).mode
             for f in fl[:4]]
    assert modes.count("track") == 0


def test_a_flight_that_reads_its_gimbal_is_polished_from_each_reading():
    from mapmatch_aerial.bench.crossepoch import _matcher

    ortho = make_ortho("demo")
    fl = simulate_flight(demo_map(season=1), CAM, FlightPlan(kind="transect", airspeed_mps=60.0, wobble_deg=2.0),
                         rng=3, also_on=ortho.raster, max_frames=10)
    tr = Tracker(_Holder(_matcher(ortho, CAM, "pso", {})), config=TrackerConfig().with_values(**TRACKER), rng=0)
    out = [tr.step(f.image, heading_deg=f.compass_deg, odometry=f.odometry, timestamp=f.timestamp,
                   attitude_deg=f.camera.attitude_deg, attitude_sigma_deg=0.2) for f in fl]
    assert max(math.hypot(r.x - f.x, r.y - f.y) for r, f in zip(out, fl)) < 15.0
    # each fix's camera starts at its frame's reading and stays near it (the told 80° ± 1.5° would not)
    off = [abs(r.extra["tilt_deg"] - f.camera.tilt_deg) for r, f in zip(out, fl) if "tilt_deg" in r.extra]
    told = [abs(CAM.tilt_deg - f.camera.tilt_deg) for f in fl]
    assert len(off) >= 8 and float(np.median(off)) < 0.4 < float(np.median(told))


class _LostTrack:
    """A scripted matcher: each global search gives the next of ``answers`` ``(x, confidence)``,
    each look in a box (a tracked fix or the search where a lost track stood, at the box's
    centre) the next of ``fixes`` ``(score, confidence)``, then a fix that loses the track; an
    answer is confident from 0.8."""

    grid = None
    capabilities = Capabilities(search_box=True)

    def __init__(self, answers, fixes):
        self.answers, self.fixes = list(answers), list(fixes)

    def for_tracking(self, **_):
        return self

    def locate(self, image, *, heading_deg, rng=None):
        x, conf = self.answers.pop(0)
        return LocateResult(x, 0.0, 0.0, 0.5, 100, confidence=conf, confident=conf >= 0.8, covariance=np.eye(3))

    def run(self, image, *, heading_deg, rng=None, record=False, box=None):
        if box is None:
            return self.locate(image, heading_deg=heading_deg, rng=rng), None
        c = np.asarray(box, float).mean(axis=1)
        score, conf = self.fixes.pop(0) if self.fixes else (0.01, 0.1)
        return LocateResult(float(c[0]), float(c[1]), float(heading_deg), score, 10, confidence=conf,
                            confident=conf >= 0.8, covariance=np.eye(3)), None


def _lost_flight(answers, fixes=(), **options):
    m = _LostTrack(answers, fixes)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), config=TrackerConfig().with_values(**{**TRACKER, **options}), symmetries=[], rng=0)
    img = np.zeros((2, 2, 3), np.uint8)
    return [tr.step(img, heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
            for i in range(len(answers) + len(fixes))]


def test_a_lost_flight_keeps_its_prediction_over_a_far_guess_or_a_jump_no_aircraft_makes():
    # start at x = 0, one confident tracked frame anchors the track; then lost three times: an
    # unsure answer 2 km off, a confident one 2 km off, an unsure one 60 m off
    answers = [(0.0, 0.99), (2000.0, 0.5), (2000.0, 0.95), (60.0, 0.3)]
    fixes = [(0.5, 0.99)]
    out = _lost_flight(answers, fixes)
    assert [(r.mode, r.reason) for r in out[2:4]] == [("predict", "unsure")] * 2
    # a guess near the prediction is held off for up to hold_confident_frames (the track was confident) ...
    assert [r.x for r in out] == [0.0, 0.0, 0.0, 0.0, 0.0] and (out[4].mode, out[4].reason) == ("predict", "held")
    # ... and taken without that hold
    assert [r.x for r in _lost_flight(answers, fixes, hold_confident_frames=0)] == [0.0, 0.0, 0.0, 0.0, 60.0]
    assert out[1].confident and not out[2].confident and not out[3].confident
    assert out[3].covariance[0, 0] > out[2].covariance[0, 0] > out[1].covariance[0, 0]  # dead reckoning widens
    # the core's defaults (a robot may be kidnapped) take every answer of a lost track's search
    assert [r.x for r in _lost_flight(answers, fixes, unsure_predicts=False, reacquire_m=None,
                                      hold_confident_frames=0)] == [0.0, 0.0, 2000.0, 2000.0, 60.0]
    # a track that was never anchored (an unsure start, no confident fix) gives way to any answer
    assert [r.x for r in _lost_flight([(0.0, 0.5), (2000.0, 0.95)])] == [0.0, 2000.0]


class _Offsets:
    """A scripted matcher: the global search answers x = 0 (σ 2 m), each look in a box the
    box's centre (the prediction) moved by the next of ``offsets`` along x (σ 2 m)."""

    grid = None
    capabilities = Capabilities(search_box=True)
    cov = np.diag([4.0, 4.0, 1.0])

    def __init__(self, offsets):
        self.offsets = list(offsets)

    def for_tracking(self, **_):
        return self

    def locate(self, image, *, heading_deg, rng=None):
        return LocateResult(0.0, 0.0, 0.0, 0.5, 100, confidence=0.99, confident=True, covariance=self.cov)

    def run(self, image, *, heading_deg, rng=None, record=False, box=None):
        if box is None:
            return self.locate(image, heading_deg=heading_deg, rng=rng), None
        c = np.asarray(box, float).mean(axis=1)
        return LocateResult(float(c[0]) + self.offsets.pop(0), float(c[1]), float(heading_deg), 0.5, 10,
                            confidence=0.99, confident=True, covariance=self.cov), None


def _offset_flight(offsets, **options):
    class Loc:
        matcher = _Offsets(offsets)

    tr = Tracker(Loc(), config=TrackerConfig().with_values(**{**TRACKER, **options}), symmetries=[], rng=0)
    img = np.zeros((2, 2, 3), np.uint8)
    return [tr.step(img, heading_deg=0.0, odometry=None if i == 0 else (0.0, 0.0, 0.0))
            for i in range(len(offsets) + 1)]


def test_a_fix_many_sigmas_from_its_prediction_is_set_aside_until_the_prediction_is_in_doubt():
    s = TRACKER["fix_noise_scale"]
    q = TRACKER["odometry_sigma"][0] ** 2  # the process noise of a standing step
    # 40 m off with the prediction's σ ≈ 2 m and the fix's noise 2 √s m: ~7 σ
    out = _offset_flight([40.0, 40.0, 40.0, 1.0], innovation_sigmas=3.0, innovation_frames=2,
                         start_noise_scaled=False)
    assert [(r.mode, r.reason) for r in out] == [("global", "start"), ("predict", "innovation"),
                                                ("predict", "innovation"), ("track", ""), ("track", "")]
    assert out[1].x == out[2].x == 0.0 and not out[1].confident  # the prediction stands
    # the third in a row is fused (the Kalman update, its prior grown by three steps' noise)
    P, R = 4.0 + 3 * q, s * 4.0
    assert out[3].x == pytest.approx(40.0 * P / (P + R), rel=1e-6)
    # a fix near the prediction is fused at once; without the gate every fix is (today's default)
    assert [r.mode for r in _offset_flight([40.0, 1.0])] == ["global", "track", "track"]
    assert _offset_flight([40.0], start_noise_scaled=False)[1].x == pytest.approx(40.0 * (4.0 + q) / (4.0 + q + R),
                                                                                  rel=1e-6)
    with pytest.raises(MapmatchError, match="innovation_sigmas"):
        TrackerConfig().with_values(innovation_sigmas=0.0)


def test_the_flight_bench_counts_truths_inside_their_ellipse_and_protection_radius():
    from mapmatch_aerial.bench.flight import _inside, uncertainty_shares

    cov = np.diag([100.0, 4.0, 1.0])  # σ 10 m along x, 2 m along y
    # 68 % ellipse: Mahalanobis² ≤ 2.30, i.e. 15.2 m along x, 3.0 m along y
    assert _inside(cov, 15.0, 0.0) and not _inside(cov, 0.0, 3.1) and _inside(None, 1.0, 1.0) is None
    rows = [{"mode": "track", "inside_1sigma": _inside(cov, dx, 0.0), "confident": c, "protection_m": 35.0,
             "error_m": abs(dx), "sigma_major_m": 10.0} for dx, c in ((5.0, True), (20.0, True), (40.0, True),
                                                                      (1.0, False))]
    rows.append({"mode": "global", "inside_1sigma": True, "confident": True, "protection_m": 1.0, "error_m": 9.0,
                 "sigma_major_m": 1.0})  # not a tracked frame: not counted
    s = uncertainty_shares(rows)
    assert s["ellipse_share"] == 0.5 and s["ellipse_frames"] == 4  # 5 m and 1 m inside, 20 m and 40 m not
    assert s["protection_share"] == pytest.approx(2 / 3) and s["confident_frames"] == 3
    assert s["sigma_major_median_m"] == 10.0


def test_a_start_weighs_as_a_fix_when_its_noise_is_scaled_too():
    s = TRACKER["fix_noise_scale"]
    q = TRACKER["odometry_sigma"][0] ** 2
    R = s * 4.0
    # the start (σ 2 m) is a fix like the next one: with its noise scaled as theirs, the second
    # of two equally good fixes pulls the track half-way (plus the step's process noise)
    x = _offset_flight([40.0], start_noise_scaled=True)[1].x
    assert x == pytest.approx(40.0 * (R + q) / (2 * R + q), rel=1e-6)
    # unscaled (the core's default), the start outweighs it s times over
    assert _offset_flight([40.0], start_noise_scaled=False)[1].x == pytest.approx(40.0 * (4.0 + q) / (4.0 + q + R),
                                                                                  rel=1e-6)


class _Straight:
    """A scripted matcher on a straight flight along x at 90 m a frame: the global search answers
    the truth, each look in a box the truth plus the next of ``offsets`` along x, with the next
    of ``scores`` (default 0.5; σ 5 m either way); from frame ``lost_from`` on, the global search
    answers an unsure place 2 km off."""

    grid = None
    capabilities = Capabilities(search_box=True)
    cov = np.diag([25.0, 25.0, 1.0])

    def __init__(self, offsets=(), scores=(), lost_from=None, answers=None):
        self.offsets, self.scores, self.frame, self.lost_from = list(offsets), list(scores), 0, lost_from
        self.answers = answers or {}  # frame → (x offset, confident) of the global search's answer

    def for_tracking(self, **_):
        return self

    def locate(self, image, *, heading_deg, rng=None):
        if self.lost_from is not None and self.frame >= self.lost_from:
            return LocateResult(90.0 * self.frame + 2000.0, 0.0, 0.0, 0.3, 100, confidence=0.5, confident=False,
                                covariance=self.cov)
        dx, sure = self.answers.get(self.frame, (0.0, True))
        return LocateResult(90.0 * self.frame + dx, 0.0, 0.0, 0.5, 100, confidence=0.99 if sure else 0.5,
                            confident=sure, covariance=self.cov)

    def run(self, image, *, heading_deg, rng=None, record=False, box=None):
        if box is None:
            return self.locate(image, heading_deg=heading_deg, rng=rng), None
        dx = self.offsets.pop(0) if self.offsets else 0.0
        score = self.scores.pop(0) if self.scores else 0.5
        return LocateResult(90.0 * self.frame + dx, 0.0, 0.0, score, 10, confidence=0.99, confident=True,
                            covariance=self.cov), None


def _straight(frames, *, odometry_scale=1.0, offsets=(), scores=(), compass=0.0, start=None, lost_from=None,
              answers=None, **options):
    m = _Straight(offsets, scores, lost_from, answers)

    class Loc:
        matcher = m

    tr = Tracker(Loc(), config=TrackerConfig().with_values(**{**TRACKER, **options}), symmetries=[], rng=0,
                 start=start)
    img = np.zeros((2, 2, 3), np.uint8)
    out = []
    for i in range(frames):
        m.frame = i
        out.append(tr.step(img, heading_deg=compass, odometry=None if i == 0 else (90.0 * odometry_scale, 0.0, 0.0)))
    return out, tr


def test_a_flight_learns_its_odometrys_scale_bias_and_dead_reckons_with_it():
    # odometry 2 % long (the flight bench's largest bias); 30 tracked frames, then 10 without a fix
    out, _ = _straight(30, odometry_scale=1.02)
    assert out[-1].extra["odometry_scale_error"] == pytest.approx(1 / 1.02 - 1, abs=0.004)
    assert out[-1].extra["odometry_scale_sigma"] < 0.01
    errs = {}
    for sigma in (0.02, None):
        # the last 10 fixes score 0.01: the track is lost, the prediction stands (held, unsure)
        out, _ = _straight(40, odometry_scale=1.02, scores=[0.5] * 29 + [0.01] * 100, lost_from=30,
                           odometry_scale_sigma=sigma)
        assert [r.mode for r in out[30:]] == ["predict"] * 10
        errs[sigma] = abs(out[-1].x - 90.0 * 39)
    # 10 frames of 90 m at 2 % too long: 18 m more off (22 m); with the scale learnt, 2.5 m
    assert errs[0.02] < 5.0 and errs[None] > 15.0
    with pytest.raises(MapmatchError, match="odometry_scale_sigma"):
        TrackerConfig().with_values(odometry_scale_sigma=0.9)


def test_a_poorly_scoring_fix_weighs_less_by_the_square_of_its_score():
    s, q = TRACKER["fix_noise_scale"], 25.0 * TRACKER["fix_noise_scale"]
    # the start (σ 5 m, its noise scaled) then one fix 40 m ahead of the odometry's prediction
    x0 = {}
    for score in (0.5, 0.2):
        out, _ = _straight(2, offsets=[40.0], scores=[score], odometry_scale_sigma=None, fuse_compass=False)
        x0[score] = out[1].x - 90.0
    Q = (TRACKER["odometry_sigma"][0] + TRACKER["odometry_sigma"][1] * 90.0) ** 2
    P = q + Q
    assert x0[0.5] == pytest.approx(40.0 * P / (P + s * 25.0), rel=1e-6)  # above fix_noise_score: as before
    k = (TRACKER["fix_noise_score"] / 0.2) ** 2  # 2.25 times the noise at score 0.2
    assert k > 1 and x0[0.2] == pytest.approx(40.0 * P / (P + k * s * 25.0), rel=1e-6)
    with pytest.raises(MapmatchError, match="fix_noise_score"):
        TrackerConfig().with_values(fix_noise_score=1.5)


def test_the_compass_steers_a_flight_the_views_cannot():
    # the fixes' headings say 0°, the compass 10°: fused, the heading moves towards the compass
    on, _ = _straight(3, compass=10.0)
    off, _ = _straight(3, compass=10.0, fuse_compass=False)
    assert off[-1].heading_deg == pytest.approx(0.0, abs=1e-9)
    assert 0.5 < on[-1].heading_deg < 10.0


def test_a_flight_told_its_start_tracks_from_it_and_refuses_a_far_unsure_answer():
    # told the start 20 m behind the truth with σ 10 m: the first frame is a tracked fix fused
    # with that prior (fix σ 5 m, noise scaled by fix_noise_scale)
    s = TRACKER["fix_noise_scale"]
    out, tr = _straight(3, start=(-20.0, 0.0, 0.0), start_sigma_m=10.0, odometry_scale_sigma=None,
                        fuse_compass=False)
    assert [r.mode for r in out] == ["track"] * 3
    P = 100.0 + TRACKER["odometry_sigma"][0] ** 2
    assert out[0].x == pytest.approx(-20.0 + 20.0 * P / (P + s * 25.0), rel=1e-6)
    # without start_sigma_m the start only picks a twin: a global search starts the track
    blind, _ = _straight(2, start=(-20.0, 0.0, 0.0))
    assert blind[0].mode == "global" and blind[0].x == 0.0
    # the start anchors the track: an unsure answer 2 km off does not replace its prediction
    answers = [(2000.0, 0.5)]
    m = _LostTrack(answers, [(0.01, 0.1)])

    class Loc:
        matcher = m

    tr = Tracker(Loc(), config=TrackerConfig().with_values(**TRACKER, start_sigma_m=10.0), symmetries=[], rng=0,
                 start=(0.0, 0.0, 0.0))
    r = tr.step(np.zeros((2, 2, 3), np.uint8), heading_deg=0.0)
    assert (r.mode, r.reason, r.x) == ("predict", "unsure", 0.0)
    with pytest.raises(MapmatchError, match="start_sigma_m"):
        TrackerConfig().with_values(start_sigma_m=-1.0)


def test_a_fix_that_jumps_out_of_an_anchored_tracks_box_is_fused_not_restarted_from():
    # 5 tracked frames, then a fix 60 m ahead (beyond the ± 50 m box: a jump) that the global
    # search (the truth, scoring 0.5 < the jumped fix's 0.6) does not beat
    s = TRACKER["fix_noise_scale"]
    kw = dict(offsets=[0.0] * 5 + [60.0], scores=[0.5] * 5 + [0.6], odometry_scale_sigma=None, fuse_compass=False)
    restart, _ = _straight(7, jump_fuses=False, **kw)
    assert (restart[6].mode, restart[6].reason) == ("global", "jump")
    assert restart[6].x - 90.0 * 6 == pytest.approx(60.0)  # today: the track restarts where the fix landed
    fused, _ = _straight(7, **kw)
    assert (fused[6].mode, fused[6].reason) == ("global", "jump")
    # the Kalman update of the prediction by that fix: the posterior after the six frames before
    # it (the same flight without the jump) plus one step's process noise
    _, before = _straight(6, jump_fuses=True, **{**kw, "offsets": [0.0] * 5, "scores": [0.5] * 5})
    Pp = float(before._hyps[0].cov[0, 0]) + (TRACKER["odometry_sigma"][0] + TRACKER["odometry_sigma"][1] * 90.0) ** 2
    assert fused[6].x - 90.0 * 6 == pytest.approx(60.0 * Pp / (Pp + s * 25.0), rel=1e-6)
    assert 0.0 < fused[6].x - 90.0 * 6 < 30.0


def test_a_lost_anchored_tracks_answer_its_covariance_holds_is_fused_not_restarted_from():
    # 5 tracked frames; then the fix scores 0.01 (lost) and the global search answers a confident
    # place 20 m ahead (σ 5 m): within 3 σ of the prediction (its σ ~2.6 m, the answer's noise
    # 5 √3 m), it is fused as a fix, where it used to restart the track
    s = TRACKER["fix_noise_scale"]
    kw = dict(scores=[0.5] * 5 + [0.01], answers={6: (20.0, True)}, odometry_scale_sigma=None,
              fuse_compass=False, fall_margin=None)  # (no search where the lost track stood)
    restart, _ = _straight(7, fuse_within_sigmas=None, **kw)
    assert (restart[6].mode, restart[6].reason) == ("global", "score")
    assert restart[6].x - 90.0 * 6 == pytest.approx(20.0)
    fused, _ = _straight(7, **kw)
    assert (fused[6].mode, fused[6].reason) == ("global", "score")
    _, before = _straight(6, **{**kw, "scores": [0.5] * 5, "answers": {}})
    Pp = float(before._hyps[0].cov[0, 0]) + (TRACKER["odometry_sigma"][0] + TRACKER["odometry_sigma"][1] * 90.0) ** 2
    assert fused[6].x - 90.0 * 6 == pytest.approx(20.0 * Pp / (Pp + s * 25.0), rel=1e-6)
    # 60 m ahead is ~6 σ: a restart there, as before
    far, _ = _straight(7, **{**kw, "answers": {6: (60.0, True)}})
    assert far[6].x - 90.0 * 6 == pytest.approx(60.0)
    with pytest.raises(MapmatchError, match="fuse_within_sigmas"):
        TrackerConfig().with_values(fuse_within_sigmas=0.0)


def test_a_blind_flights_sure_first_answer_anchors_it_against_a_far_unsure_one():
    # a blind start (the global search: confident, the truth), then every fix fails (score 0.01)
    # and the global search answers an unsure place 2 km off, frame after frame
    kw = dict(scores=[0.01] * 10, lost_from=1, odometry_scale_sigma=None)
    anchored, _ = _straight(7, **kw)
    assert anchored[0].mode == "global" and [r.mode for r in anchored[1:]] == ["predict"] * 6
    assert all(abs(r.x - 90.0 * i) < 1e-6 for i, r in enumerate(anchored))  # dead reckoned on the truth
    # unanchored, the confident start holds it only hold_confident_frames frames, then the guess is taken
    loose, _ = _straight(7, global_anchors=False, **kw)
    n = TRACKER["hold_confident_frames"]
    assert [r.reason for r in loose[1:n + 1]] == ["held"] * n
    assert loose[n + 1].mode == "global" and loose[n + 1].x - 90.0 * (n + 1) == pytest.approx(2000.0)
    # an unsure first answer anchors nothing: the same far answer is taken as before
    unsure, _ = _straight(7, answers={0: (0.0, False)}, **kw)
    assert any(abs(r.x - 90.0 * i - 2000.0) < 1e-6 for i, r in enumerate(unsure))


def test_the_flight_bench_takes_tracker_options_and_logs_errors_along_and_across(capsys):
    from mapmatch.cli import main as cli
    from mapmatch_aerial.bench.flight import _along_across

    # heading 90° (north): 4 m north is 4 m along, 3 m east is 3 m to the right (−3 across)
    assert _along_across(3.0, 4.0, 90.0) == pytest.approx((4.0, -3.0))
    assert _along_across(-1.0, 0.0, 180.0) == pytest.approx((1.0, 0.0), abs=1e-12)
    # -T reaches the flights' TrackerConfig: a bad option is one line and exit 2 before any frame
    assert cli(["bench", "--plugin", "aerial", "--track", "--map", "demo", "-T", "fuse_within_sigmas=-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "fuse_within_sigmas" in err
    assert cli(["bench", "--plugin", "aerial", "--integrity", "-T", "heading_jacobian=true"]) == 2
    assert "need --track" in capsys.readouterr().err
    # --imu: a reading's σ the tracker refuses, or no flight to read, before any frame is rendered
    assert cli(["bench", "--plugin", "aerial", "--track", "--map", "demo", "--imu", "0.00001"]) == 2
    assert "attitude_sigma_deg" in capsys.readouterr().err
    assert cli(["bench", "--plugin", "aerial", "--map", "demo", "--imu", "0.5"]) == 2
    assert "--imu applies to --track" in capsys.readouterr().err


def test_a_recheck_does_not_move_an_anchored_doubtful_track_beyond_reach():
    from mapmatch.tracking.tracker import _Frame

    def doubtful_recheck(**options):
        # a start at x = 0 and a confident tracked fix anchor the track; it is then in doubt (an
        # unsure relocalisation) and a periodic recheck answers confidently 2 km off, scoring better
        m = _LostTrack([(0.0, 0.99), (2000.0, 0.99)], [(0.5, 0.99)])

        class Loc:
            matcher = m

        tr = Tracker(Loc(), config=TrackerConfig().with_values(**{**TRACKER, **options}), symmetries=[], rng=0)
        img = np.zeros((2, 2, 3), np.uint8)
        tr.step(img, heading_deg=0.0)
        tr.step(img, heading_deg=0.0, odometry=(0.0, 0.0, 0.0))
        tr._doubt.doubtful = True
        weak = LocateResult(0.0, 0.0, 0.0, 0.1, 10, confidence=0.5, confident=False, covariance=np.eye(3))
        res, mode, reason, _ = tr._recheck(_Frame(img), 0.0, np.random.default_rng(0), weak, 0)
        return res.x, mode, reason, float(tr._hyps[0].pose[0])

    assert doubtful_recheck() == (0.0, "track", "", 0.0)  # beyond reacquire_m: no aircraft moves there
    assert doubtful_recheck(reacquire_m=None) == (2000.0, "global", "recheck", 2000.0)  # a robot may be kidnapped
