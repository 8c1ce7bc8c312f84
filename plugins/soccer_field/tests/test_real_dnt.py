"""Real NAO images (robocup_dnt2013): a camera calibrated on some images locates the others.

The truth is the data set's: poses placed by hand (a few cm, a few degrees) and clicked field
features. Skipped when ``../shared/data`` is not beside the repository.
"""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.errors import MapmatchError
from mapmatch.testing import shared_data
from mapmatch_soccer_field.bench.dnt import associated_landmarks, clicked_pose, read_dnt
from mapmatch_soccer_field.bench.real import (CALIBRATION_IMAGES, FIELD, RealConfig, calibrate_dnt, locate_static,
                                              seen_camera, static_targets, track_walk, truth_check)
from mapmatch_soccer_field.field import field_model

ROOT = shared_data(__file__) / "robocup_dnt2013"
pytestmark = pytest.mark.skipif(not (ROOT / "index.csv").is_file(),
                                reason=f"the real NAO images are not at {ROOT} (shared/data beside the repository)")


@pytest.fixture(scope="module")
def images():
    return read_dnt(ROOT)


@pytest.fixture(scope="module")
def calibrated(images):
    return calibrate_dnt(images, CALIBRATION_IMAGES)


def test_the_data_set_is_read_whole(images):
    sets = {s: sum(i.set == s for i in images) for s in ("static_qvga", "straightwalk", "triwalk")}
    assert sets == {"static_qvga": 64, "straightwalk": 30, "triwalk": 38}
    assert len(static_targets(images)) == 32
    first = next(i for i in images if i.set == "static_qvga" and i.index == 1)
    assert (first.x, first.y, first.heading_deg) == (0.0, 0.0, 0.0)
    assert first.head_deg[0] == pytest.approx(np.degrees(-0.541544))
    assert [k for k, _, _ in first.clicks] == list("XLLTTGGUU")


def test_calibration_on_other_images_fits_their_lines(images, calibrated):
    assert not set(CALIBRATION_IMAGES) & {i.name for i in static_targets(images)}
    v, s = calibrated.values, calibrated.sigma
    cam = seen_camera(calibrated.camera, static_targets(images))
    # the README's camera: 0.45–0.5 m high, 10–15° down at the images' head pitch, fx ≈ 272 px
    assert 0.44 <= v["height_m"] <= 0.52 and 10.0 <= cam.tilt_deg <= 16.0 and 255 <= v["focal_px"] <= 305
    assert calibrated.line_median_m < 0.025 and calibrated.line_inliers > 0.9
    assert s["tilt_deg"] < 1.0 and s["height_m"] < 0.03


def test_the_calibrated_camera_reprojects_the_clicked_features(images, calibrated):
    """Independent of the lines: the clicked features of the evaluated images, at their placed
    poses, reproject within a placement's error (a few degrees: ~15 px at 272 px)."""
    field = field_model(FIELD)
    err = []
    for img in static_targets(images):
        cam = calibrated.camera.with_attitude(calibrated.camera.tilt_deg + img.head_deg[0], calibrated.camera.roll_deg)
        for lm in associated_landmarks(img, field, calibrated.camera):
            uv, _ = cam.project(np.array([[lm.x, lm.y, lm.z]]), x=img.x, y=img.y,
                                heading_deg=img.heading_deg + img.head_deg[1])
            err.append(float(np.hypot(*(uv[0] - (lm.u, lm.v)))))
    assert len(err) > 150 and np.median(err) < 15.0


def test_static_images_are_located_with_the_calibrated_camera(images, calibrated):
    targets = static_targets(images)
    loc = Locator("soccer_field", camera=seen_camera(calibrated.camera, targets), field=FIELD)
    recs = locate_static(loc, calibrated.camera, targets, compass=True)
    rate = np.mean([r["ok"] for r in recs])
    assert rate >= 0.9, [r["image"] for r in recs if not r["ok"]]
    good = [r["pos_err_m"] for r in recs if r["ok"]]
    assert np.median(good) < 0.12


def test_without_a_compass_the_right_pose_or_its_twin_is_found(images, calibrated):
    """No compass: every heading is searched; the placed pose is the answer, one of its
    hypotheses, or the twin of one under the field's half turn."""
    targets = static_targets(images)
    loc = Locator("soccer_field", camera=seen_camera(calibrated.camera, targets), field=FIELD)
    recs = locate_static(loc, calibrated.camera, targets, compass=False)
    assert np.mean([r["up_to_symmetry"] for r in recs]) >= 0.9, [r["image"] for r in recs if not r["ok"]]


def test_the_straight_walk_is_tracked_with_noisy_odometry(images, calibrated):
    """The walk along the x axis: the first frame with the placed heading as its compass, the
    others with odometry from the placed poses' differences plus noise (the end of the walk,
    past the goal's penalty area, sees no line: not every frame holds)."""
    targets = static_targets(images)
    seq = sorted((i for i in images if i.set == "straightwalk"), key=lambda i: i.index)
    loc = Locator("soccer_field", camera=seen_camera(calibrated.camera, targets), field=FIELD)
    recs = track_walk(loc, calibrated.camera, seq, seed=0, frame_s=1.0)
    assert len(recs) == 30 and np.mean([r["ok"] for r in recs[:25]]) >= 0.9
    assert np.median([r["pos_err_m"] for r in recs if r["ok"]]) < 0.2


def test_the_clicks_give_the_placed_poses_back_and_flag_the_walks_doubtful_ones(images, calibrated):
    """The pose fitted to the clicks alone (solvePnP): on the static images a median of a few
    cm from the placed pose; on the straight walk its first seven frames lie 20 cm behind
    their recorded pose while frames 8–17 agree within 5 cm (the recorded walk is off there,
    not the locator); after the triwalk's turn the recorded poses hold (000020–000023)."""
    mount = calibrated.camera
    field = field_model(FIELD)
    img = next(i for i in images if i.set == "static_qvga" and i.name == "000053")  # 16 clicks
    c = clicked_pose(img, field, mount)
    assert c.clicks >= 12 and c.rms_px < 3.0 and c.gap_m < 0.2 and abs(c.heading_deg - 180.0) < 5.0
    walks = {n: sorted((i for i in images if i.set == n), key=lambda i: i.index) for n in ("straightwalk", "triwalk")}
    check = truth_check(mount, static_targets(images), walks)
    assert check["static"]["images"] >= 20 and check["static"]["median_m"] < 0.1
    assert 0.08 < check["threshold_m"] < 0.25
    sw, tw = check["walks"]["straightwalk"], check["walks"]["triwalk"]
    assert all(sw[f"{k:06d}"]["doubtful"] and 0.15 < sw[f"{k:06d}"]["gap_m"] < 0.3 for k in range(1, 8))
    assert all(sw[f"{k:06d}"]["gap_m"] < 0.06 for k in range(8, 18))
    assert not any(tw[f"{k:06d}"]["doubtful"] for k in range(20, 24))
    assert clicked_pose(next(i for i in images if i.set == "triwalk" and i.index == 38), field, mount) is None


def test_the_triwalk_is_held_on_odometry_past_the_cable(images, calibrated):
    """After the turn at (0, 2) a cable on the carpet passes for a line (000020–000025): the
    soccer tracker keeps the track on odometry there (mode 'predict': a fix 3 σ off its prediction
    set aside, 'innovation'; an unsure answer elsewhere, 'unsure'; 'held' for at most
    ``hold_confident_frames`` = 5 frames) instead of taking the fits that put the sideline on the
    cable, 0.4–0.5 m off."""
    targets = static_targets(images)
    seq = sorted((i for i in images if i.set == "triwalk"), key=lambda i: i.index)
    loc = Locator("soccer_field", camera=seen_camera(calibrated.camera, targets), field=FIELD)
    recs = track_walk(loc, calibrated.camera, seq, seed=0, frame_s=1.0)
    after = recs[19:24]
    assert 1 <= sum(r.get("reason") == "held" for r in recs[19:25]) <= 5
    assert {"innovation", "unsure"} <= {r.get("reason") for r in recs[19:25]}
    assert all(r["pos_err_m"] < 0.3 for r in after)
    loose = track_walk(loc, calibrated.camera, seq, seed=0, frame_s=1.0, hold_confident_frames=0,
                       innovation_sigmas=None)
    assert min(r["pos_err_m"] for r in loose[19:24]) > 0.35  # neither held nor gated: the cable wins


def test_the_real_bench_states_its_options_and_refuses_a_bad_frame_time(tmp_path):
    cfg = RealConfig(root=ROOT, out=tmp_path, options={"min_extent_px": 5}, frame_s=0.5)
    assert cfg.command().endswith("-O min_extent_px=5 --frame-s 0.5")
    with pytest.raises(MapmatchError, match="frame_s"):
        RealConfig(root=ROOT, frame_s=0.0)
    told = RealConfig(root=ROOT, out=tmp_path, tracker_options={"fuse_within_sigmas": None, "box_m": 0.5})
    assert told.command().endswith(" -T fuse_within_sigmas=null -T box_m=0.5")
    with pytest.raises(MapmatchError, match="--frame-s"):
        RealConfig(root=ROOT, tracker_options={"frame_s": 0.5})


def test_head_angles_per_frame_turn_the_calibrated_mount(images, calibrated, tmp_path, capsys):
    """``--frame-data`` with each frame's head pitch and yaw and a camera.json of the mount (the
    camera at head angles zero, 45° down): the images, taken 31° above it, are located; the
    same mount without the head angles is 31° off and mostly wrong."""
    import json
    import math

    from mapmatch.cli import main

    picked = static_targets(images)[::4]
    for k, img in enumerate(picked):
        (tmp_path / f"f{k}.png").symlink_to(img.path)
    (tmp_path / "mount.json").write_text(json.dumps(calibrated.camera.to_dict()))

    def located(rows):
        (tmp_path / "frames.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        main(["locate", "--images", str(tmp_path / "f?.png"), "--camera", str(tmp_path / "mount.json"),
              "--field", FIELD, "--frame-data", str(tmp_path / "frames.jsonl"), "--json"])
        recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        return [("error" not in r and r.get("x") is not None and math.hypot(r["x"] - i.x, r["y"] - i.y) <= 0.3
                 and abs((r["heading_deg"] - i.heading_deg + 180) % 360 - 180) <= 15) for r, i in zip(recs, picked)]

    with_head = located([{"heading_deg": i.heading_deg, "head_deg": list(i.head_deg)} for i in picked])
    without = located([{"heading_deg": i.heading_deg} for i in picked])
    assert sum(with_head) >= 6 and sum(without) <= 3, (with_head, without)


def test_the_real_bench_tracks_the_walks_with_the_tracker_options_given(tmp_path, capsys):
    """``mapmatch bench --real DIR -T fuse_within_sigmas=null``: the walks' tracker restarts on
    the unsure answer after the triwalk's corner (000026, 0.34 m off) instead of fusing it, and
    the report states the option in its command."""
    import json

    from mapmatch_soccer_field.bench import main

    out = tmp_path / "real"
    assert main(["--real", str(ROOT), "--seed", "0", "-T", "fuse_within_sigmas=null", "--out", str(out)]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["settings"]["command"].endswith(" -T fuse_within_sigmas=null")
    rec = {r["image"]: r for r in rep["walks"]["triwalk"]["records"]}["000026"]
    assert rec["mode"] == "global" and rec["pos_err_m"] > 0.3
    assert main(["--real", str(ROOT), "-T", "frame_s=0.5", "--out", str(out)]) == 2
    assert "--frame-s" in capsys.readouterr().err
