"""Single-frame global localisation on random poses, the way issue 2's acceptance runs it.

Uniformly random poses over the field (x ∈ [−4.5, 4.5], y ∈ [−3, 3], any heading), the
640 × 480 / fx = 320 / 0.6 m / 30° camera with unannounced jitter of height, tilt and
roll, and a compass prior with σ = 10°. Frames come from the project's renderer
(``--renderer render``: robots, ball, texture, noise) or from the deliberately plain
second renderer of the test suite (``--renderer plain``). Success is the paper's
criterion: ≤ 30 cm and ≤ 15°. Each frame is also judged by the bench's oracle (exact
visible line points of the actual camera, exact heading, exhaustive search): success is
printed over all frames and over the solvable ones.

Usage::

    python benchmarks/soccer_single_frame.py --frames 200 --jitter-deg 0.5 --renderer render
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from mapmatch import Locator, MapmatchError  # noqa: E402
from mapmatch.geometry import angle_diff_deg  # noqa: E402
from mapmatch_soccer_field import field_model  # noqa: E402
from mapmatch_soccer_field.bench.oracle import ORACLE_SPACING_M, oracle  # noqa: E402
from mapmatch_soccer_field.mapsource import FieldMap  # noqa: E402
from mapmatch_soccer_field.sim import plain_frame, render_frame, visible_line_points  # noqa: E402


def cases(n: int, *, jitter_deg: float, compass_deg: float, seed: int):
    """Random poses with their jittered cameras and compass priors."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        x, y, h = rng.uniform(-4.5, 4.5), rng.uniform(-3.0, 3.0), rng.uniform(-180.0, 180.0)
        jit = {"height_m": 0.6 + rng.normal(0, 0.0133 * jitter_deg), "tilt_deg": 30 + rng.normal(0, jitter_deg),
               "roll_deg": rng.normal(0, jitter_deg)}
        yield i, x, y, h, jit, h + rng.normal(0, compass_deg)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--jitter-deg", type=float, default=0.5, help="σ of tilt and roll jitter (height: 1.3 cm/°)")
    ap.add_argument("--compass-deg", type=float, default=10.0, help="σ of the compass prior")
    ap.add_argument("--renderer", choices=("render", "plain"), default="render")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--optimiser", default="pso")
    ap.add_argument("--seed", type=int, default=123)
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    field = field_model("spl")
    loc = Locator("soccer_field", preset=a.preset, optimiser=a.optimiser)
    oracle_grid = FieldMap(field, search_margin_m=field.border).grid()
    ok, ok_solvable, solvable, errs, herrs, ms = 0, 0, 0, [], [], []
    t0 = time.perf_counter()
    for i, x, y, h, jit, prior in cases(a.frames, jitter_deg=a.jitter_deg, compass_deg=a.compass_deg, seed=a.seed):
        cam = loc.camera.with_(**jit)
        pts = visible_line_points(field, cam, x=x, y=y, heading_deg=h, spacing_m=ORACLE_SPACING_M, max_range_m=4.5)
        is_solvable = oracle(oracle_grid, pts, x=x, y=y, heading_deg=h)["solvable"] > 0
        solvable += is_solvable
        draw = render_frame if a.renderer == "render" else plain_frame
        img = draw(field, cam, x=x, y=y, heading_deg=h, rng=i)
        try:
            r = loc.locate(img, heading_deg=prior, rng=i)
        except MapmatchError:
            continue  # counts as a failure
        e, he = math.hypot(r.x - x, r.y - y), abs(float(angle_diff_deg(r.heading_deg, h)))
        ms.append(r.timings_ms["total"])
        if e <= 0.30 and he <= 15:
            ok, errs, herrs = ok + 1, errs + [e], herrs + [he]
            ok_solvable += is_solvable
    print(f"{a.renderer} {a.preset}/{a.optimiser} jitter {a.jitter_deg}° compass {a.compass_deg}°: "
          f"success {ok}/{a.frames} = {ok / a.frames:.1%} "
          f"(solvable frames: {ok_solvable}/{solvable} = {ok_solvable / max(solvable, 1):.1%}), "
          f"mean error {100 * np.mean(errs):.1f} cm, "
          f"mean heading error {np.mean(herrs):.2f}°, median {np.median(ms):.1f} ms/frame "
          f"(wall {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
