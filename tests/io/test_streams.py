"""Streams that never misalign, and one output schema for every record."""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mapmatch import LocateResult, MapmatchError
from mapmatch.cli import main
from mapmatch.cli.common import read_tracker_file, tracker_options
from mapmatch.geometry import Camera
from mapmatch.io.frames import FrameInput, frame_readings, frame_source, natural_key
from mapmatch.io.poses import compose_odometry
from mapmatch.io.records import RECORD_SEPARATOR
from mapmatch.io.schema import OUTPUT_SCHEMA, schema_text
from mapmatch.io.stream import StreamLocator
from mapmatch.result import AttitudeCorrection
from mapmatch.tracking import predict_pose
from mapmatch.testing import camera_file

jsonschema = pytest.importorskip("jsonschema")
VALIDATOR = jsonschema.Draft202012Validator(OUTPUT_SCHEMA)
DOCS = Path(__file__).resolve().parents[2] / "docs"
CAMERA = {"width": 64, "height": 48, "fx": 32.0, "fy": 32.0, "cx": 31.5, "cy": 23.5, "height_m": 0.6,
          "tilt_deg": 30.0}


def _valid(rec: dict) -> dict:
    errors = sorted(VALIDATOR.iter_errors(rec), key=str)
    assert not errors, (errors[0].message, rec)
    return rec


def _lines(out: str) -> list[dict]:
    return [json.loads(ln) for ln in out.splitlines() if ln.strip()]


class EchoLocator:
    """A stand-in for a Locator that answers at once: x is the frame's compass reading, y the
    image's first pixel (so a record shows which line and which image it was given)."""

    camera = Camera.from_dict(CAMERA)

    def locate(self, image, *, heading_deg, rng=None, **_):
        return LocateResult(x=float(heading_deg), y=float(image[0, 0, 0]), heading_deg=10.0, score=0.5,
                            evaluations=1, confident=True, covariance=np.diag([1e-9, 4e-10, 1e-3]),
                            attitude=AttitudeCorrection(0.5, -0.25, 1.01))


def test_schema_file_is_current():
    assert (DOCS / "output.schema.json").read_text(encoding="utf-8") == schema_text(), \
        "run: python -m mapmatch.io.schema > docs/output.schema.json"


def test_records_validate_and_keep_full_precision():
    engine = StreamLocator(EchoLocator(), heading_deg=3.0, frame_id="field")
    img = np.full((48, 64, 3), 7, np.uint8)
    rec = _valid(engine.process(FrameInput(4, "f004.png", lambda: img, stamp=1.25)))
    assert rec["index"] == 4 and rec["source"] == "f004.png" and rec["stamp"] == 1.25 and rec["frame_id"] == "field"
    assert rec["covariance"][0][0] == 1e-9 and rec["covariance"][1][1] == 4e-10  # no rounding to 0
    assert rec["z_m"] == pytest.approx(0.606) and rec["pitch_deg"] == 30.5 and rec["roll_deg"] == -0.25
    assert json.loads(json.dumps(rec)) == rec
    bad = _valid(engine.process(FrameInput(5, "f005.png", error="cannot decode")))
    assert bad["error"] == "cannot decode" and bad["index"] == 5
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**rec, "index": -1}, OUTPUT_SCHEMA)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**bad, "x": 1.0}, OUTPUT_SCHEMA)


def test_real_records_validate(tmp_path, capsys):
    """The records the CLI writes: one frame, a tracked stream with a bad frame."""
    from mapmatch_soccer_field.plugin import default_camera, render

    for i, pose in enumerate([(-1.5, 0.8, -20.0), (-1.35, 0.75, -17.0)]):
        cv2.imwrite(str(tmp_path / f"frame_{i}.png"), render(default_camera(), x=pose[0], y=pose[1],
                                                             heading_deg=pose[2], rng=i))
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--image", str(tmp_path / "frame_0.png"), "--heading-deg", "-15", "--json"]) == 0
    one = _valid(json.loads(capsys.readouterr().out))
    assert one["index"] == 0 and one["source"].endswith("frame_0.png")
    (tmp_path / "frame_1b.png").write_bytes(b"not a png")
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(tmp_path), "--heading-deg", "-15", "--track",
                 "-T", "recheck_every=null"]) == 1
    recs = [_valid(r) for r in _lines(capsys.readouterr().out)]
    assert [r["index"] for r in recs] == [0, 1, 2] and "error" in recs[2]
    assert [r.get("mode") for r in recs[:2]] == ["global", "track"]


def test_natural_order_pairs_frames_with_their_lines(tmp_path):
    names = ["frame_10.png", "frame_2.png", "Frame_1.png", "frame_2b.png", "frame_0010.png"]
    # equal numbers (10, 0010) fall back to the name itself: a total, stable order
    assert sorted(names, key=natural_key) == ["Frame_1.png", "frame_2.png", "frame_2b.png", "frame_0010.png",
                                              "frame_10.png"]
    for i, n in enumerate(names):
        cv2.imwrite(str(tmp_path / n), np.full((48, 64, 3), i, np.uint8))
    frames = list(frame_source(str(tmp_path)))
    assert [Path(f.source).name for f in frames] == sorted(names, key=natural_key)
    assert [f.index for f in frames] == list(range(5))


# ----------------------------------------------------------------- fuzzing
def _video(path: Path, n: int) -> bool:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    if not w.isOpened():
        return False
    for i in range(n):
        w.write(np.full((48, 64, 3), 10 * i % 250, np.uint8))
    w.release()
    return True


names = st.lists(st.tuples(st.sampled_from(["f", "frame_", "IMG", "a"]), st.integers(0, 120),
                           st.sampled_from(["good", "good", "corrupt", "empty", "text"])),
                 min_size=1, max_size=7, unique_by=lambda t: (t[0], t[1]))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(files=names, with_log=st.booleans(), bad_line=st.integers(-1, 6))
def test_fuzz_directories_every_record_is_its_input(files, with_log, bad_line):
    """Unsorted names, corrupt and empty files, a log with a bad line: record i is input i."""
    with tempfile.TemporaryDirectory() as td:
        d = Path(td)
        for stem, num, kind in files:
            p = d / f"{stem}{num}.png"
            if kind == "good":
                cv2.imwrite(str(p), np.full((48, 64, 3), num, np.uint8))
            else:
                p.write_bytes({"corrupt": b"\x89PNG\r\n\x1a\n broken", "empty": b"", "text": b"hello"}[kind])
        order = sorted((p.name for p in d.iterdir()), key=lambda n: natural_key(str(d / n)))
        log = None
        if with_log:
            log = d.parent / f"{d.name}.jsonl"
            lines = [json.dumps({"heading_deg": float(i)}) if i != bad_line else "{bad" for i in range(len(order))]
            log.write_text("\n".join(lines) + "\n")
        engine = StreamLocator(EchoLocator(), heading_deg=-1.0)
        recs = []
        with (open(log) if log else open(__file__)) as fh:
            for fr in frame_source(str(d)):
                line = next(fh) if log else None
                recs.append(engine.process(fr, (lambda line=line, i=fr.index: frame_readings(line, i, "log"))
                                           if log else None))
        if log:
            log.unlink()
        assert [r["index"] for r in recs] == list(range(len(order)))
        assert [Path(r["source"]).name for r in recs] == order
        for i, (r, name) in enumerate(zip(recs, order)):
            kind = next(k for s, n, k in files if f"{s}{n}.png" == name)
            bad = kind != "good" or (with_log and i == bad_line)
            assert ("error" in r) == bad, r
            if not bad:
                num = int("".join(c for c in name if c.isdigit()))
                assert r["y"] == num  # this record read this file
                assert r["x"] == (float(i) if with_log else -1.0)  # and this line


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 12), keep=st.floats(0.0, 1.0))
def test_fuzz_short_and_corrupt_videos_end_with_an_error(n, keep):
    """A video cut anywhere: its frames in order with their times, then an error record for
    the frames it announced and never gave; never a silent early end."""
    with tempfile.TemporaryDirectory() as td:
        path = Path(td) / "v.avi"
        if not _video(path, n):
            pytest.skip("this OpenCV build cannot write MJPG")
        data = path.read_bytes()
        path.write_bytes(data[: max(1, int(len(data) * keep))])
        try:
            frames = list(frame_source(str(path)))
        except MapmatchError as exc:  # cut before the first frame: not a video at all
            assert "cannot open video" in str(exc)
            return
        engine = StreamLocator(EchoLocator(), heading_deg=0.0)
        recs = [engine.process(f) for f in frames]
        assert [r["index"] for r in recs] == list(range(len(recs)))
        assert all(r["source"] == f"{path}#{r['index']}" for r in recs)
        good = [r for r in recs if "error" not in r]
        assert [r["stamp"] for r in good] == pytest.approx([0.1 * r["index"] for r in good])
        if keep == 1.0:
            assert len(good) == len(recs) == n
        if len(good) < n:  # fewer frames than written: the stream says so in its last record
            assert "error" in recs[-1] and str(path) in recs[-1]["error"]


# ------------------------------------------------------------ the tracker
def test_a_failed_frames_odometry_is_carried_once(tmp_path, loc):
    """Frame 2 cannot be read: frame 3 is predicted from frame 1 by both steps; frame 2 of
    the wrong size (read, then refused by the tracker after it moved): by both steps too."""
    from mapmatch_soccer_field.plugin import render

    step = (0.15, 0.0, 3.0)
    pose, imgs = np.array([-1.5, 0.8, -20.0]), []
    for i in range(4):
        imgs.append(render(loc.camera, x=pose[0], y=pose[1], heading_deg=pose[2], rng=i))
        pose = predict_pose(pose, step)
    for bad in (lambda: (_ for _ in ()).throw(MapmatchError("unreadable")), lambda: imgs[2][::2, ::2]):
        engine = StreamLocator(loc, track=True, heading_deg=-15.0)
        recs = []
        for i in range(4):
            read = bad if i == 2 else (lambda i=i: imgs[i])
            recs.append(engine.process(FrameInput(i, f"f{i}", read), {"odometry": step} if i else {}))
        assert "error" in recs[2] and "error" not in recs[3]
        start = (recs[1]["x"], recs[1]["y"], recs[1]["heading_deg"])
        expect = predict_pose(np.array(start), compose_odometry(step, step))
        p = recs[3]["predicted"]
        assert np.allclose([p["x"], p["y"], p["heading_deg"]], expect, atol=1e-9)


def test_tracker_options_from_the_command_line_and_a_file(tmp_path, capsys):
    toml = tmp_path / "tracker.toml"
    toml.write_text('lost_score = 0.3\nodometry_sigma = [0.01, 0.1, 0.5, 0.1]\n[recheck]\nrecheck_every = "none"\n')
    assert read_tracker_file(str(toml)) == {"lost_score": 0.3, "odometry_sigma": (0.01, 0.1, 0.5, 0.1),
                                            "recheck_every": None}
    (tmp_path / "t.json").write_text(json.dumps({"gate": {"jump_m": 0.8}, "box_m": 1.0}))
    args = argparse.Namespace(track=True, tracker_option=["jump_m=0.9", "recheck_every=null"],
                              tracker_config=str(tmp_path / "t.json"))
    assert tracker_options(args) == {"jump_m": 0.9, "box_m": 1.0, "recheck_every": None}
    (tmp_path / "f.png").write_bytes(b"")
    base = ["locate", "--camera", camera_file(tmp_path), "--images", str(tmp_path / "f.png"), "--heading-deg", "0",
            "--track"]
    for extra, needle in [(["-T", "box=1"], "unknown tracker option 'box' (did you mean 'box_m'?)"),
                          (["-T", "lost_score=high"], "lost_score must be a number"),
                          (["-T", "lost_score"], "-T needs KEY=VALUE"),
                          (["--tracker-config", str(tmp_path / "none.toml")], "cannot read --tracker-config"),
                          (["--tracker-config", str(toml), "-T", "fuse=1"], "fuse must be True or False")]:
        assert main(base + extra) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, err
    bad = tmp_path / "bad.toml"
    bad.write_text("[nogroup]\nx = 1\n")
    assert main(base + ["--tracker-config", str(bad)]) == 2
    assert "unknown group [nogroup]" in capsys.readouterr().err
    assert main(["locate", "--camera", camera_file(tmp_path, "soccer_field"), "--images", str(tmp_path / "f.png"), "--heading-deg", "0", "-T", "box_m=1"]) == 2
    assert "need --track" in capsys.readouterr().err


def test_geojson_stream_is_an_rfc8142_text_sequence(flight, tmp_path, capsys):
    (tmp_path / "v0.png").write_bytes((flight / "v0.png").read_bytes())
    (tmp_path / "v1.png").write_bytes(b"corrupt")
    assert main(["locate", "--camera", camera_file(tmp_path, "aerial"), "--map", "demo", "--plugin", "aerial", "--images", str(tmp_path), "--heading-deg", "72", "--geojson"]) == 1
    out = capsys.readouterr().out
    assert out.startswith(RECORD_SEPARATOR) and out.endswith("\n")
    items = [json.loads(t) for t in out.split(RECORD_SEPARATOR)[1:]]
    assert [f["type"] for f in items] == ["Feature", "Feature"]
    good, bad = items
    lon, lat = good["geometry"]["coordinates"]
    assert good["geometry"]["type"] == "Point" and (lat, lon) == (good["properties"].get("lat", lat), lon)
    assert -100 < lon < -99 and 46 < lat < 48 and good["properties"]["index"] == 0
    assert bad["geometry"] is None and bad["properties"]["index"] == 1 and "error" in bad["properties"]
    _valid({**good["properties"], "lat": lat, "lon": lon})
    assert math.isfinite(good["properties"]["x"])
