"""``mapmatch bench --plugin aerial --track``: simulated flights tracked frame to frame.

Each flight (a lawn-mower survey and a straight transect, :mod:`mapmatch_aerial.sim.flight`)
is rendered from a view epoch and tracked on the map epoch with the core
:class:`~mapmatch.tracking.Tracker` under the plugin's calibrated options
(:data:`~mapmatch_aerial.tuning.TRACKER`), fed each frame's odometry (velocity × dt with
noise and bias), compass and timestamp. The matcher is told the nominal camera; the
flight's height wanders and its gimbal wobbles. Reported: the share of frames within
25 m and 5° of the truth, the step's time (median, one core), and how the frames were
searched (tracked, global), and whether the reported uncertainty holds on the tracked frames:
the share whose truth lies inside the 1-σ ellipse of the reported position covariance
(Mahalanobis² ≤ 2.30: 68 % when the covariance is right) and the share of the confident ones
whose error is within the protection radius.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mapmatch.bench.progress import progress
from mapmatch.geometry import Camera, angle_diff_deg
from mapmatch.tracking import Tracker, TrackerConfig

from ..camerafit import typical_sigmas
from ..sim.flight import FlightPlan, simulate_flight
from ..tuning import TRACKER

__all__ = ["FLIGHT_CAMERA", "run_flight", "flight_markdown", "major_sigma_m"]

SUCCESS_M, SUCCESS_DEG = 25.0, 5.0
# the Mahalanobis² of the ellipse that holds 68 % of a 2-D Gaussian (χ²₂ at 0.68; the integrity bench's)
ELLIPSE_1SIGMA = 2.30

# a survey camera: 640 × 480, 65° across, 700 m above the ground, 10° off nadir, known as an
# aircraft typically knows it (σ 7.5 % of the height, 1.5°: its height wanders, its gimbal wobbles)
_NOMINAL = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, 700.0, 80.0)
FLIGHT_CAMERA = _NOMINAL.with_(**typical_sigmas(_NOMINAL))


class _Holder:
    """What a Tracker needs of a locator: its matcher (the bench builds one per map)."""

    def __init__(self, matcher: Any) -> None:
        self.matcher = matcher


def run_flight(map_path: str, views_path: str, *, kind: str, seed: int, options: dict[str, Any],
               frames: int | None = None, camera: Camera = FLIGHT_CAMERA,
               start_sigma_m: float | None = None, tracker: dict[str, Any] | None = None,
               imu_deg: float | None = None) -> dict[str, Any]:
    """One flight of ``kind`` over ``views_path``'s epoch, tracked on ``map_path``.

    ``tracker``: :class:`~mapmatch.tracking.TrackerConfig` options by their flat names, over the
    plugin's :data:`~mapmatch_aerial.tuning.TRACKER`.

    ``start_sigma_m``: the tracker is told where the flight starts (the last GNSS fix before
    the signal is lost), the true first ground point off by N(0, this) on each axis (metres)
    with the first compass reading, and starts there with this 1-σ (``start_sigma_m`` of
    :class:`~mapmatch.tracking.TrackerConfig`); None: a blind start (a global search).

    ``imu_deg``: each frame's true gimbal tilt and roll plus N(0, this) each (degrees) are
    the tracker's attitude reading (``attitude_deg``, ``attitude_sigma_deg`` this); None: no
    reading (each frame estimates them from the told camera and its σ).

    Returns
    -------
    dict
        ``success`` (share within 25 m and 5°), ``step_ms_median`` / ``step_cpu_ms_median``,
        ``step_ms_p90``, ``modes`` (frames per search mode), ``max_error_m`` and per-frame
        ``rows``: the answer, the odometry's prediction (tracked and predicted frames) and the
        truth (map metres), the error along and across the true heading (metres), the score, the
        confidence and the reported position covariance (m², None without one).
    """
    from .crossepoch import _map_opts, _matcher, _search_opts, _tag, _views, jitter
    from ..plugin import make_ortho

    ortho = make_ortho(map_path, **_map_opts(options))
    view_map = _views(views_path)
    fl = simulate_flight(view_map, camera, FlightPlan(kind=kind), rng=[seed, _tag(views_path), len(kind)],
                         also_on=ortho.raster, max_frames=frames, jitter=jitter)
    matcher = _matcher(ortho, camera, "pso", _search_opts(options))
    config = TrackerConfig().with_values(**{**TRACKER, **(tracker or {})})
    start = None
    if start_sigma_m is not None:
        off = np.random.default_rng([seed, _tag(views_path), len(kind), 7]).normal(0.0, start_sigma_m, 2)
        start = (fl[0].x + float(off[0]), fl[0].y + float(off[1]), fl[0].compass_deg)
        config = config.with_values(start_sigma_m=float(start_sigma_m))
    tracker = Tracker(_Holder(matcher), config=config, rng=seed, start=start)
    imu = np.random.default_rng([seed, _tag(views_path), len(kind), 11])
    rows = []
    for f in progress(fl, desc=f"{kind}: {Path(views_path).stem} on {Path(map_path).stem}"):
        reading = {}
        if imu_deg is not None:
            tilt, roll = f.camera.attitude_deg
            noise = imu.normal(0.0, imu_deg, 2)
            reading = {"attitude_deg": (tilt + float(noise[0]), roll + float(noise[1])), "attitude_sigma_deg": imu_deg}
        t0, c0 = time.perf_counter(), time.process_time()
        r = tracker.step(f.image, heading_deg=f.compass_deg, odometry=f.odometry, timestamp=f.timestamp, **reading)
        ms, cpu = 1000.0 * (time.perf_counter() - t0), 1000.0 * (time.process_time() - c0)
        err = math.hypot(r.x - f.x, r.y - f.y)
        herr = abs(float(angle_diff_deg(r.heading_deg, f.heading_deg)))
        along, across = _along_across(r.x - f.x, r.y - f.y, f.heading_deg)
        pred = None if r.predicted is None else [float(r.predicted.x), float(r.predicted.y)]
        rows.append({"x": float(r.x), "y": float(r.y), "true_x": f.x, "true_y": f.y, "predicted": pred,
                     "error_along_m": along, "error_across_m": across, "confidence": r.confidence,
                     "covariance": None if r.covariance is None else np.asarray(r.covariance, float)[:2, :2].tolist(),
                     "error_m": err, "heading_error_deg": herr, "ms": ms, "cpu_ms": cpu, "mode": r.mode,
                     "reason": r.reason, "score": r.score, "ok": bool(err <= SUCCESS_M and herr <= SUCCESS_DEG),
                     "altitude_m": f.camera.height_m, "est_altitude_m": r.extra.get("altitude_m"),
                     "odometry_scale_error": r.extra.get("odometry_scale_error"),
                     "confident": bool(r.confident), "protection_m": r.protection_radius_m,
                     "inside_1sigma": _inside(r.covariance, r.x - f.x, r.y - f.y),
                     "mahalanobis2": _mahalanobis2(r.covariance, r.x - f.x, r.y - f.y),
                     "sigma_major_m": major_sigma_m(r.covariance)})
    modes: dict[str, int] = {}
    for r in rows:
        modes[r["mode"]] = modes.get(r["mode"], 0) + 1
    out = {"map": str(map_path), "views": str(views_path), "kind": kind, "frames": len(rows),
           "start_sigma_m": start_sigma_m, "imu_deg": imu_deg,
           "success": sum(r["ok"] for r in rows) / max(len(rows), 1),
           "max_error_m": max(r["error_m"] for r in rows),
           "median_error_m": statistics.median(r["error_m"] for r in rows),
           "step_ms_median": statistics.median(r["ms"] for r in rows),
           "step_ms_p90": float(np.percentile([r["ms"] for r in rows], 90)),
           "step_cpu_ms_median": statistics.median(r["cpu_ms"] for r in rows), "modes": modes,
           **uncertainty_shares(rows), "rows": rows}
    print(f"{kind} {Path(views_path).stem} on {Path(map_path).stem}: {100 * out['success']:.1f}% within "
          f"{SUCCESS_M:g} m, step {out['step_ms_median']:.0f} ms ({out['step_cpu_ms_median']:.0f} CPU), {modes}",
          file=sys.stderr)
    return out


def _along_across(dx: float, dy: float, heading_deg: float) -> tuple[float, float]:
    """The error ``(dx, dy)`` (metres) along the heading and across it (to its left), metres."""
    h = math.radians(heading_deg)
    return dx * math.cos(h) + dy * math.sin(h), -dx * math.sin(h) + dy * math.cos(h)


def _mahalanobis2(cov: Any, dx: float, dy: float) -> float | None:
    """The squared Mahalanobis distance of the error ``(dx, dy)`` (metres) under ``cov``'s
    position block (None without a covariance, inf for a singular one)."""
    if cov is None:
        return None
    d = np.array([dx, dy])
    try:
        return float(d @ np.linalg.solve(np.asarray(cov, float)[:2, :2], d))
    except np.linalg.LinAlgError:
        return math.inf


def _inside(cov: Any, dx: float, dy: float) -> bool | None:
    """Whether the error ``(dx, dy)`` (metres) lies inside the 1-σ ellipse of ``cov``'s position
    block (None without a covariance)."""
    m2 = _mahalanobis2(cov, dx, dy)
    return None if m2 is None else bool(m2 <= ELLIPSE_1SIGMA)


def major_sigma_m(cov: Any) -> float | None:
    """1-σ of the position covariance's larger axis, metres (None without one)."""
    if cov is None:
        return None
    return float(math.sqrt(max(float(np.linalg.eigvalsh(np.asarray(cov, float)[:2, :2])[-1]), 0.0)))


def uncertainty_shares(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Of a flight's tracked frames (mode ``track``): the share inside their 1-σ ellipse
    (``ellipse_share``, of ``ellipse_frames`` with a covariance), the share of the confident
    ones within their protection radius (``protection_share``, of ``confident_frames``), and the
    median 1-σ of the larger axis (``sigma_major_median_m``). NaN where no frame counts."""
    tracked = [r for r in rows if r["mode"] == "track"]
    ell = [r["inside_1sigma"] for r in tracked if r["inside_1sigma"] is not None]
    conf = [r for r in tracked if r["confident"] and r["protection_m"] is not None]
    major = [r["sigma_major_m"] for r in tracked if r["sigma_major_m"] is not None]
    return {"ellipse_share": float(np.mean(ell)) if ell else math.nan, "ellipse_frames": len(ell),
            "protection_share": float(np.mean([r["error_m"] <= r["protection_m"] for r in conf])) if conf else math.nan,
            "confident_frames": len(conf),
            "sigma_major_median_m": statistics.median(major) if major else math.nan}


def flight_markdown(flights: list[dict[str, Any]]) -> str:
    """The flights as a Markdown table."""
    from .crossepoch import _epoch

    lines = [f"Flights tracked frame to frame (success: ≤ {SUCCESS_M:g} m and ≤ {SUCCESS_DEG:g}°; step times "
             "on one core):", "",
             "| flight | map | views | frames | success | median err (m) | max err (m) | step ms median | "
             "step ms p90 | step CPU ms median | tracked / global / predicted | tracked in 1-σ ellipse | "
             "confident tracked within protection | σ major median (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in flights:
        m = r["modes"]
        lines.append(f"| {r['kind']} | {_epoch(r['map'])} | {_epoch(r['views'])} | {r['frames']} | "
                     f"{100 * r['success']:.1f}% | {r['median_error_m']:.1f} | {r['max_error_m']:.1f} | "
                     f"{r['step_ms_median']:.1f} | {r['step_ms_p90']:.1f} | {r['step_cpu_ms_median']:.1f} | "
                     f"{m.get('track', 0)} / {m.get('global', 0)} / {m.get('predict', 0)} | "
                     f"{_share(r['ellipse_share'], r['ellipse_frames'])} | "
                     f"{_share(r['protection_share'], r['confident_frames'])} | {r['sigma_major_median_m']:.1f} |")
    return "\n".join(lines) + "\n"


def _share(v: float, n: int) -> str:
    return "n/a" if not math.isfinite(v) else f"{100 * v:.1f}% of {n}"
