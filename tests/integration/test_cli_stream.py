"""``mapmatch locate --images ... [--track]``: JSON lines, one per input frame, errors in-stream
(exit status 1 when a frame failed, 0 with ``--allow-failures``)."""

from __future__ import annotations

import json
import math

import cv2
import pytest

from mapmatch.cli import main
from mapmatch.tracking import predict_pose
from mapmatch_soccer_field.plugin import default_camera, render
from mapmatch.testing import camera_file

START = (-1.5, 0.8, -20.0)
STEP = (0.15, 0.0, 3.0)


@pytest.fixture(scope="module")
def stream_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("frames")
    pose, poses = START, []
    for i in range(3):
        poses.append(pose)
        img = render(default_camera(), x=pose[0], y=pose[1], heading_deg=pose[2], rng=i)
        cv2.imwrite(str(d / f"f{i}.png"), img)
        pose = tuple(predict_pose(pose, STEP))
    (d / "f1_corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    return d, poses


def _lines(capsys):
    out = capsys.readouterr().out
    return [json.loads(ln) for ln in out.splitlines() if ln.strip()]


def _close(rec, pose):
    return math.hypot(rec["x"] - pose[0], rec["y"] - pose[1]) < 0.3


def test_directory_stream_with_a_corrupt_file(stream_dir, capsys):
    d, poses = stream_dir
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--images", str(d), "--heading-deg", "-15", "--seed", "1"]) == 1
    out = capsys.readouterr()
    recs = [json.loads(ln) for ln in out.out.splitlines() if ln.strip()]
    assert "1 of 4 frames failed" in out.err
    assert len(recs) == 4 and [r["index"] for r in recs] == [0, 1, 2, 3]
    bad = [r for r in recs if "error" in r]
    assert len(bad) == 1 and bad[0]["source"].endswith("f1_corrupt.png") and "decode" in bad[0]["error"]
    assert bad[0]["index"] == 2  # natural order: f0, f1, f1_corrupt, f2
    good = [r for r in recs if "error" not in r]
    assert [r["source"].rsplit("/", 1)[1] for r in good] == ["f0.png", "f1.png", "f2.png"]
    assert all(-1 <= r["score"] <= 1 and r["evaluations"] > 0 for r in good)
    assert _close(good[0], poses[0])  # the compass prior only fits frame 0 well


def test_glob_stream(stream_dir, capsys):
    d, poses = stream_dir
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--images", str(d / "f[02].png"), "--heading-deg", "-15"]) == 0
    recs = _lines(capsys)
    assert [r["source"].rsplit("/", 1)[1] for r in recs] == ["f0.png", "f2.png"]
    assert "error" not in recs[0] and _close(recs[0], poses[0])


def test_track_stream_uses_the_tracker(stream_dir, capsys):
    d, poses = stream_dir
    assert main(["locate", "--camera", camera_file(d, "soccer_field"), "--images", str(d / "f?.png"), "--heading-deg", "-15", "--track"]) == 0
    recs = _lines(capsys)
    assert [r["mode"] for r in recs] == ["global", "track", "track"]
    assert all(_close(r, p) for r, p in zip(recs, poses)), recs
    assert recs[1]["evaluations"] * 5 < recs[0]["evaluations"]
    assert isinstance(recs[1]["hypotheses"], list) and recs[1]["hypotheses"][0]["x"] == recs[1]["x"]


def test_stream_errors_before_the_stream_exit_2(tmp_path, capsys):
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(tmp_path / "none*.png"), "--heading-deg", "0"]) == 2
    assert "no frames found" in capsys.readouterr().err
    assert main(["locate", "--track", "--heading-deg", "0"]) == 2
    assert "--track needs --images" in capsys.readouterr().err
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(tmp_path)]) == 2
    assert "no frames found" in capsys.readouterr().err  # an empty directory (no compass is no error)


def test_frame_data_gives_each_frame_its_readings(stream_dir, tmp_path, capsys):
    """A robot's log beside the frames: line i is frame i's compass, odometry, timestamp and
    attitude reading. A bad line is an error record for its frame; the stream goes on."""
    d, poses = stream_dir
    log = tmp_path / "log.jsonl"
    lines = [{"heading_deg": poses[i][2] + 4.0, "timestamp": 0.1 * i} for i in range(3)]
    lines[1].update(odometry=list(STEP), attitude_deg=[30.0, 0.0], attitude_sigma_deg=0.5)
    lines[2].update(odometry=list(STEP), bogus=1)
    log.write_text("\n".join(json.dumps(x) for x in lines) + "\n")
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(d / "f?.png"), "--track", "--frame-data", str(log)]) == 1
    recs = _lines(capsys)
    assert [r.get("mode") for r in recs] == ["global", "track", None]
    assert all(_close(r, p) for r, p in zip(recs[:2], poses)) and recs[1]["timestamp"] == 0.1
    assert "unknown key(s) bogus" in recs[2]["error"]
    assert [r["index"] for r in recs] == [0, 1, 2] and recs[1]["track_step"] == 1
    # without --track each frame is located with its own compass reading; a short log runs out
    log.write_text(json.dumps(lines[0]) + "\n\n" + json.dumps({"heading_deg": "north"}) + "\n")
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(d / "f?.png"), "--heading-deg", str(poses[1][2]),
                 "--frame-data", str(log), "--allow-failures"]) == 0
    recs = _lines(capsys)
    assert _close(recs[0], poses[0]) and _close(recs[1], poses[1])  # an empty line: --heading-deg
    assert "north" in recs[2]["error"] and "heading" in recs[2]["error"]
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(d / "f?.png"),
                 "--frame-data", str(log)]) == 1
    recs = _lines(capsys)  # a frame without a compass reading is searched over every heading
    assert recs[1]["ambiguous"] == "symmetry" and "north" in recs[2]["error"]
    log.write_text(json.dumps(lines[0]) + "\n[1, 2]\n")
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(d / "f?.png"), "--track", "--frame-data", str(log)]) == 1
    recs = _lines(capsys)
    assert "must be a JSON object" in recs[1]["error"] and "no line for frame 2" in recs[2]["error"]
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(d), "--frame-data", str(tmp_path / "missing.jsonl")]) == 2
    assert "cannot read --frame-data" in capsys.readouterr().err
    assert main(["locate", "--heading-deg", "0", "--frame-data", str(log)]) == 2
    assert "--frame-data needs --images" in capsys.readouterr().err


def test_video_stream(stream_dir, tmp_path, capsys):
    d, poses = stream_dir
    path = tmp_path / "walk.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (640, 480))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write mp4")
    for i in range(3):
        writer.write(cv2.imread(str(d / f"f{i}.png")))
    writer.release()
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(path), "--heading-deg", "-15", "--track"]) == 0
    recs = _lines(capsys)
    assert [r["source"].rsplit("#", 1)[1] for r in recs] == ["0", "1", "2"]
    assert [r["index"] for r in recs] == [0, 1, 2]
    assert [r["stamp"] for r in recs] == pytest.approx([0.0, 0.1, 0.2])  # the container's clock
    assert "error" not in recs[0] and _close(recs[0], poses[0])


@pytest.mark.parametrize("start, side", [("own_half", -1), ("opponent_half", 1), ("1.5,-0.8,160", 1)])
def test_start_region_picks_the_twin_without_a_compass(stream_dir, capsys, start, side):
    """No compass: the walk at (−1.5, 0.8) and its twin under the field's half turn fit alike;
    ``--start`` (a half, or a start pose near the twin) decides which one is tracked."""
    d, poses = stream_dir
    assert main(["locate", "--camera", camera_file(d.parent, "soccer_field"), "--images", str(d / "f?.png"), "--track",
                 "--start", start, "--seed", "1"]) == 0
    recs = _lines(capsys)
    assert len(recs) == 3
    for r, (x, y, _) in zip(recs, poses):
        assert math.hypot(r["x"] - side * -x, r["y"] - side * -y) < 0.3, (r["x"], r["y"])


def test_start_region_errors_exit_2(stream_dir, capsys):
    d, _ = stream_dir
    cam = camera_file(d.parent, "soccer_field")
    assert main(["locate", "--camera", cam, "--images", str(d / "f?.png"), "--start", "own_half"]) == 2
    assert "it needs --track" in capsys.readouterr().err
    assert main(["locate", "--camera", cam, "--images", str(d / "f?.png"), "--track", "--start", "left"]) == 2
    assert "start region" in capsys.readouterr().err
