"""Sequence mode (``--track``): the match as one sequence through ``mapmatch.tracking.Tracker``
(noisy odometry, kidnaps, optionally an IMU's attitude reading), and its summary."""

from __future__ import annotations

import functools
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mapmatch.bench import figures as figs
from mapmatch.bench.metrics import (error_summary, percentile, precision_recall, recovery_frames, stage_summary,
                                    success, trackable_frames)
from mapmatch.bench.progress import progress
from mapmatch.bench.runner import run_pool
from mapmatch.bench.yardstick import yardstick_ms
from mapmatch.errors import MapmatchError

from .config import BenchConfig, _settings
from .frames import _ellipse_coverage, _errors, _worker_factory, make_match, result_record
from .imu import imu_readings
from .report import _write

__all__ = ["TRACK_BLOCK", "run_track", "imu_readings", "track_summary"]

TRACK_BLOCK = 128  # frames rendered ahead of the tracker in sequence mode (about 120 MB)


def run_track(cfg: BenchConfig) -> dict[str, Any]:
    """Track the match as one sequence (frames rendered by the workers, tracked here in order)."""
    from mapmatch.locator import Locator
    from mapmatch.tracking import Tracker


    t0 = time.perf_counter()
    match = make_match(cfg)
    loc = Locator("soccer_field", camera=cfg.camera(), optimiser=cfg.optimisers[0], preset=cfg.preset,
                  field=cfg.field)
    tracker = Tracker(loc, rng=cfg.seed, **dict(cfg.tracker_options))
    factory = functools.partial(_worker_factory, cfg, False)
    records = []
    # rendered in blocks: the workers wait while the tracker runs, so its step times are its own
    frames = run_pool(factory, match, workers=cfg.workers, chunksize=4, block=TRACK_BLOCK)
    readings = imu_readings(match, cfg)
    yard: list[float] = []
    for i, (f, rec, att) in enumerate(zip(match, progress(frames, total=len(match), desc="track"), readings)):
        img = rec.pop("image")
        if i % TRACK_BLOCK == 0:  # the workers are idle now: the machine's speed, as the tracker meets it
            yard.append(yardstick_ms(repeats=50))
        imu = {} if att is None else {"attitude_deg": tuple(att), "attitude_sigma_deg": cfg.imu_deg}
        t = time.perf_counter()
        try:
            r = tracker.step(img, heading_deg=f.prior_deg, odometry=f.odometry, timestamp=f.t_s, rng=f.locate_seed,
                             **imu)
            rec["track"] = result_record(r, wall_ms=1000 * (time.perf_counter() - t))
        except MapmatchError as exc:
            rec["track"] = {"x": float("nan"), "y": float("nan"), "h": float("nan"), "error": type(exc).__name__,
                            "wall_ms": 1000 * (time.perf_counter() - t), "confident": False}
        records.append(rec)
    summary = track_summary(records, cfg, wall_s=time.perf_counter() - t0, yardstick=yard)
    pe = np.array([r["track"]["pos_err_m"] for r in records])
    flagged = np.array([r["track"].get("confident") is False for r in records])
    summary["figures"] = {} if not figs.available() else {
        "sequence": str(figs.sequence_errors(Path(cfg.out) / "fig_track_errors.png", pe, fps=cfg.scenario().fps,
                                             events=summary["kidnaps"]["frames"], flagged=flagged))}
    return _write(cfg, summary, records)


def track_summary(records: list[dict[str, Any]], cfg: BenchConfig, *, wall_s: float,
                  yardstick: Sequence[float] = ()) -> dict[str, Any]:
    """Sequence metrics: success per frame, recovery after kidnaps, step time, flag precision/recall.

    ``yardstick``: times of :func:`~mapmatch.bench.yardstick.yardstick_ms` taken during the
    run (milliseconds); the report gives their median and the step median in units of it.
    """
    pe, he = _errors(records, "track")
    ok = success(pe, he)
    solv = np.array([r["oracle_solvable"] > 0 for r in records], bool)
    kid = [r["index"] for r in records if r["event"] == "kidnap"]
    falls = [r["index"] for r in records if r["event"] == "fall"]
    conf = [r["track"].get("confident") for r in records]
    flag = {"available": False}
    if any(c is not None for c in conf):
        flag = {"available": True, **precision_recall(np.array([c is False for c in conf]), ~ok)}
    rec = recovery_frames(ok, kid)
    rec_solvable = recovery_frames(ok, kid, ready=solv)
    trackable = error_summary(pe, he, mask=trackable_frames(solv, kid))
    step_median = percentile([r["track"]["wall_ms"] for r in records], 50)
    tracked_rate = trackable["rate"]
    return {"settings": _settings(cfg, wall_s, len(records)),
            "all": error_summary(pe, he), "solvable": error_summary(pe, he, mask=solv),
            "trackable": trackable,
            "kidnaps": {"frames": kid, "recovery_frames": rec, "recovery_from_solvable": rec_solvable,
                        "max_recovery": max((r for r in rec if r is not None), default=None),
                        "unrecovered": sum(r is None for r in rec)},
            "falls": {"frames": falls, "recovery_frames": recovery_frames(ok, falls)},
            "step_ms": stage_summary([{"wall": r["track"]["wall_ms"]} for r in records])["wall"],
            "yardstick": _yardstick(yardstick, step_median),
            "global_searches": sum(r["track"].get("mode") == "global" for r in records),
            "not_confident_flag": flag,
            "ellipse_1sigma": _ellipse_coverage(records, "track", ok),
            "targets": [{"target": "frames within 30 cm / 15°", "measured": float(ok.mean()), "goal": ">= 0.995",
                         "met": bool(ok.mean() >= 0.995)},
                        {"target": "trackable frames within 30 cm / 15°", "measured": tracked_rate,
                         "goal": ">= 0.995", "met": bool(tracked_rate >= 0.995)},
                        _recovery_target("recovery after a kidnap (frames)", rec),
                        _recovery_target("recovery after a kidnap, from the first solvable frame (frames)",
                                         rec_solvable),
                        {"target": "tracking step median (ms)", "measured": step_median, "goal": "<= 3",
                         "met": step_median <= 3.0}]}


def _yardstick(times: Sequence[float], step_median_ms: float) -> dict[str, Any]:
    """The machine's yardstick over the run (ms) and the step median in units of it."""
    if not len(times):
        return {"n": 0}
    med = percentile(list(times), 50)
    return {"n": len(times), "median_ms": med, "min_ms": float(min(times)), "max_ms": float(max(times)),
            "step_median_per_yardstick": step_median_ms / med if med > 0 else float("nan")}


def _recovery_target(label: str, rec: list[int | None]) -> dict[str, Any]:
    """The "≤ 5 frames after every kidnap" target row of recovery counts (None: never)."""
    worst = max((r for r in rec if r is not None), default=float("nan"))
    return {"target": label, "measured": worst, "goal": "<= 5",
            "met": bool(rec) and all(r is not None and r <= 5 for r in rec)}
