"""Batch throughput on Dask against one process, on views of the aerial demo map.

Renders ``--frames`` views of the demo map's next season (as the aerial sample does: random
poses, compass prior = truth + N(0, 5°)), then, ``--repeats`` times in turn:

* one process: the worker's own code (:class:`~mapmatch.io.batch.BatchSpec`'s
  StreamLocator, one OpenCV thread) over every frame, reading the files;
* ``mapmatch batch``'s :func:`~mapmatch.io.batch.run_batch` on a LocalCluster of
  ``--workers`` single-threaded processes.

Prints frames/s of each (the batch's from its workers being ready: cluster start and map
builds excluded; also end to end), the ratio of the medians, CPU seconds per frame of the
one process and of the workers (what the cores had to give, whatever else ran), the
machine's load average and CPU pressure (``/proc/pressure/cpu``, the share of time runnable
tasks waited for a core) around each run, and checks that both gave the same poses.

    /work/venv-nav/bin/python benchmarks/batch_throughput.py [--frames 400] [--repeats 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np


def render_frames(d: Path, n: int, seed: int) -> Path:
    from mapmatch_aerial.plugin import default_camera
    from mapmatch_aerial.sim import demo_map, render_view, sample_pose

    views, cam = demo_map(season=1), default_camera()
    lines = []
    for i in range(n):
        gen = np.random.default_rng([seed, i])
        x, y, h = sample_pose(views, cam, rng=gen)
        cv2.imwrite(str(d / f"view_{i:04d}.png"), render_view(views, cam, x=x, y=y, heading_deg=h))
        lines.append({"heading_deg": h + float(gen.normal(0.0, 5.0))})
    log = d / "frame_data.jsonl"
    log.write_text("".join(json.dumps(x) + "\n" for x in lines))
    return log


def pressure() -> float:
    """The CPU pressure ``some avg10`` (percent of the last 10 s that a task waited for a core)."""
    try:
        return float(Path("/proc/pressure/cpu").read_text().split()[1].split("=")[1])
    except (OSError, IndexError, ValueError):
        return float("nan")


def cpu_seconds() -> float:
    """This process's CPU time, user + system, seconds (run on each worker too)."""
    t = os.times()
    return t.user + t.system


def one_process(files: list[str], log: Path, spec) -> tuple[float, list[dict], float]:
    from mapmatch.io.batch import image_items
    from mapmatch.io.frames import FrameInput, frame_readings
    from mapmatch.imageio import read_image

    cv2.setNumThreads(1)
    engine = spec.build()
    t0, c0 = time.perf_counter(), cpu_seconds()
    recs = []
    for it in image_items(files, frame_data=str(log)):
        fr = FrameInput(it["index"], it["source"], (lambda p=it["path"]: read_image(p)))
        recs.append(engine.process(fr, lambda it=it: frame_readings(it["line"], it["index"], str(log))))
    return len(files) / (time.perf_counter() - t0), recs, (cpu_seconds() - c0) / len(files)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk-size", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    import distributed

    from mapmatch.io.batch import BatchSpec, image_items, local_cluster, read_output, run_batch, throughput

    spec = BatchSpec(plugin="aerial", seed=args.seed)
    with tempfile.TemporaryDirectory() as td:
        d = Path(td)
        t = time.perf_counter()
        log = render_frames(d, args.frames, args.seed)
        files = sorted(str(p) for p in d.glob("view_*.png"))
        print(f"rendered {len(files)} views in {time.perf_counter() - t:.1f} s", flush=True)
        single, steady, e2e, loads, cpus = [], [], [], [], []
        for r in range(args.repeats):
            l0, p0 = os.getloadavg()[0], pressure()
            rate, recs, cpu1 = one_process(files, log, spec)
            l1, p1 = os.getloadavg()[0], pressure()
            single.append(rate)
            out = d / f"batch_{r}.jsonl"
            # the LocalCluster run_batch would start, started here to read its workers' CPU times
            t = time.perf_counter()
            cluster = local_cluster(args.workers, silence_logs=logging.ERROR)
            client = distributed.Client(cluster)
            start = time.perf_counter() - t
            try:
                s = run_batch(image_items(files, frame_data=str(log)), spec=spec, out=out, client=client,
                              chunk_size=args.chunk_size, total=len(files))
                c_ready = sum(client.run(cpu_seconds).values())
            finally:
                client.close()
                cluster.close()
            l2, p2 = os.getloadavg()[0], pressure()
            steady.append(throughput(s))
            e2e.append(s.written / (s.t_end - s.t_start + start))
            loads.append((l0, l1, l2, p0, p1, p2))
            got = read_output(out)
            same = all(a["index"] == b["index"] and a.get("x") == b.get("x") and a.get("y") == b.get("y")
                       for a, b in zip(recs, got)) and len(got) == len(recs)
            ok = sum(1 for x in got if "error" not in x)
            cpus.append((cpu1, c_ready / len(files)))
            print(f"repeat {r}: one process {rate:.2f} frames/s ({cpu1 * 1e3:.0f} ms CPU a frame); batch on "
                  f"{s.workers} workers {steady[-1]:.2f} frames/s from ready ({e2e[-1]:.2f} end to end, "
                  f"{start + s.t_ready - s.t_start:.1f} s to start; workers' CPU {1e3 * cpus[-1][1]:.0f} ms a frame, "
                  f"their start included); ratio {steady[-1] / rate:.2f}; same poses: {same}; located "
                  f"{ok}/{len(got)}; load {l0:.2f} → {l1:.2f} → {l2:.2f}; CPU pressure {p0:.0f} → {p1:.0f} → "
                  f"{p2:.0f} %", flush=True)
        ms, mb, me = statistics.median(single), statistics.median(steady), statistics.median(e2e)
        print(f"median: one process {ms:.2f} frames/s, batch {mb:.2f} frames/s from ready ({me:.2f} end to end); "
              f"ratio of medians {mb / ms:.2f} (end to end {me / ms:.2f}); CPU a frame: one process "
              f"{1e3 * statistics.median(c[0] for c in cpus):.0f} ms, workers "
              f"{1e3 * statistics.median(c[1] for c in cpus):.0f} ms; cores {os.cpu_count()}; load "
              f"{min(x for l in loads for x in l[:3]):.2f}–{max(x for l in loads for x in l[:3]):.2f}; CPU pressure "
              f"{min(x for l in loads for x in l[3:]):.0f}–{max(x for l in loads for x in l[3:]):.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
