"""Batch runs on Dask: the stream's records, in input order, resumable, and nothing lost when a
worker is killed mid-run."""

from __future__ import annotations

import json
import logging
import os
import signal

import cv2
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from mapmatch.cli import main  # noqa: E402
from mapmatch.io.batch import BatchSpec, image_items, local_cluster, read_output, run_batch  # noqa: E402
from mapmatch.io.frames import frame_source  # noqa: E402
from mapmatch.io.stream import StreamLocator  # noqa: E402
from mapmatch.tracking import predict_pose  # noqa: E402
from mapmatch.testing import camera_file

N = 14
SPEC = BatchSpec(plugin="soccer_field", heading_deg=-12.0, seed=5)


@pytest.fixture(scope="module")
def client():
    """Two worker processes of one thread, as `mapmatch batch --workers 2` starts them."""
    cluster = local_cluster(2, silence_logs=logging.ERROR)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    from mapmatch_soccer_field.plugin import default_camera, render

    d = tmp_path_factory.mktemp("batch")
    pose = np.array([-1.5, 0.8, -20.0])
    for i in range(N):
        cv2.imwrite(str(d / f"frame_{i}.png"), render(default_camera(), x=pose[0], y=pose[1],
                                                      heading_deg=pose[2], rng=i))
        pose = predict_pose(pose, (0.15, 0.0, 3.0))
    (d / "frame_3.png").write_bytes(b"corrupt")  # a bad frame is a record too
    return d


def _files(d):
    return [f.source for f in frame_source(str(d / "frame_*.png"))]


def _strip(rec):
    return {k: v for k, v in rec.items() if k != "timings_ms"}


def test_batch_records_are_the_streams_in_order_and_a_rerun_skips_them(client, frames, loc, tmp_path):
    out = tmp_path / "results.jsonl"
    s = run_batch(image_items(_files(frames)), spec=SPEC, out=out, client=client, chunk_size=3, total=N)
    recs = read_output(out)
    assert [r["index"] for r in recs] == list(range(N)) and (s.written, s.failed, s.lost) == (N, 1, 0)
    assert "error" in recs[3] and recs[3]["source"].endswith("frame_3.png")
    engine = StreamLocator(loc, heading_deg=-12.0, seed=5)  # what `locate --images` gives, bit for bit
    for fr, rec in zip(frame_source(str(frames / "frame_*.png")), recs):
        assert _strip(engine.process(fr)) == _strip(rec)
    # an interrupted run: some records missing, in the middle too
    kept = [r for r in recs if r["index"] < 5 or r["index"] in (9, 10)]
    out.write_text("".join(json.dumps(r) + "\n" for r in kept) + '{"index": 11, "sour')  # a line cut by a kill
    s = run_batch(image_items(_files(frames)), spec=SPEC, out=out, client=client, chunk_size=3, total=N)
    again = read_output(out)
    assert (s.skipped, s.written) == (7, N - 7)
    assert [r["index"] for r in again] == list(range(N))  # one each, in input order
    assert [_strip(r) for r in again] == [_strip(r) for r in recs]
    s = run_batch(image_items(_files(frames)), spec=SPEC, out=out, client=None, total=N)  # no cluster started
    assert (s.skipped, s.written, s.workers) == (N, 0, 0)


def test_a_killed_worker_loses_nothing(client, frames, tmp_path):
    out = tmp_path / "results.parquet"
    killed = []

    def kill_one(written, _to_do):
        if killed:
            return
        busy = {w: keys for w, keys in client.processing().items() if keys}
        if busy:
            pids = client.run(os.getpid, workers=[next(iter(busy))])
            for pid in pids.values():
                os.kill(pid, signal.SIGKILL)  # mid-chunk: its tasks are rescheduled
                killed.append(pid)

    s = run_batch(image_items(_files(frames)), spec=SPEC, out=out, client=client, chunk_size=2, total=N,
                  on_progress=kill_one)
    assert killed, "no worker was busy to kill"
    recs = read_output(out)
    assert sorted(r["index"] for r in recs) == [r["index"] for r in recs] == list(range(N))
    assert (s.written, s.lost) == (N, 0) and not out.with_name(out.name + ".partial.jsonl").exists()
    import pyarrow.parquet as pq

    table = pq.read_table(out)
    assert table.column("index").to_pylist() == list(range(N))
    assert str(table.schema.field("x").type) == "double" and table.column("error").to_pylist()[3]


def test_batch_command_line(client, frames, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    base = ["batch", "--camera", camera_file(tmp_path), "--images", str(frames / "frame_*.png"), "--heading-deg", "-12",
            "--seed", "5", "--out", str(out)]
    assert main(base + ["--out", str(tmp_path / "r.csv")]) == 2
    assert "must end in .jsonl or .parquet" in capsys.readouterr().err
    assert main(["batch", "--images", str(frames / "frame_*.png"), "--out", str(out)]) == 2  # no compass
    assert "--heading-deg" in capsys.readouterr().err
    assert main(["batch", "--images", str(frames / "frame_*.png"), "--heading-deg", "0", "--out", str(out)]) == 2
    assert "--camera CAMERA.json is required with --images" in capsys.readouterr().err
    assert main(base + ["-O", "bogus=1"]) == 2
    assert "no option(s) bogus" in capsys.readouterr().err
    # a running cluster, given by its scheduler's address, as a real one is
    client.wait_for_workers(2, timeout=60)  # the worker killed above is back
    assert main(base + ["--scheduler", client.scheduler.address, "--out", str(tmp_path / "s.parquet")]) == 1
    err = capsys.readouterr().err
    assert f"{N} frames written" in err and "1 failed" in err and "2 workers" in err
    assert [r["index"] for r in read_output(tmp_path / "s.parquet")] == list(range(N))
    plugins = client.run(lambda dask_worker: list(dask_worker.plugins))
    assert not any(n.startswith("mapmatch-locator") for names in plugins.values() for n in names)  # dropped
    # everything done already (written here by hand): nothing to start
    out.write_text("".join(json.dumps({"index": i, "source": "x", "error": "e"} if i == 3 else
                                      {"index": i, "source": "x"}) + "\n" for i in range(N)))
    assert main(base) == 0  # the failures were counted by the run that wrote them
    assert f"0 frames written to {out} ({N} already there" in capsys.readouterr().err


def test_a_bags_frames_travel_to_the_workers(client, frames, ros, loc, tmp_path):
    from mapmatch.io.batch import bag_items
    from mapmatch.io.frames import FrameInput
    from mapmatch.io.ros import BagFrames

    t0 = 1_700_000_000 * 10**9
    imgs = [cv2.imread(str(frames / f"frame_{i}.png")) for i in (0, 1, 2, 4)]
    stamps = [t0 + i * 10**8 for i in range(len(imgs))]
    ros.write(tmp_path / "bag", [("/cam", t, ros.image(img, t)) for t, img in zip(stamps, imgs)])
    out = tmp_path / "bag.jsonl"
    s = run_batch(bag_items(BagFrames(tmp_path / "bag", image_topic="/cam")), spec=SPEC, out=out, client=client,
                  chunk_size=3)
    recs = read_output(out)
    assert (s.written, s.total) == (4, 4) and [r["index"] for r in recs] == [0, 1, 2, 3]
    assert [r["stamp_ns"] for r in recs] == [t0 + i * 10**8 for i in range(4)]
    engine = StreamLocator(loc, heading_deg=-12.0, seed=5)
    for i, (img, rec) in enumerate(zip(imgs, recs)):
        mine = engine.process(FrameInput(i, rec["source"], lambda img=img: img, stamp=rec["stamp"],
                                         stamp_ns=rec["stamp_ns"]))
        assert _strip(mine) == _strip(rec)
