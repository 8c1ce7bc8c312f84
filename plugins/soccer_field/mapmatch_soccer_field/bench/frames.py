"""One frame of the bench: render it, judge it (the oracle) and locate it, as a record.

A :class:`FrameWorker` is built once per worker process. A frame's record is a dict: the
truth and the trouble (:func:`frame_truth`), the oracle's verdict (``oracle_*``) and
each optimiser's answer (:func:`result_record`); the summaries add its errors.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from mapmatch.bench.metrics import angle_error_deg, position_error_m, success
from mapmatch.errors import MapmatchError

from ..field import field_model
from ..sim.match import MatchFrame, simulate_match
from .config import BenchConfig
from .imu import imu_errors
from .oracle import judge_view, oracle_grid, view_check

__all__ = ["FrameWorker", "frame_truth", "locate_record", "result_record", "make_match"]


class FrameWorker:
    """Renders, judges (oracle) and locates frames; built once per worker process.

    Parameters
    ----------
    config : BenchConfig
        The run.
    locate : bool, keyword-only
        Locate each frame with every configured optimiser (False: return the image
        instead, for sequence mode).
    """

    def __init__(self, config: BenchConfig, *, locate: bool = True) -> None:
        from mapmatch.locator import Locator

        from ..sim.jittered_camera import jittered

        self.config, self.do_locate = config, locate
        self.field = field_model(config.field)
        self.camera = config.camera()
        self.jcam = jittered(self.field, self.camera)
        self.oracle_grid = oracle_grid(self.field)
        # the attitude sensor's errors (``--imu``): the same per frame as in sequence mode
        self.imu = None if config.imu_deg is None else imu_errors(config.seed, config.frames, config.imu_deg)
        self.locators = {} if not locate else {
            o: Locator("soccer_field", camera=self.camera, optimiser=o, preset=config.preset, field=config.field)
            for o in config.optimisers}

    def render(self, f: MatchFrame) -> np.ndarray:
        """The frame's image (BGR uint8, the nominal camera's size)."""
        return self.jcam.render(x=f.x, y=f.y, heading_deg=f.heading_deg, tilt_deg=f.tilt_deg, roll_deg=f.roll_deg,
                                height_m=f.height_m, scene=f.make_scene(), rng=f.render_seed,
                                obstacles=f.obstacles)

    def judge(self, f: MatchFrame) -> dict[str, float]:
        """The oracle's verdict on the frame, as the actual (jittered) camera sees it."""
        cam = self.jcam.actual(tilt_deg=f.tilt_deg, roll_deg=f.roll_deg, height_m=f.height_m)
        return judge_view(self.field, self.oracle_grid, cam, x=f.x, y=f.y, heading_deg=f.heading_deg,
                          occluders=f.obstacles)

    def __call__(self, f: MatchFrame) -> dict[str, Any]:
        t0 = time.perf_counter()
        img = self.render(f)
        t1 = time.perf_counter()
        rec: dict[str, Any] = {**frame_truth(f), **{f"oracle_{k}": v for k, v in self.judge(f).items()},
                               "render_ms": 1000 * (t1 - t0), "oracle_ms": 1000 * (time.perf_counter() - t1)}
        if not self.do_locate:
            rec["image"] = img
            return rec
        reading = None
        if self.imu is not None:
            reading = (f.tilt_deg + float(self.imu[f.index, 0]), f.roll_deg + float(self.imu[f.index, 1]))
            rec.update(imu_tilt_deg=reading[0], imu_roll_deg=reading[1])
        for name, loc in self.locators.items():
            rec[name] = locate_record(loc, img, prior_deg=f.prior_deg if self.config.compass else None,
                                      rng=f.locate_seed, truth=(f.x, f.y, f.heading_deg), attitude_deg=reading,
                                      attitude_sigma_deg=self.config.imu_deg)
        return rec


def frame_truth(f: MatchFrame) -> dict[str, Any]:
    """The per-frame columns that describe the truth and the trouble."""
    return {"index": f.index, "t_s": f.t_s, "x": f.x, "y": f.y, "heading_deg": f.heading_deg,
            "prior_deg": f.prior_deg, "tilt_deg": f.tilt_deg, "roll_deg": f.roll_deg, "height_m": f.height_m,
            "turn_dps": f.turn_dps, "blur_px": f.scene.get("blur_px", 0.0), "brightness": f.scene.get("brightness"),
            "noise_sigma": f.scene.get("noise_sigma"), "motion": f.motion, "event": f.event,
            "robots_near": sum(1 for o in f.obstacles if np.hypot(o[0] - f.x, o[1] - f.y) < 3.0)}


def locate_record(loc: Any, img: np.ndarray, *, prior_deg: float | None, rng: int,
                  truth: tuple[float, float, float] | None = None, attitude_deg: tuple[float, float] | None = None,
                  attitude_sigma_deg: float | None = None) -> dict[str, Any]:
    """Locate one image; the answer's columns (NaN pose and ``error`` set when it raised).

    ``attitude_deg`` (tilt, roll; degrees) is an attitude sensor's reading of the camera,
    of 1-σ ``attitude_sigma_deg`` (``Locator.locate``'s); None: the locator is given none.

    Without a compass (``prior_deg`` None) the pose columns are the answer's hypothesis
    nearest ``truth`` (the field's twins are equal; the answer itself is ``answer_x``…),
    and ``truth_listed`` says whether the truth is among the hypotheses.
    """
    t0 = time.perf_counter()
    try:
        kw: dict[str, Any] = {}
        if attitude_deg is not None:
            kw = {"attitude_deg": attitude_deg, "attitude_sigma_deg": attitude_sigma_deg}
        r = loc.locate(img, heading_deg=prior_deg, rng=rng, **kw)
    except MapmatchError as exc:
        return {"x": float("nan"), "y": float("nan"), "h": float("nan"), "error": type(exc).__name__,
                "wall_ms": 1000 * (time.perf_counter() - t0)}
    rec = result_record(r, wall_ms=1000 * (time.perf_counter() - t0))
    if prior_deg is None and truth is not None:
        hyps = list(getattr(r, "hypotheses", ()) or ()) or [r]
        pe = [float(position_error_m(h.x, h.y, truth[0], truth[1])) for h in hyps]
        he = [float(angle_error_deg(h.heading_deg, truth[2])) for h in hyps]
        k = int(np.argmin([p + e / 50.0 for p, e in zip(pe, he)]))
        rec.update(answer_x=r.x, answer_y=r.y, answer_h=r.heading_deg, x=hyps[k].x, y=hyps[k].y,
                   h=hyps[k].heading_deg, truth_listed=bool(success(pe[k], he[k])),
                   ambiguous=getattr(r, "ambiguous", None), hypotheses=len(hyps))
    return rec


def result_record(r: Any, *, wall_ms: float) -> dict[str, Any]:
    """The columns of a :class:`~mapmatch.result.LocateResult`."""
    extra = getattr(r, "extra", {}) or {}
    confident = getattr(r, "confident", None)
    cov = getattr(r, "covariance", None)
    att = extra.get("attitude_deg")
    return {"x": r.x, "y": r.y, "h": r.heading_deg, "score": r.score, "evaluations": r.evaluations,
            "source": r.heading_source, "points": r.n_points, "timings": dict(r.timings_ms), "wall_ms": wall_ms,
            "confident": extra.get("confident") if confident is None else bool(confident),
            "confidence": getattr(r, "confidence", None),
            "cov_xy": None if cov is None else np.asarray(cov, float)[:2, :2].tolist(),
            "second_score": None if r.second is None else r.second.score,
            "mode": getattr(r, "mode", None), "error": "",
            # the camera's tilt and roll the answer found (degrees, as the truth's; NaN without a polish)
            "est_tilt_deg": float("nan") if att is None else float(att[0]),
            "est_roll_deg": float("nan") if att is None else float(att[1]),
            "looks_spread_m": extra.get("looks_spread_m", float("nan"))}


def _worker_factory(config: BenchConfig, locate: bool) -> FrameWorker:
    return FrameWorker(config, locate=locate)


def make_match(cfg: BenchConfig) -> list[MatchFrame]:
    """The run's match (same config, same frames)."""
    field_, camera = field_model(cfg.field), cfg.camera()
    check = view_check(field_, camera) if cfg.placement == "view" and cfg.track else None
    return simulate_match(field_, camera, frames=cfg.frames, scenario=cfg.scenario(), rng=cfg.seed,
                          place_check=check)


def _errors(records: list[dict[str, Any]], name: str) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and heading (°) errors of one optimiser's answers; also stored in the records."""
    x = np.array([r[name]["x"] for r in records], float)
    y = np.array([r[name]["y"] for r in records], float)
    h = np.array([r[name]["h"] for r in records], float)
    tx, ty, th = (np.array([r[k] for r in records], float) for k in ("x", "y", "heading_deg"))
    pe, he = position_error_m(x, y, tx, ty), angle_error_deg(h, th)
    ok = success(pe, he)
    for r, p, a, o in zip(records, pe, he, ok):
        r[name].update(pos_err_m=float(p), head_err_deg=float(a), ok=bool(o))
    return pe, he


def _ellipse_coverage(records: list[dict[str, Any]], name: str, ok: np.ndarray) -> dict[str, float]:
    """Share of successful frames flagged confident whose truth lies in the reported 1-σ
    position ellipse (the answers a navigation stack fuses).

    For a calibrated 2-D Gaussian that share is 68.3 % (Mahalanobis² ≤ 2.30).
    """
    d2 = []
    for r, good in zip(records, ok):
        cov = r[name].get("cov_xy")
        if not good or cov is None or r[name].get("confident") is False:
            continue
        d = np.array([r[name]["x"] - r["x"], r[name]["y"] - r["y"]])
        d2.append(float(d @ np.linalg.solve(np.asarray(cov, float), d)))
    if not d2:
        return {"frames": 0, "inside": float("nan")}
    d2a = np.array(d2)
    return {"frames": len(d2a), "inside": float(np.mean(d2a <= 2.30)), "median_mahalanobis2": float(np.median(d2a))}
