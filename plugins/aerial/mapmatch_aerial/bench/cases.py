"""``mapmatch bench --plugin aerial --cases cases.json``: real photos with known poses.

A case file is a JSON list (or ``{"cases": [...]}``) of photos, each located on its map and
scored against its truth. Per case (paths relative to the case file):

* ``id``, ``image``, ``map``, ``camera`` (``camera.json`` keys; a tilt past nadir, as a
  refined near-nadir pose has, is taken as the turned camera it stands for:
  :meth:`~mapmatch.geometry.Camera.with_attitude`), ``truth`` ``{x, y, heading_deg}`` in the
  map's working frame;
* optional ``R_world_from_camera`` (the true rotation: headings of another camera are scored
  by the heading that turns that camera closest to it), ``alt_nadir_roll0``
  ``{camera_overrides, truth}`` (``--camera nadir``), ``prior_exif`` (what the drone recorded:
  ``lat``, ``lon``, ``relative_alt``, ``gimbal_yaw_pitch_roll``, … — ``--prior exif`` uses the
  photo's own EXIF/XMP when it has them, else these), ``dem`` (a DEM for ``--dem case``).

Priors: ``--prior compass`` (default) gives the true camera and a compass within
``±--compass-deg`` of the truth, no position prior; ``--prior exif`` gives the photo's
recorded GPS, yaw, gimbal attitude and relative altitude (the case camera's intrinsics).
Scores: success within 0.5 / 1 / 5 m and within 1 m and 2°, the heading error, confident
answers that are wrong (farther than ``--wrong-m`` or ``--wrong-deg``), locate time (wall
and CPU), and the fine stage's evidence on right and wrong answers.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mapmatch.bench.arguments import BenchArgumentParser, output_dir, parse_or_exit_code
from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera, angle_diff_deg

from ..fine import yaw_alignment

__all__ = ["main", "load_cases", "case_camera", "run_cases", "summarise_cases", "markdown_cases"]

THRESHOLDS_M = (0.5, 1.0, 5.0)
SUCCESS_DEG = 2.0


def _parser() -> argparse.ArgumentParser:
    ap = BenchArgumentParser(prog="mapmatch bench --plugin aerial --cases", description=__doc__.splitlines()[0])
    ap.add_argument("--cases", required=True, help="the case file (JSON)")
    ap.add_argument("--prior", choices=("compass", "exif"), default="compass",
                    help="compass: the true camera and a compass near the truth (default); exif: the photo's own "
                         "GPS, yaw, attitude and altitude")
    ap.add_argument("--camera", choices=("case", "nadir"), default="case",
                    help="with --prior compass: the case's camera (default) or its tilt-90/roll-0 equivalent "
                         "(alt_nadir_roll0) with that one's truth")
    ap.add_argument("--compass-deg", type=float, default=5.0, help="compass error drawn uniformly within ± this")
    ap.add_argument("--dem", default="none", help="a DEM for every case: PATH, 'case' (each case's 'dem') or none")
    ap.add_argument("--only", nargs="+", metavar="ID", help="run only these case ids")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--wrong-m", type=float, default=5.0, help="an answer farther than this is wrong (default 5)")
    ap.add_argument("--wrong-deg", type=float, default=5.0, help="... or with a heading error above this (default 5)")
    ap.add_argument("--threads", type=int, default=1,
                    help="OpenCV threads (default 1: the per-photo times are one-core times)")
    ap.add_argument("--out", type=output_dir, help="directory for report.md and report.json")
    ap.add_argument("-O", "--option", action="append", default=[], metavar="KEY=VALUE", help="plugin option")
    return ap


def main(argv: list[str]) -> int:
    """Run the case bench; returns the exit status."""
    args = parse_or_exit_code(_parser(), argv)
    if isinstance(args, int):
        return args
    for name in ("compass_deg", "wrong_m", "wrong_deg"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0):
            raise MapmatchError(f"--{name.replace('_', '-')} must be a finite number ≥ 0, got {v}")
    import cv2

    from mapmatch.cli import parse_key_values

    before = cv2.getNumThreads()
    cv2.setNumThreads(max(1, args.threads))
    try:
        cases, root = load_cases(args.cases)
        if args.only:
            missing = sorted(set(args.only) - {c["id"] for c in cases})
            if missing:
                raise MapmatchError(f"no case(s) {', '.join(missing)} in {args.cases}")
            cases = [c for c in cases if c["id"] in set(args.only)]
        opts = parse_key_values(args.option, flag="-O")
        rows = run_cases(cases, root, prior=args.prior, camera=args.camera, compass_deg=args.compass_deg,
                         dem=args.dem, seed=args.seed, options=opts, wrong=(args.wrong_m, args.wrong_deg),
                         progress=lambda r: print(_line(r), file=sys.stderr))
    finally:
        cv2.setNumThreads(before)
    report = {"settings": {"cases": str(args.cases), "prior": args.prior, "camera": args.camera,
                           "compass_deg": args.compass_deg, "dem": args.dem, "seed": args.seed,
                           "wrong_m": args.wrong_m, "wrong_deg": args.wrong_deg, "threads": args.threads,
                           "options": opts},
              "summary": summarise_cases(rows, wrong=(args.wrong_m, args.wrong_deg)), "rows": rows}
    md = markdown_cases(report)
    print(md)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.md").write_text(md, encoding="utf-8")
        (out / "report.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    return 0


# ------------------------------------------------------------------ cases
def load_cases(path: str | Path) -> tuple[list[dict[str, Any]], Path]:
    """The cases of a case file and the folder their paths are relative to.

    Raises
    ------
    MapmatchError
        On an unreadable file or a case without its required fields.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MapmatchError(f"case file not found: {p}") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MapmatchError(f"cannot read the case file {p}: {exc}") from None
    cases = data.get("cases") if isinstance(data, dict) else data
    if not isinstance(cases, list) or not cases:
        raise MapmatchError(f"case file {p} holds no cases (a JSON list, or an object with a 'cases' list)")
    for i, c in enumerate(cases):
        if not isinstance(c, dict):
            raise MapmatchError(f"case {i} of {p} is not an object")
        missing = [k for k in ("id", "image", "map", "camera", "truth") if k not in c]
        if missing:
            raise MapmatchError(f"case {c.get('id', i)} of {p} lacks {', '.join(missing)}")
        t = c["truth"]
        if not isinstance(t, dict) or any(not isinstance(t.get(k), (int, float)) for k in ("x", "y", "heading_deg")):
            raise MapmatchError(f"case {c['id']} of {p}: truth must hold numbers x, y, heading_deg")
    ids = [c["id"] for c in cases]
    if len(set(ids)) != len(ids):
        raise MapmatchError(f"case file {p} repeats case ids")
    return cases, p.parent


def case_camera(data: dict[str, Any]) -> Camera:
    """A case's camera: ``camera.json`` keys, a tilt in (90°, 180°) taken as the turned camera
    it stands for (the headings keep their meaning)."""
    d = dict(data)
    tilt, roll = float(d.get("tilt_deg", 90.0)), float(d.get("roll_deg", 0.0))
    if 90.0 < tilt < 180.0:
        return Camera.from_dict({**d, "tilt_deg": 90.0, "roll_deg": 0.0}).with_attitude(tilt, roll)
    return Camera.from_dict(d)


def _setup(case: dict[str, Any], root: Path, *, prior: str, camera: str, compass_deg: float,
           gen: np.random.Generator, dem: bool = False) -> dict[str, Any]:
    """The camera, options, heading prior and truth a case is run and scored with."""
    from ..exif import DroneMetadata, photo_prior, read_metadata
    from ..plugin import open_map

    cam = case_camera(case["camera"])
    truth = case["truth"]
    R = case.get("R_world_from_camera")
    R = None if R is None else np.asarray(R, float)
    if prior == "compass":
        heading_truth = float(truth["heading_deg"])
        if camera == "nadir":
            alt = case.get("alt_nadir_roll0")
            if not alt:
                raise MapmatchError(f"case {case['id']} has no alt_nadir_roll0 for --camera nadir")
            cam = case_camera({**case["camera"], **alt["camera_overrides"]})
            truth, heading_truth = alt["truth"], float(alt["truth"]["heading_deg"])
        h = heading_truth + float(gen.uniform(-compass_deg, compass_deg))
        return {"camera": cam, "options": {}, "heading": h, "truth": truth, "heading_truth": heading_truth,
                "prior_source": "compass"}
    image = root / case["image"]
    meta = read_metadata(image)
    source = "photo"
    if meta.lat is None or meta.yaw_deg is None:
        if "prior_exif" not in case:
            raise MapmatchError(f"case {case['id']}: its photo records no GPS/yaw and the case has no prior_exif")
        meta, source = DroneMetadata.from_mapping(case["prior_exif"], source=f"{case['id']} prior_exif"), "case"
    frame = open_map(str(root / case["map"])).frame
    p = photo_prior(meta, cam, frame=frame, dem=dem)
    # the heading the recorded camera needs to look as the true one does
    heading_truth = yaw_alignment(R, p.camera.rotation(0.0)) if R is not None else float(truth["heading_deg"])
    gx, gy = frame.from_lonlat(meta.lon, meta.lat)
    return {"camera": p.camera, "options": dict(p.options), "heading": p.heading_deg, "truth": truth,
            "heading_truth": heading_truth, "prior_source": source,
            "prior_offset_m": float(math.hypot(gx - truth["x"], gy - truth["y"])),
            "prior_heading_error_deg": float(abs(angle_diff_deg(p.heading_deg, heading_truth)))}


def run_cases(cases: list[dict[str, Any]], root: Path, *, prior: str = "compass", camera: str = "case",
              compass_deg: float = 5.0, dem: str = "none", seed: int = 0, options: dict[str, Any] | None = None,
              wrong: tuple[float, float] = (5.0, 5.0), progress: Any = None) -> list[dict[str, Any]]:
    """Locate every case; one row per case (errors, confidence, evidence, times)."""
    from mapmatch import Locator
    from mapmatch.imageio import read_image

    rows = []
    for i, case in enumerate(cases):
        gen = np.random.default_rng([seed, i])
        row: dict[str, Any] = {"id": case["id"]}
        try:
            has_dem = dem not in ("none", "case") or (dem == "case" and bool(case.get("dem")))
            s = _setup(case, root, prior=prior, camera=camera, compass_deg=compass_deg, gen=gen, dem=has_dem)
            opts = {"map": str(root / case["map"]), **s["options"], **(options or {})}
            if dem not in ("none", "case"):
                opts["dem"] = dem
            elif dem == "case" and case.get("dem"):
                opts["dem"] = str(root / case["dem"])
            img = read_image(str(root / case["image"]))
            t0 = time.perf_counter()
            loc = Locator("aerial", camera=s["camera"], **opts)
            row["locator_s"] = time.perf_counter() - t0
            t0, c0 = time.perf_counter(), time.process_time()
            res = loc.locate(img, heading_deg=s["heading"], rng=seed + i)
            row["ms"] = 1000.0 * (time.perf_counter() - t0)
            row["cpu_ms"] = 1000.0 * (time.process_time() - c0)
        except MapmatchError as exc:
            row.update({"status": "error", "message": str(exc)})
            rows.append(row)
            if progress:
                progress(row)
            continue
        t = s["truth"]
        err = math.hypot(res.x - t["x"], res.y - t["y"])
        herr = abs(float(angle_diff_deg(res.heading_deg, s["heading_truth"])))
        fine = res.extra.get("fine")
        row.update({"status": "located", "error_m": err, "heading_error_deg": herr,
                    "confident": bool(res.confident), "confidence": float(res.confidence or 0.0),
                    "found": bool(res.found), "source": res.heading_source, "overlap": res.extra.get("overlap"),
                    "fine": fine, "fine_stage": res.extra.get("fine_stage"), "prior_source": s["prior_source"],
                    "wrong": bool(err > wrong[0] or herr > wrong[1])})
        for k in ("prior_offset_m", "prior_heading_error_deg"):
            if k in s:
                row[k] = s[k]
        rows.append(row)
        if progress:
            progress(row)
    return rows


# ------------------------------------------------------------------ report
def summarise_cases(rows: list[dict[str, Any]], *, wrong: tuple[float, float] = (5.0, 5.0)) -> dict[str, Any]:
    """Counts within 0.5 / 1 / 5 m and within 1 m and 2°, heading errors, confident and wrong,
    times, and the fine stage's evidence on right (≤ 1 m and 2°) and wrong answers."""
    done = [r for r in rows if r.get("status") == "located"]
    out: dict[str, Any] = {"cases": len(rows), "located": len(done), "errors": len(rows) - len(done)}
    for m in THRESHOLDS_M:
        out[f"within_{m:g}m"] = sum(r["error_m"] <= m for r in done)
    out["within_1m_2deg"] = sum(r["error_m"] <= 1.0 and r["heading_error_deg"] <= SUCCESS_DEG for r in done)
    out["confident"] = sum(r["confident"] for r in done)
    out["confident_wrong"] = sum(r["confident"] and r["wrong"] for r in done)
    out["wrong_rule"] = f"> {wrong[0]:g} m or > {wrong[1]:g} deg"
    for k, key in (("error_m", "error_m"), ("heading_error_deg", "heading_error_deg"), ("ms", "ms"),
                   ("cpu_ms", "cpu_ms")):
        vals = [r[key] for r in done]
        out[f"{k}_median"] = statistics.median(vals) if vals else None
        out[f"{k}_max"] = max(vals) if vals else None
    right = [r for r in done if r["error_m"] <= 1.0 and r["heading_error_deg"] <= SUCCESS_DEG]
    bad = [r for r in done if r not in right]
    out["evidence"] = {"right": _evidence(right), "not_right": _evidence(bad)}
    return out


def _evidence(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def spread(vals: list[float]) -> list[float] | None:
        return None if not vals else [float(min(vals)), float(statistics.median(vals)), float(max(vals))]

    used = [r["fine"] for r in rows if r.get("fine") and r["fine"].get("used")]
    return {"answers": len(rows), "from_features": len(used),
            "inliers": spread([f["inliers"] for f in used]), "inlier_ratio": spread([f["inlier_ratio"] for f in used]),
            "rms_px": spread([f["rms_px"] for f in used]),
            "overlap": spread([r["overlap"] for r in rows if r.get("overlap") is not None]),
            "confidence": spread([r["confidence"] for r in rows])}


def _line(r: dict[str, Any]) -> str:
    if r.get("status") != "located":
        return f"{r['id']}: {r.get('message', 'error')}"
    f = r.get("fine") or {}
    ev = f"{f.get('inliers', 0)} inliers" if f.get("used") else "edges"
    return (f"{r['id']}: {r['error_m']:.2f} m, {r['heading_error_deg']:.2f}°, "
            f"{'confident' if r['confident'] else 'not confident'}, {ev}, {r['ms']:.0f} ms")


def markdown_cases(report: dict[str, Any]) -> str:
    """The report as Markdown: the summary, then one row per case."""
    s, rows, st = report["summary"], report["rows"], report["settings"]
    f = lambda v, d=2: "-" if v is None else f"{v:.{d}f}"  # noqa: E731
    n = s["cases"]
    prior = (f"compass ±{st['compass_deg']:g}° (uniform), true camera ({st['camera']}), no position prior"
             if st["prior"] == "compass" else "the photos' own EXIF/XMP (GPS window, yaw and its reverse, gimbal "
                                              "attitude, relative altitude)")
    lines = [f"Cases: {st['cases']} ({n}); priors: {prior}; DEM: {st['dem']}; seed {st['seed']}.", "",
             "| within 0.5 m | within 1 m | within 5 m | within 1 m and 2° | heading err median / max (°) "
             "| confident | confident and wrong | ms median (CPU) | errors |",
             "|---|---|---|---|---|---|---|---|---|",
             f"| {s['within_0.5m']}/{n} | {s['within_1m']}/{n} | {s['within_5m']}/{n} | {s['within_1m_2deg']}/{n} | "
             f"{f(s['heading_error_deg_median'])} / {f(s['heading_error_deg_max'])} | {s['confident']} | "
             f"{s['confident_wrong']} ({s['wrong_rule']}) | {f(s['ms_median'], 0)} ({f(s['cpu_ms_median'], 0)}) | "
             f"{s['errors']} |", "",
             "| case | error (m) | heading err (°) | confident (conf.) | from | inliers / tentative | RMS (px) "
             "| overlap | ms |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("status") != "located":
            lines.append(f"| {r['id']} | error: {r.get('message', '')} | | | | | | | |")
            continue
        fe = r.get("fine") or {}
        used = "features" if fe.get("used") else "edges"
        inl = f"{fe['inliers']} / {fe['tentative']}" if fe else "–"
        lines.append(f"| {r['id']} | {r['error_m']:.2f} | {r['heading_error_deg']:.2f} | "
                     f"{'yes' if r['confident'] else 'no'} ({r['confidence']:.2f}) | {used} | {inl} | "
                     f"{f(fe.get('rms_px'), 1)} | {f(r.get('overlap'))} | {r['ms']:.0f} |")
    ev = s["evidence"]
    lines += ["", "Fine-stage evidence (min / median / max) on right (≤ 1 m and 2°) and other answers:", "",
              "| answers | n | from features | inliers | inlier ratio | RMS (px) | overlap | confidence |",
              "|---|---|---|---|---|---|---|---|"]
    for k in ("right", "not_right"):
        e = ev[k]
        g = lambda v, d=2: "–" if v is None else " / ".join(f"{x:.{d}f}" for x in v)  # noqa: E731
        lines.append(f"| {k.replace('_', ' ')} | {e['answers']} | {e['from_features']} | {g(e['inliers'], 0)} | "
                     f"{g(e['inlier_ratio'])} | {g(e['rms_px'], 1)} | {g(e['overlap'])} | {g(e['confidence'])} |")
    return "\n".join(lines) + "\n"
