"""``mapmatch bench --plugin aerial``: cross-epoch success, errors, speed and scaling.

Views are rendered from one epoch and located on the map of another (the honest test:
seasons and land change). Each view: 640 × 480, fx = 500, altitude 600–1500 m, tilt
60–90°, any heading, compass prior σ = 5°, no position prior; the renderer's
interpolation and a photometric jitter (gain, gamma, noise) vary per frame so that the
matcher cannot lean on one renderer's exact colours or resampling.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from mapmatch.geometry import Camera
from mapmatch.bench.arguments import (BenchArgumentParser, finite_float, non_negative_int, output_dir,
                                      parse_or_exit_code, positive_float, positive_int)
from mapmatch.bench.progress import progress
from mapmatch.cli.common import tracker_args, tracker_options
from mapmatch.errors import MapmatchError
from mapmatch.geometry import angle_diff_deg
from mapmatch.search import Exhaustive, ParticleSwarm
from mapmatch.tracking import TrackerConfig

from ..georef import GeoRaster, read_geotiff
from ..sim import render_view, sample_pose
from .flight import major_sigma_m

__all__ = ["main", "make_frames", "run_pair"]

SUCCESS_M = 25.0
SUCCESS_DEG = 5.0


def _parser() -> argparse.ArgumentParser:
    ap = BenchArgumentParser(prog="mapmatch bench --plugin aerial", description=__doc__.splitlines()[0],
                             epilog="real photos with known poses: mapmatch bench --plugin aerial --cases CASES.json (--cases --help)")
    ap.add_argument("--map", nargs="+", default=["demo"],
                    help="map GeoTIFF(s) (several: a success matrix; default: the built-in demo map)")
    ap.add_argument("--views-from", nargs="+",
                    help="GeoTIFF(s) the views are rendered from (default: --map; for the demo: its next season)")
    ap.add_argument("--frames", type=positive_int, default=30, help="views per pair (default 30)")
    ap.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0)")
    ap.add_argument("--optimiser", default="pso", choices=["pso", "exhaustive"], help="fine-level optimiser")
    ap.add_argument("--scaling", action="store_true", help="also run the mosaic scaling test (first map/view)")
    ap.add_argument("--scaling-frames", type=positive_int, default=20, help="views per mosaic size (default 20)")
    ap.add_argument("--prior-radius-m", type=finite_float, default=1000.0, help="scaling run's prior window (default 1000)")
    ap.add_argument("--tilt-deg", type=finite_float, nargs=2, default=(60.0, 90.0), metavar=("LO", "HI"),
                    help="camera tilt drawn uniformly in [LO, HI] (default 60 90; 90 90: nadir)")
    ap.add_argument("--altitude-m", type=finite_float, nargs=2, default=(600.0, 1500.0), metavar=("LO", "HI"),
                    help="camera altitude above ground drawn uniformly in [LO, HI] (default 600 1500)")
    ap.add_argument("--camera-error", type=finite_float, nargs=3, metavar=("HEIGHT", "TILT", "ROLL"),
                    help="the camera the matcher is told is off the true one by up to these: a fraction of the "
                         "altitude, degrees of tilt and of roll, each uniform (e.g. 0.15 3 3), and states the "
                         "typical σ (7.5 %% of the height, 1.5 deg; 0 0 0: the true camera with those σ). Without "
                         "it: the true camera, said to be exact (σ 0)")
    ap.add_argument("--no-compass", action="store_true",
                    help="locate without a compass (heading_deg=None) instead of the truth + N(0, 5 deg)")
    ap.add_argument("--variants", action="store_true",
                    help="also locate the first pair's views on the first map rewritten as other CRSs, units and "
                         "orientations (3857, feet, local, mislabelled, south-up, rotated, km; in a temporary folder)")
    ap.add_argument("--threads", type=positive_int, default=1,
                    help="OpenCV threads (default 1: the per-frame times are one-core times)")
    ap.add_argument("--integrity", action="store_true",
                    help="the ways an answer goes wrong (views of other epochs, altitude and tilt not as told, off "
                         "the map, a prior that misses, images of something else): --frames per group")
    ap.add_argument("--track", action="store_true",
                    help="instead of single views: simulated flights (a lawn-mower survey and a straight transect, "
                         "wind, height changes, noisy odometry) rendered from each --views-from epoch and tracked "
                         "frame to frame on each --map")
    ap.add_argument("--flights", nargs="+", default=["lawnmower", "transect"], choices=["lawnmower", "transect"],
                    help="the flights --track flies (default both)")
    ap.add_argument("--flight-frames", type=positive_int, help="at most this many frames of each flight")
    ap.add_argument("--start-sigma-m", type=positive_float, metavar="M",
                    help="with --track: tell the tracker where each flight starts (the last GNSS fix), off the "
                         "truth by N(0, M) metres on each axis, with that 1-σ (default: a blind start)")
    ap.add_argument("--imu", type=positive_float, metavar="DEG",
                    help="with --track: each frame's gimbal tilt and roll as its attitude sensor reads them, off "
                         "the truth by N(0, DEG) each, told to the tracker with that 1-σ (default: no reading)")
    ap.add_argument("--out", type=output_dir, help="directory for report.md and report.json")
    ap.add_argument("-O", "--option", action="append", default=[], metavar="KEY=VALUE", help="plugin option")
    tracker_args(ap)  # -T, --tracker-config: over the plugin's tuning.TRACKER
    return ap


def main(argv: list[str]) -> int:
    """Run the benchmark; returns the exit status."""
    args = parse_or_exit_code(_parser(), argv)
    if isinstance(args, int):
        return args
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(max(1, args.threads))  # one core unless asked; restored when done
    try:
        return _run(args)
    finally:
        cv2.setNumThreads(before)


def _run(args: argparse.Namespace) -> int:
    opts = _options(args.option)
    tracker = tracker_options(args)  # (refused without --track)
    TrackerConfig().with_values(**tracker)  # a bad name or value fails before any frame is rendered
    if args.integrity:
        from .integrity import run_integrity

        summary = run_integrity(frames_per_group=args.frames, seed=args.seed, out=args.out, options=opts)
        print(summary["markdown"])
        return 0
    views = args.views_from or [("demo:1" if m == "demo" else m) for m in args.map]
    if args.imu is not None:
        if not args.track:
            print("mapmatch: error: --imu applies to --track (a flight's attitude readings)", file=sys.stderr)
            return 2
        from mapmatch.sensors import attitude_reading

        attitude_reading((0.0, 0.0), args.imu)  # the σ the tracker is told: refused before any frame
    if args.track:
        return _run_track(args, views, opts, tracker)
    report: dict[str, Any] = {"settings": {"frames": args.frames, "seed": args.seed, "optimiser": args.optimiser,
                                           "threads": args.threads,
                                           "success": f"<= {SUCCESS_M} m and <= {SUCCESS_DEG} deg",
                                           "options": opts}, "pairs": []}
    cams: dict[str, Any] = {"tilt_deg": tuple(args.tilt_deg), "altitude_m": tuple(args.altitude_m)}
    if args.camera_error is not None:
        if any(v < 0 for v in args.camera_error) or args.camera_error[0] >= 0.5:
            print("mapmatch: error: --camera-error takes a height fraction in [0, 0.5) and degrees ≥ 0",
                  file=sys.stderr)
            return 2
        cams["error"] = tuple(args.camera_error)
    report["settings"].update(cams)
    report["settings"]["compass"] = not args.no_compass
    for m in args.map:
        for v in views:
            r = run_pair(m, v, frames=args.frames, seed=args.seed, optimiser=args.optimiser, options=opts, cameras=cams,
                         compass=not args.no_compass)
            report["pairs"].append(r)
            print(_pair_line(r), file=sys.stderr)
    if args.variants:
        from .variants import run_variants

        report["variants"] = run_variants(args.map[0], views[0], frames=args.frames, seed=args.seed,
                                          optimiser=args.optimiser, options=opts, cameras=cams)
    if args.scaling:
        report["scaling"] = run_scaling(args.map[0], views[0], frames=args.scaling_frames, seed=args.seed,
                                        radius_m=args.prior_radius_m, optimiser=args.optimiser, options=opts)
    return _report(args.out, markdown(report), report)


def _run_track(args: argparse.Namespace, views: list[str], opts: dict[str, Any], tracker: dict[str, Any]) -> int:
    from .flight import flight_markdown, run_flight

    flights = [run_flight(m, v, kind=k, seed=args.seed, options=opts, frames=args.flight_frames,
                          start_sigma_m=args.start_sigma_m, tracker=tracker, imu_deg=args.imu)
               for m in args.map for v in views for k in args.flights]
    return _report(args.out, flight_markdown(flights), {"settings": {"seed": args.seed, "options": opts,
                                                                     "tracker": tracker, "imu_deg": args.imu},
                                                        "flights": flights})


def _report(out_dir: str | None, md: str, report: dict[str, Any]) -> int:
    """Print the Markdown; with ``out_dir``, write it and the JSON report there."""
    print(md)
    if out_dir:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.md").write_text(md, encoding="utf-8")
        (out / "report.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    return 0


# ------------------------------------------------------------------ frames
def bench_camera(gen: np.random.Generator, *, tilt_deg: tuple[float, float] = (60.0, 90.0),
                 altitude_m: tuple[float, float] = (600.0, 1500.0)) -> Camera:
    """640 × 480, fx = 500, altitude uniform in ``altitude_m`` (600–1500 m), tilt uniform in
    ``tilt_deg`` (60–90°; ``(90, 90)``: nadir)."""
    return Camera(640, 480, 500.0, 500.0, 319.5, 239.5, float(gen.uniform(*altitude_m)),
                  float(gen.uniform(*tilt_deg)))


def jitter(img: np.ndarray, gen: np.random.Generator) -> np.ndarray:
    """Photometric change: per-band gain, gamma and sensor noise (BGR uint8 in and out)."""
    x = img.astype(np.float32) / 255.0
    x = np.clip(x * gen.uniform(0.85, 1.15, 3), 0, 1) ** gen.uniform(0.8, 1.25)
    x = x * 255.0 + gen.normal(0.0, 2.5, x.shape)
    return np.clip(x + 0.5, 0, 255).astype(np.uint8)


def make_frames(view_map: GeoRaster, n: int, *, rng: Any, also_on: GeoRaster | None = None,
                region: np.ndarray | None = None, cameras: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """``n`` views with their truth: image, camera, pose and compass prior.

    ``also_on``: the pose must keep the view on this map's data too; ``region``
    ``[[xmin, xmax], [ymin, ymax]]`` limits the footprint; ``cameras``: the
    :func:`bench_camera` ranges (``tilt_deg``, ``altitude_m``) and ``error``, the largest
    errors of the told camera (:func:`told_camera`). ``camera`` is the camera the matcher is
    told, ``true_camera`` the one that took the view.
    """
    gen = np.random.default_rng(rng)
    cams = dict(cameras or {})
    error = cams.pop("error", None)
    frames = []
    while len(frames) < n:
        cam = bench_camera(gen, **cams)
        # without errors the matcher is told the true camera and that it is exact
        told = cam.with_(height_sigma_m=0.0, tilt_sigma_deg=0.0, roll_sigma_deg=0.0)
        if error is not None:
            cam, told = told_camera(cam, error, gen)
        try:
            x, y, h = sample_pose(view_map, cam, rng=gen)
        except MapmatchError:
            continue
        if also_on is not None and not _inside(also_on, cam, x, y, h):
            continue
        interp = str(gen.choice(["linear", "cubic", "nearest"]))
        img = jitter(render_view(view_map, cam, x=x, y=y, heading_deg=h, interpolation=interp), gen)
        frames.append({"image": img, "camera": told, "true_camera": cam, "x": x, "y": y, "heading_deg": h,
                       "prior_deg": h + float(gen.normal(0, 5.0)), "interp": interp})
    return frames


def told_camera(camera: Camera, error: tuple[float, float, float], gen: np.random.Generator) -> tuple[Camera, Camera]:
    """A true camera with an unannounced roll, and the camera a matcher is told.

    ``error`` = ``(height, tilt, roll)``: the told altitude is the true one times
    ``1 + U(−height, height)``, the told tilt the true one ``+ U(−tilt, tilt)`` degrees
    (at most 90: a gimbal reports no tilt past nadir), and the true camera rolls by
    ``U(−roll, roll)`` degrees that the told one (roll 0) does not know of. The told camera
    states the typical σ (:func:`~mapmatch_aerial.camerafit.typical_sigmas`), not the errors.

    Returns
    -------
    (true, told) : (Camera, Camera)
    """
    eh, et, er = (float(v) for v in error)
    true = camera.with_(roll_deg=float(gen.uniform(-er, er)))
    told_tilt = min(camera.tilt_deg + float(gen.uniform(-et, et)), 90.0)
    from ..camerafit import typical_sigmas

    told = camera.with_(height_m=camera.height_m * (1.0 + float(gen.uniform(-eh, eh))), tilt_deg=told_tilt,
                        roll_deg=0.0)
    return true, told.with_(**typical_sigmas(told))


def _inside(ortho: GeoRaster, cam: Camera, x: float, y: float, h: float) -> bool:
    from ..footprint import footprint
    from ..sim.render import _on_data

    return _on_data(ortho, footprint(cam, x=x, y=y, heading_deg=h))


# ------------------------------------------------------------------ runs
def _make_optimiser(name: str, preset: dict[str, Any]):
    if name == "exhaustive":
        return lambda **kw: Exhaustive(**kw)
    return lambda **kw: ParticleSwarm(**kw)


def _matcher(ortho, cam, optimiser: str, options: dict[str, Any]):
    from ..plugin import PRESETS, build_matcher

    mk = _make_optimiser(optimiser, PRESETS["default"])
    return build_matcher(cam, optimiser=optimiser, make_optimiser=mk, ortho=ortho, **options)


def locate_frames(ortho, frames: list[dict[str, Any]], *, optimiser: str, options: dict[str, Any],
                  seed: int, desc: str = "", compass: bool = True) -> list[dict[str, Any]]:
    """Locate each frame (``compass``: with its compass prior, else with none); per-frame
    error, heading error, success, milliseconds, the true and estimated altitude and tilt, the
    confidence, the protection radius and the covariance's larger σ."""
    rows = []
    for i, fr in enumerate(progress(frames, desc=desc)):
        m = _matcher(ortho, fr["camera"], optimiser, options)
        t0, c0 = time.perf_counter(), time.process_time()
        res = m.locate(fr["image"], heading_deg=fr["prior_deg"] if compass else None, rng=seed + i)
        ms = 1000.0 * (time.perf_counter() - t0)
        cpu_ms = 1000.0 * (time.process_time() - c0)  # immune to other jobs on a shared machine
        err = math.hypot(res.x - fr["x"], res.y - fr["y"])
        herr = abs(float(angle_diff_deg(res.heading_deg, fr["heading_deg"])))
        true = fr.get("true_camera", fr["camera"])
        rows.append({"error_m": err, "heading_error_deg": herr, "ms": ms, "cpu_ms": cpu_ms, "score": res.score,
                     "ok": bool(err <= SUCCESS_M and herr <= SUCCESS_DEG),
                     "altitude_m": true.height_m, "tilt_deg": true.attitude_deg[0], "roll_deg": true.attitude_deg[1],
                     "told_altitude_m": fr["camera"].height_m, "told_tilt_deg": fr["camera"].tilt_deg,
                     "est_altitude_m": res.extra.get("altitude_m"), "est_tilt_deg": res.extra.get("tilt_deg"),
                     "est_roll_deg": res.extra.get("roll_deg"), "confidence": float(res.confidence),
                     "confident": bool(res.confident), "protection_m": res.protection_radius_m,
                     "sigma_major_m": major_sigma_m(res.covariance)})
    return rows


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, mean/max error (successes and all), heading error, ms median, and the
    answers flagged confident: how many, and how many of them failed."""
    ok = [r for r in rows if r["ok"]]
    errs = [r["error_m"] for r in rows]
    confident = [r for r in rows if r.get("confident")]
    return {
        "frames": len(rows), "success": len(ok) / max(len(rows), 1),
        "confident": len(confident), "confident_wrong": sum(not r["ok"] for r in confident),
        "mean_error_m": statistics.fmean([r["error_m"] for r in ok]) if ok else None,
        "max_error_m": max(r["error_m"] for r in ok) if ok else None,
        "mean_heading_error_deg": statistics.fmean([r["heading_error_deg"] for r in ok]) if ok else None,
        "median_error_all_m": statistics.median(errs) if errs else None,
        "ms_median": statistics.median([r["ms"] for r in rows]) if rows else None,
        "ms_p90": float(np.percentile([r["ms"] for r in rows], 90)) if rows else None,
        "cpu_ms_median": statistics.median([r["cpu_ms"] for r in rows]) if rows else None,
    }


def run_pair(map_path: str, views_path: str, *, frames: int, seed: int, optimiser: str,
             options: dict[str, Any], cameras: dict[str, Any] | None = None, compass: bool = True) -> dict[str, Any]:
    """Views from ``views_path`` located on ``map_path`` (``compass``: with a compass prior)."""
    from ..plugin import make_ortho

    ortho = make_ortho(map_path, **_map_opts(options))
    view_map = _views(views_path)
    fr = make_frames(view_map, frames, rng=[seed, _tag(views_path)], also_on=ortho.raster, cameras=cameras)
    rows = locate_frames(ortho, fr, optimiser=optimiser, options=_search_opts(options), seed=seed,
                         desc=f"{Path(views_path).stem} on {Path(map_path).stem}", compass=compass)
    return {"map": str(map_path), "views": str(views_path), **summarise(rows), "rows": rows}


def mosaic(r: GeoRaster, nx: int, ny: int) -> GeoRaster:
    """The map tiled ``nx`` × ``ny`` times (its top-left copy at its own place)."""
    data = np.tile(r.data, (ny, nx, 1))
    valid = np.tile(r.valid, (ny, nx))
    return replace(r, data=data, valid=valid, name=f"{r.name} x{nx * ny}", meta=dict(r.meta))


def run_scaling(map_path: str, views_path: str, *, frames: int, seed: int, radius_m: float, optimiser: str,
                options: dict[str, Any]) -> list[dict[str, Any]]:
    """The same views on mosaics of 1×–16× the map's area, with a fixed prior window."""
    from ..mapsource import OrthoMap
    from ..plugin import make_ortho

    base = make_ortho(map_path, **_map_opts(options))
    view_map = _views(views_path)
    fr = make_frames(view_map, frames, rng=[seed, 99], also_on=base.raster)
    gen = np.random.default_rng([seed, 7])
    centres = [(f["x"] + gen.uniform(-0.3, 0.3) * radius_m, f["y"] + gen.uniform(-0.3, 0.3) * radius_m) for f in fr]
    out = []
    for nx, ny in [(1, 1), (2, 1), (2, 2), (4, 2), (4, 4)]:
        ortho = OrthoMap(mosaic(base.raster, nx, ny), base.extractor, base.weights)
        rows = []
        for i, (f, (cx, cy)) in enumerate(zip(fr, centres)):
            opts = {**_search_opts(options), "prior_x": cx, "prior_y": cy, "prior_radius_m": radius_m}
            rows += locate_frames(ortho, [f], optimiser=optimiser, options=opts, seed=seed + i)
        s = summarise(rows)
        s.update({"tiles": nx * ny, "area_km2": ortho.describe()["area_km2"]})
        out.append(s)
        print(f"scaling x{nx * ny}: {s['ms_median']:.1f} ms median ({s['cpu_ms_median']:.1f} CPU), "
              f"success {100 * s['success']:.0f}%",
              file=sys.stderr)
    base_ms, base_cpu = out[0]["ms_median"], out[0]["cpu_ms_median"]
    for s in out:
        s["ms_ratio"] = s["ms_median"] / base_ms
        s["cpu_ratio"] = s["cpu_ms_median"] / base_cpu
    return out


# ------------------------------------------------------------------ report
def _pair_line(r: dict[str, Any]) -> str:
    me = "-" if r["mean_error_m"] is None else f"{r['mean_error_m']:.1f}"
    return (f"{Path(r['map']).stem} <- {Path(r['views']).stem}: {100 * r['success']:.0f}% "
            f"mean {me} m, {r['ms_median']:.0f} ms ({r['cpu_ms_median']:.0f} CPU)")


def _epoch(path: str) -> str:
    stem = Path(path).stem
    digits = stem.split("_")[-1]
    return digits[:4] if digits.isdigit() and len(digits) == 8 else stem


def markdown(report: dict[str, Any]) -> str:
    """The report as Markdown: success matrix, errors, timings, scaling."""
    pairs = report["pairs"]
    maps = list(dict.fromkeys(p["map"] for p in pairs))
    views = list(dict.fromkeys(p["views"] for p in pairs))
    by = {(p["map"], p["views"]): p for p in pairs}
    s = report["settings"]
    lines = [f"Success ({s['success']}), {s['frames']} views per cell, seed {s['seed']}, "
             f"fine optimiser {s['optimiser']}. Rows: map epoch; columns: view epoch.", "",
             "| map \\ views | " + " | ".join(_epoch(v) for v in views) + " |",
             "|---|" + "---|" * len(views)]
    for m in maps:
        cells = [f"{100 * by[(m, v)]['success']:.0f}%" if (m, v) in by else "" for v in views]
        lines.append(f"| {_epoch(m)} | " + " | ".join(cells) + " |")
    lines += ["", "| map | views | success | confident | confident & wrong | mean err (m) | max err (m) "
              "| mean heading err (°) | ms median | ms p90 | CPU ms median |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    f = lambda v, d=1: "-" if v is None else f"{v:.{d}f}"  # noqa: E731
    for p in pairs:
        lines.append(f"| {_epoch(p['map'])} | {_epoch(p['views'])} | {100 * p['success']:.0f}% | "
                     f"{p['confident']} | {p['confident_wrong']} | {f(p['mean_error_m'])} | {f(p['max_error_m'])} | "
                     f"{f(p['mean_heading_error_deg'], 2)} | "
                     f"{f(p['ms_median'])} | {f(p['ms_p90'])} | {f(p['cpu_ms_median'])} |")
    if pairs:
        allms = [r["ms"] for p in pairs for r in p["rows"]]
        allcpu = [r["cpu_ms"] for p in pairs for r in p["rows"]]
        lines += ["", f"All frames: median {statistics.median(allms):.1f} ms wall, {statistics.median(allcpu):.1f} ms "
                      f"CPU per frame ({s.get('threads', 1)} OpenCV thread)."]
    if report.get("variants"):
        lines += ["", "Map variants (the first pair's views on the first map rewritten; error vs the same frame "
                      "on the original):", "",
                  "| variant | frame | result | success | mean err (m) | mean err on the original (m) |",
                  "|---|---|---|---|---|---|"]
        for r in report["variants"]:
            if r["located"]:
                lines.append(f"| {r['name']} | {r['frame']} | located | {100 * r['success']:.0f}% | "
                             f"{f(r['mean_error_m'])} | {f(r['original_mean_error_m'])} |")
            else:
                lines.append(f"| {r['name']} | – | refused: {r['message']} | – | – | – |")
    if report.get("scaling"):
        lines += ["", "Scaling (same views, mosaicked map, fixed prior window):", "",
                  "| tiles | area (km²) | success | ms median | CPU ms median | CPU ratio to 1× |",
                  "|---|---|---|---|---|---|"]
        for r in report["scaling"]:
            lines.append(f"| {r['tiles']} | {r['area_km2']:.1f} | {100 * r['success']:.0f}% | "
                         f"{r['ms_median']:.1f} | {r['cpu_ms_median']:.1f} | {r['cpu_ratio']:.2f} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ helpers
_MAP_KEYS = ("cell_m", "bands", "max_d", "power", "beta", "miss", "unknown", "edge_keep", "map_straight", "crs",
             "allow_vrt")


def _map_opts(options: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in options.items() if k in _MAP_KEYS}
    if "map_straight" in out:
        out["straight"] = out.pop("map_straight")
    return out


def _search_opts(options: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in options.items() if k not in _MAP_KEYS and k != "map"}


def _options(items: list[str]) -> dict[str, Any]:
    from mapmatch.cli import parse_key_values

    return parse_key_values(items, flag="-O")


def _views(path: str) -> GeoRaster:
    """The raster views are rendered from: a GeoTIFF, or ``demo[:season]``."""
    if path == "demo" or path.startswith("demo:"):
        from ..sim import demo_map

        return demo_map(season=int(path.partition(":")[2] or 0))
    return read_geotiff(path)


def _tag(path: str) -> int:
    return sum(Path(path).name.encode()) % 100_000
