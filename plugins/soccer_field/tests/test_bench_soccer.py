"""The soccer-field bench: oracle, simulated match, jittered camera and a tiny end-to-end run."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest

from mapmatch_soccer_field import FieldMap, field_model
from mapmatch_soccer_field.bench import main
from mapmatch_soccer_field.bench.config import BenchConfig, _parser, command_line, config_from_args
from mapmatch_soccer_field.bench.frames import make_match
from mapmatch_soccer_field.bench.oracle import oracle, view_check
from mapmatch_soccer_field.plugin import default_camera
from mapmatch_soccer_field.sim import MatchScenario, simulate_match, visible_line_points


@pytest.fixture(scope="module")
def spl():
    return field_model("spl")


@pytest.fixture(scope="module")
def carpet_grid(spl):
    return FieldMap(spl, search_margin_m=spl.border).grid()


def test_oracle_solvable_corner(spl, carpet_grid):
    # 2.6 m from a corner, looking into it: the corner and the penalty area pin the pose down
    pose = dict(x=-2.0, y=-2.0, heading_deg=-135.0)
    pts = visible_line_points(spl, default_camera(), **pose)
    v = oracle(carpet_grid, pts, **pose)
    assert v["solvable"] == 1.0 and v["error_m"] <= 0.1 and v["points"] > 150 and v["ties"] <= 4


def test_oracle_a_close_corner_ties_with_the_other_corners(spl, carpet_grid):
    # 1.2 m from the corner: two short arms at right angles fit every such corner of the
    # field (penalty and goal areas) as well; the truth's is only the first in scan order
    pose = dict(x=-3.6, y=-2.2, heading_deg=-135.0)
    v = oracle(carpet_grid, visible_line_points(spl, default_camera(), **pose), **pose)
    assert v["solvable"] == 0.0 and v["ties"] > 4 and v["error_m"] > 1.0


def test_oracle_unsolvable_single_straight_line(carpet_grid):
    # one short straight piece of line ahead: it fits on every line of the field equally well,
    # and the search's first best placement is far from a truth in the upper right
    local = np.column_stack([np.full(21, 1.2), np.linspace(-0.5, 0.5, 21)])
    v = oracle(carpet_grid, local, x=3.0, y=1.8, heading_deg=90.0)  # the line ahead is the touchline y = 3
    assert v["solvable"] == 0.0 and v["error_m"] > 0.3
    assert oracle(carpet_grid, np.zeros((0, 2)), x=0.0, y=0.0, heading_deg=0.0)["solvable"] == 0.0


def test_oracle_a_tie_is_unsolvable_wherever_the_truth_is(carpet_grid):
    """The same piece of line with the truth put at the search's first best placement: it
    still fits as well elsewhere, so the frame stays unsolvable (not solvable by the
    search's scan order)."""
    from mapmatch.fitness import Fitness
    from mapmatch.search import Exhaustive

    local = np.column_stack([np.full(21, 1.2), np.linspace(-0.5, 0.5, 21)])
    first = Exhaustive().maximise(Fitness(carpet_grid, local, heading_deg=90.0), carpet_grid.search_bounds).x
    v = oracle(carpet_grid, local, x=float(first[0]), y=float(first[1]), heading_deg=90.0)
    assert v["ties"] > 10 and v["solvable"] == 0.0 and v["error_m"] > 1.0


def test_match_stays_on_carpet_with_bounded_speed(spl):
    sc = MatchScenario(kidnaps=2, falls_per_min=3.0)
    frames = simulate_match(spl, default_camera(), frames=3000, scenario=sc, rng=7)
    xy = np.array([(f.x, f.y) for f in frames])
    (x0, x1), (y0, y1) = spl.carpet
    k = sc.keepout_m
    assert (xy[:, 0] >= x0 + k - 1e-9).all() and (xy[:, 0] <= x1 - k + 1e-9).all()
    assert (xy[:, 1] >= y0 + k - 1e-9).all() and (xy[:, 1] <= y1 - k + 1e-9).all()
    jumps = np.array([f.event != "" for f in frames[1:]])
    speed = np.hypot(*np.diff(xy, axis=0).T) * sc.fps
    assert speed[~jumps].max() <= max(sc.walk_speed_mps) + 1e-9
    turn = np.abs([f.turn_dps for f in frames])
    assert turn.max() <= max(sc.turn_rate_dps) + 1e-6
    assert sum(f.event == "kidnap" for f in frames) == 2 and any(f.event == "fall" for f in frames)
    assert frames[0].odometry is None and all(len(f.odometry) == 3 for f in frames[1:])
    err = np.abs((np.array([f.prior_deg - f.heading_deg for f in frames]) + 180) % 360 - 180)
    assert 5 < np.sqrt(np.mean(err ** 2)) < 30  # the compass is off by ~15° (correlated over ~2 s)
    again = simulate_match(spl, default_camera(), frames=3000, scenario=sc, rng=7)
    assert [(f.x, f.prior_deg, f.render_seed) for f in again] == [(f.x, f.prior_deg, f.render_seed) for f in frames]


def _poses(frames):
    return [(f.x, f.y, f.heading_deg, f.prior_deg, f.render_seed) for f in frames]


def test_place_check_redraws_the_kidnaps_landing_until_accepted(spl):
    sc = MatchScenario(kidnaps=3)
    plain = simulate_match(spl, default_camera(), frames=1500, scenario=sc, rng=7)
    asked = []

    def east(x, y, heading_deg):  # accepts one half of the field
        asked.append((x, y, heading_deg))
        return x > 1.0

    checked = simulate_match(spl, default_camera(), frames=1500, scenario=sc, rng=7, place_check=east)
    kid = [f.index for f in checked if f.event == "kidnap"]
    assert kid == [f.index for f in plain if f.event == "kidnap"] and len(kid) == 3
    assert plain[0].x > 1.0 and all(plain[i].x <= 1.0 for i in kid)  # the start passes, no landing does
    assert all(checked[i].x > 1.0 for i in kid) and len(asked) > 1 + 3
    assert _poses(checked[:kid[0]]) == _poses(plain[:kid[0]])  # nothing changes before a redrawn landing
    # accepted at once: the same match as without a check
    assert _poses(simulate_match(spl, default_camera(), frames=1500, scenario=sc, rng=7,
                                 place_check=lambda x, y, h: True)) == _poses(plain)
    # never accepted: the last of place_draws poses stands
    asked.clear()
    simulate_match(spl, default_camera(), frames=1500, scenario=sc, rng=7, place_draws=4,
                   place_check=lambda *pose: asked.append(pose) and False)
    assert len(asked) == (1 + 4) + 3 * 4  # the walker's start and 4 redraws, then 4 per kidnap


def test_place_check_redraws_the_start_and_keeps_the_walkers_choices(spl):
    sc = MatchScenario(kidnaps=0)
    plain = simulate_match(spl, default_camera(), frames=50, scenario=sc, rng=7)
    west = simulate_match(spl, default_camera(), frames=50, scenario=sc, rng=7,
                          place_check=lambda x, y, h: x < 0.0)
    assert plain[0].x > 1.0 and west[0].x < 0.0
    # the rest of the match draws what it drew: the same compass errors and render seeds
    def draws(frames):
        return [(round((f.prior_deg - f.heading_deg + 180) % 360 - 180, 9), f.render_seed) for f in frames]

    assert draws(west) == draws(plain)


def test_view_check_accepts_views_the_oracle_locates(spl):
    check = view_check(spl, default_camera())
    assert check(-2.0, -2.0, -135.0)  # the oracle's solvable corner view
    assert not check(4.9, 3.3, 45.0)  # in the carpet's corner, facing out: no line in view
    assert not check(-3.6, -2.2, -135.0)  # a close corner that ties with the field's others


def test_placement_option_reaches_the_match_and_the_command_line(spl):
    cfg = config_from_args(_parser().parse_args(["--track", "--seed", "0", "--frames", "1000"]))
    assert cfg.placement == "view" and cfg.kidnaps == 3 and "--placement" not in command_line(cfg)
    anywhere = config_from_args(_parser().parse_args(["--track", "--seed", "0", "--frames", "1000",
                                                      "--placement", "anywhere"]))
    assert command_line(anywhere).endswith("--track --placement anywhere")
    check = view_check(spl, default_camera())
    a, v = make_match(anywhere), make_match(cfg)
    put = [0] + [f.index for f in v if f.event == "kidnap"]
    assert all(check(v[i].x, v[i].y, v[i].heading_deg) for i in put)
    # anywhere, two of these three kidnaps land where the view does not locate the robot
    assert sum(not check(a[i].x, a[i].y, a[i].heading_deg) for i in put) >= 2
    assert BenchConfig().placement == "view"


def test_jittered_camera_matches_a_real_render_of_the_jittered_camera(spl):
    from mapmatch_soccer_field.sim import JitteredCamera, Scene, render_frame

    cam = default_camera()
    jc = JitteredCamera(spl, cam)
    sc = Scene(noise_sigma=0, robots=0, ball=False, illumination_gradient=0, vignetting=0, white_balance=0,
               background=False)
    pose = dict(x=-1.0, y=0.5, heading_deg=20.0)
    a = jc.render(**pose, tilt_deg=31.0, roll_deg=-1.0, height_m=0.61, scene=sc, rng=1)
    b = render_frame(spl, cam.with_(tilt_deg=31.0, roll_deg=-1.0, height_m=0.61), **pose, scene=sc, rng=1)
    assert a.shape == b.shape
    assert np.abs(a.astype(int) - b.astype(int))[80:].mean() < 2.0  # resampling only, no misplacement


def test_bad_arguments_one_line_exit_2(capsys):
    assert main(["--frames", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--frames" in err
    assert main(["--optimiser", "nope"]) == 2


def test_track_without_tracking_module_is_a_clear_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "mapmatch.tracking", None)  # import fails
    assert main(["--track", "--frames", "2", "--out", str(tmp_path)]) == 2
    assert "tracking is not available" in capsys.readouterr().err


def test_tiny_end_to_end_bench(tmp_path):
    out = tmp_path / "b"
    assert main(["--frames", "6", "--workers", "1", "--out", str(out), "--preset", "paper", "--seed", "3"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["settings"]["frames"] == 6 and rep["optimisers"]["pso"]["all"]["frames"] == 6
    md = (out / "report.md").read_text()
    assert "Table 1" in md and "Table 2" in md and "52827" in md
    for png in ("fig9_fitness_surface.png", "fig10_swarm.png", "fig11_12_errors_per_round.png",
                "fig_error_histograms.png"):
        assert (out / png).stat().st_size > 1000
    assert len((out / "frames.csv").read_text().splitlines()) == 7


def test_track_mode_runs_against_the_tracker_interface(monkeypatch, tmp_path):
    # a stand-in with the Tracker interface (the real one lives in mapmatch.tracking)
    class Stub:
        def __init__(self, locator, **kw):
            self.locator = locator

        def step(self, image, *, heading_deg, odometry=None, timestamp=None, rng=None):
            return self.locator.locate(image, heading_deg=heading_deg, rng=rng)

    monkeypatch.setitem(sys.modules, "mapmatch.tracking", types.SimpleNamespace(Tracker=Stub))
    out = tmp_path / "t"
    assert main(["--track", "--frames", "5", "--kidnaps", "1", "--preset", "paper", "--out", str(out)]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert len(rep["kidnaps"]["frames"]) == 1 and rep["step_ms"]["n"] == 5
    y = rep["yardstick"]  # one block of frames: one sample, and the step median in its units
    assert y["n"] == 1 and y["min_ms"] == y["median_ms"] == y["max_ms"] > 0
    assert y["step_median_per_yardstick"] == pytest.approx(rep["step_ms"]["median"] / y["median_ms"])
    assert "yardstick" in (out / "report.md").read_text()
    assert len(rep["kidnaps"]["recovery_from_solvable"]) == 1
    el = rep["ellipse_1sigma"]  # the stand-in's results carry the locator's covariance
    assert el["frames"] == 0 or 0.0 <= el["inside"] <= 1.0
    assert "1-σ position ellipse" in (out / "report.md").read_text() or el["frames"] == 0
    assert (out / "fig_track_errors.png").exists()


def test_confidence_counts_claims_and_wrong_claims_on_unsolvable_frames():
    from mapmatch_soccer_field.bench.report import _conf_row
    from mapmatch_soccer_field.bench.single import _confidence

    #            solvable: 1  1  0  0  0 ; ok: 1 0 1 0 0 ; confident: 1 0 1 1 0
    solv = np.array([True, True, False, False, False])
    ok = np.array([True, False, True, False, False])
    conf = [True, False, True, True, False]
    recs = [{"x": 0.0, "y": 0.0, "pso": {"x": 0.01 * i, "y": 0.0, "confident": c,
                                        "cov_xy": [[0.01 ** 2, 0.0], [0.0, 0.01 ** 2]]}} for i, c in enumerate(conf)]
    c = _confidence(recs, "pso", solv, ok, conf)
    assert (c["claimed_on_unsolvable"], c["claimed_wrong_on_unsolvable"], c["unsolvable"]) == (2, 1, 3)
    # flag = not confident; failures = not ok: flagged {1, 4}, failed {1, 3, 4}
    assert c["flag_vs_failure"]["precision"] == pytest.approx(1.0)
    assert c["flag_vs_failure"]["recall"] == pytest.approx(2 / 3)
    # successful frames 0 and 2: 0 and 2 σ off, so one of two inside the 1-σ ellipse
    assert c["ellipse_1sigma"]["frames"] == 2 and c["ellipse_1sigma"]["inside"] == pytest.approx(0.5)
    assert _conf_row("pso", c)[1] == "2 of 3 (66.7 %; 1 of them wrong)"


def test_imu_readings_are_the_truth_plus_one_bias_and_white_noise():
    from mapmatch_soccer_field.bench.config import BenchConfig
    from mapmatch_soccer_field.bench.track import imu_readings

    match = [types.SimpleNamespace(tilt_deg=30.0 + 0.01 * i, roll_deg=-0.5) for i in range(4000)]
    assert imu_readings(match, BenchConfig(seed=3)) == [None] * 4000
    cfg = BenchConfig(seed=3, track=True, imu_deg=0.8)
    a, b = imu_readings(match, cfg), imu_readings(match, cfg)
    assert all(np.array_equal(u, v) for u, v in zip(a, b))  # seeded by the run's seed
    err = np.array([r - (f.tilt_deg, f.roll_deg) for r, f in zip(a, match)])
    white = err - err.mean(axis=0)
    np.testing.assert_allclose(white.std(axis=0), 0.8 / np.sqrt(2), rtol=0.05)
    assert np.abs(err.mean(axis=0)).max() < 3 * 0.8  # one bias per run, of 1-σ 0.8/√2


@pytest.mark.parametrize("argv, needle", [(["--integrity", "--imu", "0.5"], "--imu does not apply"),
                                          (["--imu", "-1"], "--imu"),
                                          (["--track", "--imu", "0"], "--imu"),
                                          (["--track", "--imu", "x"], "--imu"),
                                          (["--placement", "anywhere"], "--placement needs --track"),
                                          (["--track", "--placement", "nowhere"], "--placement"),
                                          (["--told-sigma", "2", "0.1"], "--told-sigma needs --integrity"),
                                          (["--integrity", "--told-sigma", "x", "0.1"], "--told-sigma"),
                                          (["--integrity", "--told-sigma", "-1", "0.1"], "--told-sigma: camera key"),
                                          (["--integrity", "--told-sigma", "2", "inf"], "--told-sigma: camera key"),
                                          (["-T", "lost_score=0.5"], "they need --track"),
                                          (["--track", "-T", "bogus=1"], "unknown tracker option 'bogus'"),
                                          (["--track", "-T", "fuse_within_sigmas=-1"], "fuse_within_sigmas"),
                                          (["--track", "--integrity", "-T", "lost_score=0.5"], "not --integrity")])
def test_sequence_argument_errors(capsys, argv, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err


def test_track_mode_passes_the_imu_readings(monkeypatch, tmp_path):
    seen = []

    class Stub:
        def __init__(self, locator, **kw):
            self.locator = locator

        def step(self, image, *, heading_deg, odometry=None, timestamp=None, rng=None, attitude_deg=None,
                 attitude_sigma_deg=None):
            seen.append((attitude_deg, attitude_sigma_deg))
            return self.locator.locate(image, heading_deg=heading_deg, rng=rng)

    monkeypatch.setitem(sys.modules, "mapmatch.tracking", types.SimpleNamespace(Tracker=Stub))
    out = tmp_path / "t"
    assert main(["--track", "--frames", "4", "--kidnaps", "0", "--preset", "paper", "--imu", "0.5",
                 "--out", str(out)]) == 0
    assert len(seen) == 4 and all(len(a) == 2 and np.isfinite(a).all() and s == 0.5 for a, s in seen)
    rep = json.loads((out / "report.json").read_text())
    assert rep["settings"]["imu_deg"] == 0.5 and "--imu 0.5" in rep["settings"]["command"]
    assert "attitude reading 0.5°" in (out / "report.md").read_text()


def test_track_mode_passes_the_tracker_options_and_states_them(monkeypatch, tmp_path):
    from mapmatch.tracking import TrackerConfig

    seen = []

    class Stub:
        def __init__(self, locator, **kw):
            self.locator = locator
            seen.append(kw)

        def step(self, image, *, heading_deg, odometry=None, timestamp=None, rng=None):
            return self.locator.locate(image, heading_deg=heading_deg, rng=rng)

    monkeypatch.setitem(sys.modules, "mapmatch.tracking", types.SimpleNamespace(Tracker=Stub, TrackerConfig=TrackerConfig))
    out = tmp_path / "t"
    assert main(["--track", "--frames", "3", "--kidnaps", "0", "--preset", "paper", "-T", "lost_score=0.5",
                 "-T", "recheck_every=null", "-T", "odometry_sigma=[0.02,0.05,1,0.02]", "--out", str(out)]) == 0
    assert seen == [{"rng": 0, "lost_score": 0.5, "recheck_every": None, "odometry_sigma": (0.02, 0.05, 1, 0.02)}]
    rep = json.loads((out / "report.json").read_text())
    assert rep["settings"]["tracker_options"] == {"lost_score": 0.5, "recheck_every": None,
                                                  "odometry_sigma": [0.02, 0.05, 1, 0.02]}
    assert rep["settings"]["command"].endswith(
        " -T lost_score=0.5 -T recheck_every=null -T odometry_sigma=[0.02,0.05,1,0.02]")


def test_single_frames_get_the_same_imu_readings_as_the_tracker(monkeypatch, tmp_path):
    """--imu without --track: every locate is given the frame's true attitude plus the run's
    sensor errors (the ones sequence mode gives the tracker), with the σ of --imu."""
    from mapmatch.locator import Locator
    from mapmatch_soccer_field.bench.config import BenchConfig
    from mapmatch_soccer_field.bench.frames import make_match
    from mapmatch_soccer_field.bench.imu import imu_readings

    seen = []
    real = Locator.locate

    def spy(self, image, **kw):
        seen.append((kw.get("attitude_deg"), kw.get("attitude_sigma_deg")))
        return real(self, image, **kw)

    monkeypatch.setattr(Locator, "locate", spy)
    out = tmp_path / "s"
    assert main(["--frames", "3", "--seed", "4", "--preset", "paper", "--imu", "0.7", "--out", str(out)]) == 0
    want = imu_readings(make_match(BenchConfig(frames=3, seed=4, preset="paper", imu_deg=0.7)),
                        BenchConfig(seed=4, imu_deg=0.7))
    assert len(seen) == 3
    for (att, sig), w in zip(seen, want):
        assert sig == 0.7 and np.allclose(att, w)
    assert "0.7° off the true tilt and roll" in (out / "report.md").read_text()
