"""A 20 000 × 20 000 px orthophoto with a 2 km prior window: memory, start-up and locate time.

The map is made here, in a temporary folder, by tiling the six NAIP epochs (934 × 723 px
each, 5 m) 22 × 28 times into one tiled, deflate-compressed GeoTIFF with internal
overviews (the layout of a Cloud-Optimized GeoTIFF; 100 × 100 km, EPSG:26914). It is
never kept in the repository and is deleted at the end unless ``--keep``.

Each view is rendered from a *different* epoch than the map's tile under it, at a pose whose
footprint stays on that tile (altitude 600–1000 m, tilt 70–90°, any heading), and located
with a prior window of ±1000 m around a centre up to 300 m off the truth and the compass
± N(0, 5°). Three fresh processes: (1) the first ``Locator`` on an empty map cache, (2) a
cached one (a restart), both then locating every view; peak memory is each process's
high-water resident set (``VmHWM``, imports included). Imports and the first call of the
compiled kernels (numba, once per process) are timed apart from the Locators.

    python benchmarks/aerial_bigmap.py [--frames 20] [--seed 0] [--data DIR] [--workdir DIR] [--keep]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

EPOCHS = ["20090818", "20100629", "20120731", "20140720", "20150926", "20160816"]
TILE = (723, 934)  # rows, cols of each NAIP tile used (the smallest epoch's)
SIZE = 20_000
ORIGIN = (400_000.0, 5_300_000.0)  # west and north edges of the mosaic, EPSG:26914
CELL = 5.0


def tile_epoch(i: int, j: int) -> int:
    """Which epoch fills tile row ``i``, column ``j`` (neighbours differ)."""
    return (i * 2 + j * 3) % len(EPOCHS)


def build_map(naip: Path, out: Path) -> float:
    """Write the mosaic; returns the seconds it took."""
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.transform import Affine

    t0 = time.perf_counter()
    tiles = [rasterio.open(naip / f"m_4709963_se_14_1_{e}.tif").read([1, 2, 3])[:, :TILE[0], :TILE[1]]
             for e in EPOCHS]
    prof = {"driver": "GTiff", "width": SIZE, "height": SIZE, "count": 3, "dtype": "uint8", "crs": "EPSG:26914",
            "transform": Affine(CELL, 0, ORIGIN[0], 0, -CELL, ORIGIN[1]), "tiled": True, "blockxsize": 512,
            "blockysize": 512, "compress": "deflate", "nodata": 0, "BIGTIFF": "YES"}
    with rasterio.open(out, "w", **prof) as ds:
        for r0 in range(0, SIZE, 1024):  # 1024 rows at a time: ~60 MB in memory
            rows = min(1024, SIZE - r0)
            strip = np.empty((3, rows, SIZE), np.uint8)
            for rr in range(rows):
                r = r0 + rr
                i, ri = divmod(r, TILE[0])
                for j in range(math.ceil(SIZE / TILE[1])):
                    c0, c1 = j * TILE[1], min((j + 1) * TILE[1], SIZE)
                    strip[:, rr, c0:c1] = tiles[tile_epoch(i, j)][:, ri, :c1 - c0]
            ds.write(strip, window=rasterio.windows.Window(0, r0, SIZE, rows))
        ds.build_overviews([2, 4, 8, 16, 32], Resampling.average)
    return time.perf_counter() - t0


def make_frames(naip: Path, n: int, seed: int) -> list[dict]:
    """Views (image, camera, truth on the mosaic, prior window centre, compass)."""
    from mapmatch.geometry import Camera
    from mapmatch_aerial.bench.crossepoch import jitter
    from mapmatch_aerial.footprint import footprint
    from mapmatch_aerial.georef import read_geotiff
    from mapmatch_aerial.sim import render_view

    gen = np.random.default_rng(seed)
    maps = {e: read_geotiff(naip / f"m_4709963_se_14_1_{e}.tif") for e in EPOCHS}
    out: list[dict] = []
    while len(out) < n:
        i, j = int(gen.integers(1, SIZE // TILE[0] - 1)), int(gen.integers(1, SIZE // TILE[1] - 1))
        e_map = EPOCHS[tile_epoch(i, j)]
        e_view = EPOCHS[(tile_epoch(i, j) + int(gen.integers(1, len(EPOCHS)))) % len(EPOCHS)]
        tile, view = maps[e_map], maps[e_view]
        cam = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, float(gen.uniform(600, 1000)), float(gen.uniform(70, 90)))
        h = float(gen.uniform(-180, 180))
        fp = footprint(cam, heading_deg=h)
        # a pose of the map tile's own pixels whose footprint stays 50 m inside the tile
        (x0, _), (_, y1) = tile.bounds
        lo = np.array([x0, y1 - TILE[0] * CELL]) + 50 - fp.min(axis=0)
        hi = np.array([x0 + TILE[1] * CELL, y1]) - 50 - fp.max(axis=0)
        if np.any(hi <= lo):
            continue
        p = gen.uniform(lo, hi)
        try:
            img = render_view(view, cam, x=float(p[0]), y=float(p[1]), heading_deg=h, interpolation="cubic")
        except Exception:  # the view epoch's extent differs by a few metres: try another
            continue
        shift = np.array([ORIGIN[0] + j * TILE[1] * CELL - x0, ORIGIN[1] - i * TILE[0] * CELL - y1])
        truth = p + shift
        centre = truth + gen.uniform(-300, 300, 2)
        out.append({"image": jitter(img, gen), "camera": cam.to_dict(), "x": float(truth[0]), "y": float(truth[1]),
                    "heading_deg": h, "prior_deg": h + float(gen.normal(0, 5)), "prior_x": float(centre[0]),
                    "prior_y": float(centre[1]), "map_epoch": e_map, "view_epoch": e_view})
    return out


def measure(map_path: str, frames_path: str) -> dict:
    """One process: per frame a ``Locator`` for its camera and prior window (timed), then its
    locate (timed); the process's peak resident memory at the end."""
    t_import = time.perf_counter()
    import cv2

    from mapmatch import Locator
    from mapmatch.geometry import angle_diff_deg

    cv2.setNumThreads(1)
    imported = time.perf_counter() - t_import
    # the compiled kernels load on their first call (once per process, whatever the map)
    from mapmatch.geometry import Camera

    t_kernels = time.perf_counter()
    Camera(64, 48, 50.0, 50.0, 31.5, 23.5, 100.0, 80.0).pixels_to_ground(np.array([[1.0, 2.0]]))
    kernels = time.perf_counter() - t_kernels
    data = np.load(frames_path, allow_pickle=False)
    meta = json.loads(str(data["meta"]))
    rows = []
    for k, m in enumerate(meta):
        opts = {"map": map_path, "prior_x": m["prior_x"], "prior_y": m["prior_y"], "prior_radius_m": 1000.0}
        t0 = time.perf_counter()
        loc = Locator("aerial", camera=m["camera"], **opts)
        t1, c1 = time.perf_counter(), time.process_time()
        res = loc.locate(data[f"image{k}"], heading_deg=m["prior_deg"], rng=k)
        t2, c2 = time.perf_counter(), time.process_time()
        err = math.hypot(res.x - m["x"], res.y - m["y"])
        herr = abs(float(angle_diff_deg(res.heading_deg, m["heading_deg"])))
        rows.append({"locator_s": t1 - t0, "locate_ms": 1000 * (t2 - t1), "locate_cpu_ms": 1000 * (c2 - c1),
                     "error_m": err, "heading_error_deg": herr,
                     "ok": bool(err <= 25 and herr <= 5), "cells": int(loc.matcher.ortho.raster.valid.size)})
    return {"import_s": imported, "kernels_s": kernels, "rows": rows, "peak_rss_mb": peak_rss_mb()}


def peak_rss_mb() -> float:
    """This process's peak resident memory, MB: ``VmHWM`` (``ru_maxrss`` would also count the
    parent's peak before the fork and exec on Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=os.environ.get("MAPMATCH_DATA",
                                                     str(Path(__file__).resolve().parents[1].parent / "shared" / "data")))
    ap.add_argument("--workdir", help="where the mosaic and the map cache go (default: a new temporary folder)")
    ap.add_argument("--keep", action="store_true", help="keep the work folder (the mosaic is ~1 GB)")
    ap.add_argument("--measure", nargs=2, metavar=("MAP", "FRAMES"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(*args.measure)))
        return 0
    naip = Path(args.data) / "naip"
    if not all((naip / f"m_4709963_se_14_1_{e}.tif").exists() for e in EPOCHS):
        print(f"NAIP epochs not found under {naip}", file=sys.stderr)
        return 2
    work = Path(args.workdir) if args.workdir else Path(tempfile.mkdtemp(prefix="mapmatch-bigmap-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        big = work / "mosaic_20000.tif"
        if not big.exists():
            s = build_map(naip, big)
            print(f"built {big} ({big.stat().st_size / 1e9:.2f} GB) in {s:.0f} s", file=sys.stderr)
        frames = make_frames(naip, args.frames, args.seed)
        fpath = work / "frames.npz"
        np.savez(fpath, meta=np.array(json.dumps([{k: v for k, v in f.items() if k != "image"} for f in frames])),
                 **{f"image{k}": f["image"] for k, f in enumerate(frames)})
        cache = work / "cache"
        shutil.rmtree(cache, ignore_errors=True)
        env = {**os.environ, "MAPMATCH_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
        runs = {}
        for phase in ("first", "cached"):
            out = subprocess.run([sys.executable, __file__, "--measure", str(big), str(fpath)], env=env,
                                 capture_output=True, text=True, check=True)
            runs[phase] = json.loads(out.stdout.strip().splitlines()[-1])
        report(runs)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


def report(runs: dict) -> None:
    """Print the Markdown table of both runs."""
    print("| run | frames | success | Locator s (median / max) | locate ms (median / p90) | locate CPU ms (median) "
          "| cells read (median) | peak RSS MB | imports s | kernels loaded s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for phase, r in runs.items():
        rows = r["rows"]
        loc = [x["locator_s"] for x in rows]
        ms = [x["locate_ms"] for x in rows]
        ok = sum(x["ok"] for x in rows) / len(rows)
        print(f"| {phase} | {len(rows)} | {100 * ok:.0f}% | {statistics.median(loc):.2f} / {max(loc):.2f} | "
              f"{statistics.median(ms):.0f} / {np.percentile(ms, 90):.0f} | "
              f"{statistics.median(x['locate_cpu_ms'] for x in rows):.0f} | "
              f"{statistics.median(x['cells'] for x in rows) / 1e6:.1f} M | {r['peak_rss_mb']:.0f} | "
              f"{r['import_s']:.1f} | {r['kernels_s']:.1f} |")


if __name__ == "__main__":
    sys.exit(main())
