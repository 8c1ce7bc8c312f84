"""What each feature idea buys: cross-epoch success of the aerial matcher, idea by idea.

Each row adds one idea to the row above; the last row is the plugin's default. Same
views for every row (seeded), success = ≤ 25 m and ≤ 5°.

    /work/venv/bin/python benchmarks/aerial_ablation.py [--frames 30] [--seed 0] [--data DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from pathlib import Path

from mapmatch_aerial.bench import locate_frames, make_frames, summarise
from mapmatch_aerial.features import EdgeExtractor
from mapmatch_aerial.georef import read_geotiff
from mapmatch_aerial.mapsource import OrthoMap, WeightSettings

EPOCHS = {"2009": "20090818", "2010": "20100629", "2012": "20120731", "2014": "20140720",
          "2015": "20150926", "2016": "20160816"}
PAIRS = [("2009", "2010"), ("2010", "2012"), ("2016", "2015"), ("2016", "2014"), ("2016", "2010"), ("2009", "2016")]

PLAIN_X = EdgeExtractor(luminance=True, log=False, normalise=0.0, keep=0.14)
PLAIN_W = WeightSettings(max_d=10.0, power=4.0, beta=0.0, miss=-1.0, straight=0.0)

# (label, extractor, map weights, pooled coarse edges, search options)
STEPS = [
    ("plain: luminance edges, global threshold, eq. 8 (10, 4, −1), edges of the coarse image",
     PLAIN_X, PLAIN_W, False, {"straight": 0.0}),
    ("+ colour structure tensor on log values", replace(PLAIN_X, luminance=False, log=True), PLAIN_W, False,
     {"straight": 0.0}),
    ("+ locally normalised strength (adaptive thresholds)", replace(PLAIN_X, luminance=False, log=True, normalise=8.0),
     PLAIN_W, False, {"straight": 0.0}),
    ("+ edge direction in the fitness (β = 1)", EdgeExtractor(), replace(PLAIN_W, beta=1.0), False, {"straight": 0.0}),
    ("+ coarse level pools the fine edges", EdgeExtractor(), replace(PLAIN_W, beta=1.0), True, {"straight": 0.0}),
    ("+ softer eq. 8 (6 cells, power 2, miss −0.25)", EdgeExtractor(), WeightSettings(straight=0.0), True,
     {"straight": 0.0}),
    ("+ straightness weights (camera ², map ¹) = default", EdgeExtractor(), WeightSettings(), True, {}),
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=os.environ.get("MAPMATCH_DATA",
                                                     str(Path(__file__).resolve().parents[1].parent / "shared" / "data")))
    args = ap.parse_args(argv)
    naip = Path(args.data) / "naip"
    path = {e: naip / f"m_4709963_se_14_1_{d}.tif" for e, d in EPOCHS.items()}
    if not all(p.exists() for p in path.values()):
        print(f"NAIP epochs not found under {naip}", file=sys.stderr)
        return 2
    rasters = {e: read_geotiff(p) for e, p in path.items()}
    frames = {v: make_frames(rasters[v], args.frames, rng=[args.seed, int(v)], also_on=rasters[m])
              for m, v in PAIRS}
    head = "| idea | " + " | ".join(f"{m} map ← {v}" for m, v in PAIRS) + " |"
    print(head)
    print("|---|" + "---|" * len(PAIRS))
    for label, ext, w, pool, opts in STEPS:
        cells = []
        for m, v in PAIRS:
            ortho = OrthoMap(rasters[m], ext, w, pool=pool)
            s = summarise(locate_frames(ortho, frames[v], optimiser="pso", options=opts, seed=args.seed))
            cells.append(f"{100 * s['success']:.0f}%")
        print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
