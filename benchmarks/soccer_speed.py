"""One-core CPU time per stage of the soccer single frame, on the default bench's frames.

The frames are those of ``mapmatch bench --plugin soccer_field --frames N --seed S`` (the
simulated match, its jittered camera, compass prior and locate seeds). Each is rendered
first, then located by ``Locator("soccer_field")`` with one OpenCV thread, ``--repeat``
times; per frame and stage the least time counts (another job on a shared machine only
ever adds time). Times are CPU times of this process (``time.process_time``): the
matcher's per-stage clock is read as CPU time for the run. Printed: median and p90 per
stage (ms, a Markdown table), and the success rate on the oracle's solvable frames
(≤ 30 cm and ≤ 15°).

Usage::

    python benchmarks/soccer_speed.py --frames 100 --seed 0
    python benchmarks/soccer_speed.py --frames 100 -O swarm_patience=0   # a Locator option
    python benchmarks/soccer_speed.py --frames 100 --profile   # also the cProfile's top functions
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
import types

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import mapmatch.matcher.matcher as matcher_module  # noqa: E402
from mapmatch import Locator  # noqa: E402
from mapmatch.bench.arguments import non_negative_int, positive_int  # noqa: E402
from mapmatch.bench.metrics import angle_error_deg, position_error_m, success  # noqa: E402
from mapmatch.cli import parse_key_values  # noqa: E402
from mapmatch.errors import MapmatchError  # noqa: E402
from mapmatch_soccer_field.bench.config import BenchConfig  # noqa: E402
from mapmatch_soccer_field.bench.frames import FrameWorker, make_match  # noqa: E402

STAGES = ("extract", "ipm", "heading", "optimise", "refine", "total")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=positive_int, default=100, help="frames of the bench's match (default 100)")
    ap.add_argument("--seed", type=non_negative_int, default=0, help="the bench's seed (default 0)")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--option", "-O", action="append", default=[], metavar="KEY=VALUE",
                    help="a Locator option (repeatable; values as mapmatch's -O reads them: JSON, else text)")
    ap.add_argument("--repeat", type=positive_int, default=3, help="locates per frame; the least time counts (default 3)")
    ap.add_argument("--profile", action="store_true", help="print cProfile's 25 costliest functions")
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    cfg = BenchConfig(frames=a.frames, seed=a.seed, preset=a.preset)
    worker = FrameWorker(cfg, locate=False)
    frames = []
    for f in make_match(cfg):
        rec = worker(f)
        frames.append((f, rec["image"], rec["oracle_solvable"] > 0))
    try:
        opts = parse_key_values(a.option, flag="-O")
    except MapmatchError as exc:
        ap.error(str(exc))
    loc = Locator("soccer_field", camera=cfg.camera(), preset=a.preset, **opts)
    # the matcher's stage clock as this process's CPU time (the swap is this script's alone)
    matcher_module.time = types.SimpleNamespace(perf_counter=time.process_time)
    loc.locate(frames[0][1], heading_deg=frames[0][0].prior_deg, rng=0)  # warm caches and imports
    prof = cProfile.Profile() if a.profile else None
    rows, cpu, ok, solv = [], [], 0, 0
    for f, img, solvable in frames:
        least, r = None, None
        for _ in range(max(1, a.repeat)):
            c0 = time.process_time()
            if prof is not None:
                prof.enable()
            try:
                r = loc.locate(img, heading_deg=f.prior_deg, rng=f.locate_seed)
            except MapmatchError:
                r = None
            if prof is not None:
                prof.disable()
            spent = 1000.0 * (time.process_time() - c0)
            row = np.array([spent] + ([r.timings_ms.get(k, 0.0) for k in STAGES] if r is not None else []))
            least = row if least is None else np.minimum(least, row)
        cpu.append(float(least[0]))
        solv += solvable
        if r is None:
            continue
        rows.append(least[1:])
        good = bool(success(position_error_m(r.x, r.y, f.x, f.y), angle_error_deg(r.heading_deg, f.heading_deg)))
        ok += good and solvable
    t = np.array(rows)
    print(f"{len(frames)} frames (seed {a.seed}), preset {a.preset}, options {opts or '{}'}; "
          f"CPU ms per frame (least of {a.repeat}), median / p90")
    print("| stage | median | p90 |\n| --- | --- | --- |")
    for j, k in enumerate(STAGES):
        print(f"| {k} | {np.median(t[:, j]):.2f} | {np.percentile(t[:, j], 90):.2f} |")
    print(f"| locate (CPU, from outside) | {np.median(cpu):.2f} | {np.percentile(cpu, 90):.2f} |")
    print(f"success on solvable frames: {ok}/{solv} = {ok / max(solv, 1):.1%}")
    if prof is not None:
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
    return 0


if __name__ == "__main__":
    sys.exit(main())
