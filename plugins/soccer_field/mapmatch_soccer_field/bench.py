"""``mapmatch bench --plugin soccer_field``: the paper's Tables 1–2 on a simulated match.

A humanoid walks a simulated match (:mod:`.match`) at 12.5 fps; every frame is rendered
with that frame's trouble (other robots, ball, worn lines, lighting, noise, motion blur,
unannounced camera tilt/roll/height jitter; :mod:`.simcamera`) and located from scratch
with a compass prior of σ ≈ 15°. An oracle (exact visible line points, exact heading,
exhaustive search) marks the frames that one image can locate at all. The report
(Markdown + JSON + PNG figures) puts the result beside the paper's numbers.

With ``--track`` the match runs as one sequence through ``mapmatch.tracking.Tracker``
with noisy odometry and kidnaps; the robot starts, and a kidnap puts it, where its view
alone locates it (``--placement view``, the default) or anywhere on the field
(``--placement anywhere``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import functools
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mapmatch.bench import figures as figs
from mapmatch.bench.arguments import BenchArgumentParser, parse_or_exit_code
from mapmatch.bench.metrics import (SUCCESS_DEG, SUCCESS_M, angle_error_deg, error_summary, percentile,
                                    position_error_m, precision_recall, recovery_frames, rounds, stage_summary,
                                    success, trackable_frames)
from mapmatch.bench.progress import progress
from mapmatch.bench.report import fmt, md_table, write_report
from mapmatch.bench.runner import run_pool
from mapmatch.bench.yardstick import yardstick_ms
from mapmatch.sensors import attitude_reading
from mapmatch.errors import MapmatchError

from .field import field_model
from .match import MatchFrame, MatchScenario, simulate_match

__all__ = ["main", "BenchConfig", "FrameWorker", "oracle", "run", "summarise", "markdown"]

PAPER = {"frames": 56558, "successes": 52827, "rate": 52827 / 56558, "position_cm_mean": 11.23,
         "position_cm_max": 29.35, "heading_deg_mean": 6.25, "heading_deg_max": 14.78,
         "evaluations_exhaustive": 21600, "evaluations_pso_max": 2000}
TARGETS = {"success_rate": 0.98, "position_cm_mean": 3.0, "heading_deg_mean": 1.0, "pso_vs_exhaustive": 0.99,
           "evaluations_max": 2000, "optimise_ratio": 0.5, "total_ms_median": 10.0}
STAGES = ("extract", "ipm", "heading", "optimise", "refine", "total")
N_ROUNDS = 20
ORACLE_SPACING_M = 0.025
# eq. (11) values this close to the best are the same placement quality (the dense
# correlation's float noise is about 1e-7)
ORACLE_TIE = 1e-6
TRACK_BLOCK = 128  # frames rendered ahead of the tracker in sequence mode (about 120 MB)


@dataclass(frozen=True)
class BenchConfig:
    """What one bench run does (the parsed command line).

    Attributes
    ----------
    frames : int
        Frames of the match.
    seed : int
        Seed of everything (match, rendering, optimisers).
    preset : str
        Locator preset (``"default"`` or ``"paper"``).
    optimisers : tuple of str
        Optimisers run on the same frames (``("pso",)``, ``("exhaustive",)`` or both).
    workers : int
        Worker processes.
    out : Path
        Report folder.
    track : bool
        Sequence mode (needs ``mapmatch.tracking``).
    kidnaps : int
        Teleports of the robot during the match.
    placement : {"view", "anywhere"}
        Where the robot starts and where a kidnap puts it: ``"view"``, a uniform pose
        redrawn until the oracle locates the robot from the view there (nominal camera,
        no other robots; :func:`view_check`), as a referee puts a robot down facing the
        field; ``"anywhere"``, any uniform pose (also facing out of the field, where no
        view locates the robot until it turns back).
    field : str
        Field model name.
    imu_deg : float or None
        Sequence mode: each frame, the tracker gets an attitude reading (an IMU's) off the
        true tilt and roll by about this 1-σ (degrees): a constant bias and white noise of
        ``imu_deg / √2`` each. None: no reading (the attitude comes from the lines).
    """

    frames: int = 2000
    seed: int = 0
    preset: str = "default"
    optimisers: tuple[str, ...] = ("pso",)
    workers: int = 1
    out: Path = Path("bench-out")
    track: bool = False
    kidnaps: int = 0
    placement: str = "view"
    field: str = "spl"
    imu_deg: float | None = None

    def scenario(self) -> MatchScenario:
        """The match scenario of this run."""
        return MatchScenario(kidnaps=self.kidnaps)


# ====================================================================== command line
def _parser() -> argparse.ArgumentParser:
    ap = BenchArgumentParser(prog="mapmatch bench --plugin soccer_field",
                             description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--frames", type=_positive, default=2000, help="frames of the match (default 2000)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the match and the optimisers (default 0)")
    ap.add_argument("--preset", choices=("default", "paper"), default="default", help="locator preset")
    ap.add_argument("--optimiser", choices=("pso", "exhaustive", "both"), default="pso",
                    help="optimiser(s); 'both' runs them on the same frames (default pso)")
    ap.add_argument("--workers", type=_positive, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", type=Path, default=Path("bench-out"), help="report folder (default ./bench-out)")
    ap.add_argument("--track", action="store_true", help="sequence mode: track with odometry and kidnaps")
    ap.add_argument("--kidnaps", type=_non_negative, default=None,
                    help="teleports of the robot (default: 0, or 3 with --track)")
    ap.add_argument("--placement", choices=("view", "anywhere"), default=None,
                    help="with --track: where the robot starts and kidnaps put it: where its view alone "
                         "locates it (default, view), or anywhere")
    ap.add_argument("--field", choices=("spl", "kidsize"), default="spl", help="field model (default spl)")
    ap.add_argument("--imu", type=float, default=None, metavar="DEG",
                    help="with --track: give the tracker the camera's tilt and roll each frame, "
                         "DEG 1-sigma off (half bias, half noise); default: none")
    return ap


def _positive(s: str) -> int:
    v = int(s)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {s}")
    return v


def _non_negative(s: str) -> int:
    v = int(s)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {s}")
    return v


def config_from_args(args: argparse.Namespace) -> BenchConfig:
    """The :class:`BenchConfig` of parsed arguments."""
    opts = ("pso", "exhaustive") if args.optimiser == "both" else (args.optimiser,)
    kidnaps = args.kidnaps if args.kidnaps is not None else (3 if args.track else 0)
    return BenchConfig(frames=args.frames, seed=args.seed, preset=args.preset, optimisers=opts,
                       workers=args.workers, out=args.out, track=args.track, kidnaps=kidnaps,
                       placement=args.placement or "view", field=args.field, imu_deg=args.imu)


def main(argv: Sequence[str]) -> int:
    """Run the soccer-field bench; returns the exit status (2 on bad arguments)."""
    parsed = parse_or_exit_code(_parser(), argv)
    if isinstance(parsed, int):
        return parsed
    cfg = config_from_args(parsed)
    if parsed.placement is not None and not cfg.track:
        print("mapmatch bench: error: --placement needs --track (single frames are placed one by one)",
              file=sys.stderr)
        return 2
    if cfg.imu_deg is not None:
        if not cfg.track:
            print("mapmatch bench: error: --imu needs --track (it feeds the tracker)", file=sys.stderr)
            return 2
        try:
            attitude_reading((0.0, 0.0), cfg.imu_deg)  # the σ the tracker is told
        except MapmatchError as exc:
            print(f"mapmatch bench: error: --imu: {exc}", file=sys.stderr)
            return 2
    if cfg.track:
        try:
            from mapmatch.tracking import Tracker  # noqa: F401  (written by another module's owner)
        except ImportError:
            print("mapmatch bench: error: tracking is not available (mapmatch.tracking is missing)",
                  file=sys.stderr)
            return 2
    try:
        report = run_track(cfg) if cfg.track else run(cfg)
    except MapmatchError as exc:
        print(f"mapmatch bench: error: {exc}", file=sys.stderr)
        return 2
    print(report["markdown_path"])
    return 0


# ====================================================================== per-frame work
def oracle(grid: Any, points: np.ndarray, *, x: float, y: float, heading_deg: float) -> dict[str, float]:
    """Can one image locate this frame at all? Exact points, exact heading, exhaustive search.

    The frame is solvable when every best placement lies within 30 cm of the truth: a
    piece of line that fits equally well at several places of the field (a tie of eq. 11,
    within ``ORACLE_TIE``) has a best placement away from the truth, whichever of them a
    search happens to return first.

    Parameters
    ----------
    grid : MapGrid
        The map, searched over its whole ``search_bounds`` (the bench uses the carpet).
    points : ndarray, shape (n, 2)
        Exact visible line points in the camera ground frame, metres.
    x, y, heading_deg : float, keyword-only
        The true pose.

    Returns
    -------
    dict
        ``points`` (n), ``error_m`` (distance from the truth of the farthest best
        placement; inf with no points), ``ties`` (how many cells score the best) and
        ``solvable`` (1.0 when ``error_m`` is within 30 cm, else 0.0).
    """
    from mapmatch.fitness import Fitness
    from mapmatch.search import Exhaustive

    pts = np.asarray(points, float).reshape(-1, 2)
    if len(pts) == 0:
        return {"points": 0, "error_m": float("inf"), "ties": 0, "solvable": 0.0}
    try:
        fit = Fitness(grid, pts, heading_deg=float(heading_deg), mode="nearest")
    except MapmatchError:  # no point within the fitness radius
        return {"points": len(pts), "error_m": float("inf"), "ties": 0, "solvable": 0.0}
    best = Exhaustive().maximise(fit, grid.search_bounds)
    cells, values = best.samples
    tied = cells[values >= best.value - ORACLE_TIE]
    err = float(np.hypot(tied[:, 0] - x, tied[:, 1] - y).max())
    return {"points": int(len(pts)), "error_m": err, "ties": int(len(tied)), "solvable": float(err <= SUCCESS_M)}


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

        from .plugin import default_camera
        from .simcamera import JitteredCamera

        self.config, self.do_locate = config, locate
        self.field = field_model(config.field)
        self.camera = default_camera()
        self.jcam = JitteredCamera(self.field, self.camera)
        self.oracle_grid = oracle_grid(self.field)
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
        for name, loc in self.locators.items():
            rec[name] = locate_record(loc, img, prior_deg=f.prior_deg, rng=f.locate_seed)
        return rec


def frame_truth(f: MatchFrame) -> dict[str, Any]:
    """The per-frame columns that describe the truth and the trouble."""
    return {"index": f.index, "t_s": f.t_s, "x": f.x, "y": f.y, "heading_deg": f.heading_deg,
            "prior_deg": f.prior_deg, "tilt_deg": f.tilt_deg, "roll_deg": f.roll_deg, "height_m": f.height_m,
            "turn_dps": f.turn_dps, "blur_px": f.scene.get("blur_px", 0.0), "brightness": f.scene.get("brightness"),
            "noise_sigma": f.scene.get("noise_sigma"), "motion": f.motion, "event": f.event,
            "robots_near": sum(1 for o in f.obstacles if np.hypot(o[0] - f.x, o[1] - f.y) < 3.0)}


def locate_record(loc: Any, img: np.ndarray, *, prior_deg: float, rng: int) -> dict[str, Any]:
    """Locate one image; the answer's columns (NaN pose and ``error`` set when it raised)."""
    t0 = time.perf_counter()
    try:
        r = loc.locate(img, heading_deg=prior_deg, rng=rng)
    except MapmatchError as exc:
        return {"x": float("nan"), "y": float("nan"), "h": float("nan"), "error": type(exc).__name__,
                "wall_ms": 1000 * (time.perf_counter() - t0)}
    return result_record(r, wall_ms=1000 * (time.perf_counter() - t0))


def result_record(r: Any, *, wall_ms: float) -> dict[str, Any]:
    """The columns of a :class:`~mapmatch.result.LocateResult`."""
    extra = getattr(r, "extra", {}) or {}
    confident = getattr(r, "confident", None)
    cov = getattr(r, "covariance", None)
    return {"x": r.x, "y": r.y, "h": r.heading_deg, "score": r.score, "evaluations": r.evaluations,
            "source": r.heading_source, "points": r.n_points, "timings": dict(r.timings_ms), "wall_ms": wall_ms,
            "confident": extra.get("confident") if confident is None else bool(confident),
            "confidence": getattr(r, "confidence", None),
            "cov_xy": None if cov is None else np.asarray(cov, float)[:2, :2].tolist(),
            "second_score": None if r.second is None else r.second.score,
            "mode": getattr(r, "mode", None), "error": ""}


def _worker_factory(config: BenchConfig, locate: bool) -> FrameWorker:
    return FrameWorker(config, locate=locate)


# ====================================================================== independent frames
def make_match(cfg: BenchConfig) -> list[MatchFrame]:
    """The run's match (same config, same frames)."""
    from .plugin import default_camera

    field_, camera = field_model(cfg.field), default_camera()
    check = view_check(field_, camera) if cfg.placement == "view" and cfg.track else None
    return simulate_match(field_, camera, frames=cfg.frames, scenario=cfg.scenario(), rng=cfg.seed,
                          place_check=check)


def oracle_grid(field_: Any) -> Any:
    """The map the oracle searches: the whole carpet (it judges the view, not a search box)."""
    from .mapsource import FieldMap

    return FieldMap(field_, search_margin_m=field_.border).grid()


def judge_view(field_: Any, grid: Any, camera: Any, *, x: float, y: float, heading_deg: float,
               occluders: Sequence[tuple[float, float, float]] | None = None) -> dict[str, float]:
    """The :func:`oracle`'s verdict on what ``camera`` at the pose sees of the field's lines
    (``occluders``: other robots, ``(x, y, heading_deg)``), on ``grid`` (:func:`oracle_grid`)."""
    from .render import visible_line_points

    pts = visible_line_points(field_, camera, x=x, y=y, heading_deg=heading_deg, spacing_m=ORACLE_SPACING_M,
                              max_range_m=4.5, occluders=occluders)
    return oracle(grid, pts, x=x, y=y, heading_deg=heading_deg)


def view_check(field_: Any, camera: Any) -> Any:
    """``check(x, y, heading_deg) -> bool``: whether the :func:`oracle` locates a camera
    ``camera`` at that pose from the field's lines it sees (no other robots in the way).

    In sequence mode the robot starts, and kidnaps put it, only where this holds: a kidnap
    tests how soon the tracker notices and finds the robot again, which no localiser can
    do while the view shows no usable line (the robot would have to turn first).
    """
    grid = oracle_grid(field_)

    def check(x: float, y: float, heading_deg: float) -> bool:
        return judge_view(field_, grid, camera, x=x, y=y, heading_deg=heading_deg)["solvable"] > 0

    return check


def run(cfg: BenchConfig) -> dict[str, Any]:
    """Locate every frame of the match independently; write the report; return its summary."""
    t0 = time.perf_counter()
    match = make_match(cfg)
    factory = functools.partial(_worker_factory, cfg, True)
    records = list(progress(run_pool(factory, match, workers=cfg.workers, chunksize=8), total=len(match),
                            desc=f"bench {cfg.preset}"))
    wall = time.perf_counter() - t0
    summary = summarise(records, cfg, wall_s=wall)
    summary["figures"] = draw_figures(records, cfg, match, summary)
    return _write(cfg, summary, records)


def _write(cfg: BenchConfig, summary: dict[str, Any], records: list[dict[str, Any]]) -> dict[str, Any]:
    md = markdown(summary) if not cfg.track else track_markdown(summary)
    paths = write_report(cfg.out, markdown=md, data=summary)
    _write_frames(Path(cfg.out) / "frames.csv", records, cfg.optimisers if not cfg.track else ("track",))
    summary["markdown_path"] = str(paths["markdown"])
    return summary


def _write_frames(path: Path, records: list[dict[str, Any]], names: Sequence[str]) -> None:
    """One CSV row per frame: truth, trouble, oracle, and each optimiser's answer and errors."""
    base = ["index", "t_s", "x", "y", "heading_deg", "prior_deg", "tilt_deg", "roll_deg", "height_m", "turn_dps",
            "blur_px", "brightness", "noise_sigma", "motion", "event", "robots_near", "oracle_points",
            "oracle_error_m", "oracle_ties", "oracle_solvable"]
    cols = ["x", "y", "h", "score", "evaluations", "source", "confident", "pos_err_m", "head_err_deg", "ok",
            "wall_ms", "error"]
    lines = [",".join(base + [f"{n}_{c}" for n in names for c in cols])]
    for r in records:
        row = [_csv(r.get(k)) for k in base]
        for n in names:
            a = r.get(n, {})
            row += [_csv(a.get(c)) for c in cols]
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _csv(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    return str(v)


# ====================================================================== summaries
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


def summarise(records: list[dict[str, Any]], cfg: BenchConfig, *, wall_s: float) -> dict[str, Any]:
    """Every number of the report (Tables 1–2, times, oracle, comparison, targets, failures)."""
    solv = np.array([r["oracle_solvable"] > 0 for r in records], bool)
    out: dict[str, Any] = {"settings": _settings(cfg, wall_s, len(records)), "paper": PAPER,
                           "oracle": {"frames": len(records), "solvable": int(solv.sum()),
                                      "solvable_rate": float(solv.mean()) if len(solv) else float("nan"),
                                      "render_ms": stage_summary([{"render": r["render_ms"],
                                                                   "oracle": r["oracle_ms"]} for r in records])},
               "optimisers": {}}
    for name in cfg.optimisers:
        pe, he = _errors(records, name)
        ok = success(pe, he)
        answered = [r[name] for r in records if not r[name]["error"]]
        conf = [a.get("confident") for a in answered]
        out["optimisers"][name] = {
            "all": error_summary(pe, he),
            "solvable": error_summary(pe, he, mask=solv),
            "evaluations": _evals(answered),
            "stages_ms": stage_summary([{**a["timings"], "wall": a["wall_ms"]} for a in answered]),
            "errors_raised": len(records) - len(answered),
            "confidence": _confidence(records, name, solv, ok, conf),
            "rounds": {"position_cm": 100 * rounds(pe, N_ROUNDS, mask=ok), "heading_deg": rounds(he, N_ROUNDS, mask=ok)},
            "failures": failure_classes(records, name, solv),
        }
    if set(cfg.optimisers) >= {"pso", "exhaustive"}:
        out["comparison"] = _comparison(out["optimisers"])
    out["targets"] = _targets(out, cfg)
    return out


def _settings(cfg: BenchConfig, wall_s: float, n: int) -> dict[str, Any]:
    return {"frames": n, "seed": cfg.seed, "preset": cfg.preset, "optimisers": list(cfg.optimisers),
            "workers": cfg.workers, "field": cfg.field, "track": cfg.track, "kidnaps": cfg.kidnaps,
            "placement": cfg.placement, "imu_deg": cfg.imu_deg,
            "success": f"position error <= {SUCCESS_M * 100:g} cm and heading error <= {SUCCESS_DEG:g} deg",
            "wall_s": wall_s, "date": _dt.datetime.now().isoformat(timespec="seconds"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
            "python": platform.python_version(), "command": command_line(cfg), "scenario": cfg.scenario().knobs()}


def command_line(cfg: BenchConfig) -> str:
    """The command that reproduces this run."""
    opt = "both" if len(cfg.optimisers) > 1 else cfg.optimisers[0]
    s = (f"mapmatch bench --plugin soccer_field --frames {cfg.frames} --seed {cfg.seed} --preset {cfg.preset} "
         f"--optimiser {opt} --workers {cfg.workers} --out {cfg.out}")
    if cfg.field != "spl":
        s += f" --field {cfg.field}"
    if cfg.track:
        s += " --track"
    if cfg.kidnaps != (3 if cfg.track else 0):
        s += f" --kidnaps {cfg.kidnaps}"
    if cfg.track and cfg.placement != "view":
        s += f" --placement {cfg.placement}"
    if cfg.imu_deg is not None:
        s += f" --imu {cfg.imu_deg:g}"
    return s


def _evals(answered: list[dict[str, Any]]) -> dict[str, float]:
    e = np.array([a["evaluations"] for a in answered], float)
    if not len(e):
        return {"median": float("nan"), "mean": float("nan"), "max": float("nan")}
    return {"median": float(np.median(e)), "mean": float(e.mean()), "max": float(e.max())}


def _confidence(records: list[dict[str, Any]], name: str, solv: np.ndarray, ok: np.ndarray,
                conf: list[Any]) -> dict[str, Any]:
    """How often the locator claimed confidence where it should not ("n/a" without a flag)."""
    if not conf or all(c is None for c in conf):
        return {"available": False}
    c = np.array([bool(r[name].get("confident")) for r in records], bool)
    out = {"available": True, "claimed_on_unsolvable": int((c & ~solv).sum()), "unsolvable": int((~solv).sum()),
           # of those claims, the wrong ones (a view the oracle calls ambiguous may still be
           # told apart by what it does not show, or by the compass)
           "claimed_wrong_on_unsolvable": int((c & ~solv & ~ok).sum()),
           "flag_vs_failure": precision_recall(~c, ~ok)}
    out["claimed_on_unsolvable_rate"] = out["claimed_on_unsolvable"] / out["unsolvable"] if out["unsolvable"] else float("nan")
    out["ellipse_1sigma"] = _ellipse_coverage(records, name, ok)
    return out


def _ellipse_coverage(records: list[dict[str, Any]], name: str, ok: np.ndarray) -> dict[str, float]:
    """Share of successful frames whose truth lies in the reported 1-σ position ellipse.

    For a calibrated 2-D Gaussian that share is 68.3 % (Mahalanobis² ≤ 2.30).
    """
    d2 = []
    for r, good in zip(records, ok):
        cov = r[name].get("cov_xy")
        if not good or cov is None:
            continue
        d = np.array([r[name]["x"] - r["x"], r[name]["y"] - r["y"]])
        d2.append(float(d @ np.linalg.solve(np.asarray(cov, float), d)))
    if not d2:
        return {"frames": 0, "inside": float("nan")}
    d2a = np.array(d2)
    return {"frames": len(d2a), "inside": float(np.mean(d2a <= 2.30)), "median_mahalanobis2": float(np.median(d2a))}


def _ellipse_line(el: dict[str, float]) -> str:
    if not el.get("frames"):
        return "1-σ ellipse: n/a (no covariance in results)"
    return (f"Truth inside the reported 1-σ position ellipse: {100 * el['inside']:.1f} % of {el['frames']} "
            f"successful frames (68 % if calibrated; a tracked frame's covariance is its fix's peak "
            f"covariance × `Tracker.covariance_scale`).")


def _comparison(opt: dict[str, Any]) -> dict[str, float]:
    p, e = opt["pso"], opt["exhaustive"]

    def ratio(a: float, b: float) -> float:
        return a / b if b else float("nan")

    return {"success_ratio_solvable": ratio(p["solvable"]["rate"], e["solvable"]["rate"]),
            "success_ratio_all": ratio(p["all"]["rate"], e["all"]["rate"]),
            "optimise_median_ratio": ratio(p["stages_ms"].get("optimise", {}).get("median", float("nan")),
                                           e["stages_ms"].get("optimise", {}).get("median", float("nan")))}


def _targets(s: dict[str, Any], cfg: BenchConfig) -> list[dict[str, Any]]:
    """Issue 3's targets for the default preset (measured for any preset, for comparison)."""
    name = "pso" if "pso" in s["optimisers"] else cfg.optimisers[0]
    o = s["optimisers"][name]
    sol = o["solvable"]
    rows = [("success over solvable frames", sol["rate"], ">= 0.98", sol["rate"] >= TARGETS["success_rate"]),
            ("mean position error, successful solvable frames (cm)", sol["position_cm"]["mean"], "<= 3",
             sol["position_cm"]["mean"] <= TARGETS["position_cm_mean"]),
            ("mean heading error, successful solvable frames (deg)", sol["heading_deg"]["mean"], "<= 1",
             sol["heading_deg"]["mean"] <= TARGETS["heading_deg_mean"]),
            ("max fitness evaluations per frame", o["evaluations"]["max"], "<= 2000",
             o["evaluations"]["max"] <= TARGETS["evaluations_max"]),
            ("end-to-end median (ms, one core)", o["stages_ms"].get("total", {}).get("median"), "<= 10",
             (o["stages_ms"].get("total", {}).get("median") or np.inf) <= TARGETS["total_ms_median"])]
    c = s.get("comparison")
    if c:
        rows += [("PSO / exhaustive success (solvable)", c["success_ratio_solvable"], ">= 0.99",
                  c["success_ratio_solvable"] >= TARGETS["pso_vs_exhaustive"]),
                 ("PSO / exhaustive optimise-step median", c["optimise_median_ratio"], "<= 0.5",
                  c["optimise_median_ratio"] <= TARGETS["optimise_ratio"])]
    return [{"target": t, "measured": m, "goal": g, "met": bool(ok)} for t, m, g, ok in rows]


def failure_classes(records: list[dict[str, Any]], name: str, solv: np.ndarray) -> dict[str, Any]:
    """Why frames failed: counts of failed frames by a few telling properties.

    Classes (a frame can be in several): ``raised`` (the locator raised), ``wrong_side``
    (answer within 30 cm of the 180°-symmetric pose), ``heading_wrong`` (heading error
    > 15°), ``position_only`` (heading right, position wrong), ``prior_off_45`` (compass
    error > 45°), ``blur_2px`` (motion blur ≥ 2 px), ``robot_3m`` (another robot within
    3 m), ``outside_lines`` (camera outside the field lines), ``few_oracle_points`` (fewer
    than 40 exact line points in view); split by oracle-solvable and unsolvable frames.
    """
    out: dict[str, Any] = {}
    for label, sel in (("solvable", solv), ("unsolvable", ~solv)):
        fails = [r for r, s in zip(records, sel) if s and not r[name].get("ok")]
        cls: dict[str, int] = {"failed": len(fails)}
        for r in fails:
            a = r[name]
            flags = {
                "raised": bool(a["error"]),
                "wrong_side": bool(not a["error"] and np.hypot(a["x"] + r["x"], a["y"] + r["y"]) <= SUCCESS_M),
                "heading_wrong": bool(not a["error"] and a["head_err_deg"] > SUCCESS_DEG),
                "position_only": bool(not a["error"] and a["head_err_deg"] <= SUCCESS_DEG),
                "prior_off_45": bool(angle_error_deg(r["prior_deg"], r["heading_deg"]) > 45),
                "blur_2px": bool(r["blur_px"] >= 2.0),
                "robot_3m": bool(r["robots_near"] > 0),
                "outside_lines": bool(abs(r["x"]) > 4.5 or abs(r["y"]) > 3.0),
                "few_oracle_points": bool(r["oracle_points"] < 40),
            }
            for k, v in flags.items():
                cls[k] = cls.get(k, 0) + int(v)
        out[label] = cls
    return out


# ====================================================================== figures
def draw_figures(records: list[dict[str, Any]], cfg: BenchConfig, match: list[MatchFrame],
                 summary: dict[str, Any]) -> dict[str, str]:
    """Fig. 9–12 (fitness surface and swarm of one traced frame; errors per round, histograms)."""
    out = Path(cfg.out)
    done: dict[str, str] = {}
    series = {n: (np.asarray(s["rounds"]["position_cm"]), np.asarray(s["rounds"]["heading_deg"]))
              for n, s in summary["optimisers"].items()}
    done["errors_per_round"] = str(figs.error_rounds(out / "fig11_12_errors_per_round.png", series))
    hist = {n: (100 * np.array([r[n]["pos_err_m"] for r in records]), np.array([r[n]["head_err_deg"] for r in records]))
            for n in cfg.optimisers}
    done["histograms"] = str(figs.error_histograms(out / "fig_error_histograms.png", hist))
    done.update(_traced_figures(records, cfg, match, out))
    return done


def _traced_figures(records: list[dict[str, Any]], cfg: BenchConfig, match: list[MatchFrame],
                    out: Path) -> dict[str, str]:
    """Trace one solvable frame with the PSO locator (first solvable frame) for Fig. 9 and 10."""
    from mapmatch.locator import Locator

    i = next((k for k, r in enumerate(records) if r["oracle_solvable"] > 0), 0)
    f = match[i]
    worker = FrameWorker(cfg, locate=False)
    img = worker.render(f)
    loc = Locator("soccer_field", camera=worker.camera, optimiser="pso", preset=cfg.preset, field=cfg.field)
    try:
        res, tr = loc.trace(img, heading_deg=f.prior_deg, rng=f.locate_seed, record=True)
    except MapmatchError:
        return {}
    grid = loc.grid
    surface = _surface(tr.fitness, grid, res.heading_deg)
    title = f"frame {f.index}: truth ({f.x:.2f}, {f.y:.2f}, {f.heading_deg:.0f}°), preset {cfg.preset}"
    paths = {"fitness_surface": str(figs.fitness_surface(out / "fig9_fitness_surface.png", surface, grid.extent,
                                                         truth=(f.x, f.y), found=(res.x, res.y),
                                                         title="Fig. 9 — " + title))}
    hist = tr.optimised.history if tr.optimised is not None else []
    paths["swarm"] = str(figs.swarm_snapshots(out / "fig10_swarm.png", hist, extent=grid.extent, background=surface,
                                              truth=(f.x, f.y), title="Fig. 10 — " + title))
    return paths


def _surface(fit: Any, grid: Any, heading: float) -> np.ndarray:
    """Fitness at every cell: dense correlation when offered (best over candidate headings)."""
    if hasattr(fit, "dense") and getattr(fit, "mode", None) == "nearest":
        v = np.asarray(fit.dense(), float)
        return v.max(axis=0) if v.ndim == 3 else v
    rows, cols = grid.shape
    cr = np.stack(np.meshgrid(np.arange(cols), np.arange(rows)), axis=-1).reshape(-1, 2)
    X = grid.cell_to_world(cr)
    if getattr(fit, "dims", 2) > 2:
        X = np.column_stack([X, np.full(len(X), heading)])
    return np.asarray(fit(X), float).reshape(rows, cols)


# ====================================================================== Markdown
def markdown(s: dict[str, Any]) -> str:
    """The report of an independent-frames run."""
    st, P = s["settings"], s["paper"]
    opts = st["optimisers"]
    L = [f"# Soccer-field bench — preset `{st['preset']}`", "",
         f"`{st['command']}`", "",
         f"{st['frames']} frames, seed {st['seed']}, {st['date']}, {st['machine']}, {st['workers']} worker(s), "
         f"wall time {st['wall_s']:.0f} s. Success: {st['success']} (the paper's criterion). Each frame is located "
         "independently (single-frame global localisation). \"Solvable\" frames are those the oracle (exact "
         "visible line points, exact heading, exhaustive search) places within 30 cm, with no equally good "
         "placement farther off.", "",
         "## Table 1 — success and errors", ""]
    head = ["", "paper (56 558 frames)"]
    cols = []
    for n in opts:
        for sub in ("all", "solvable"):
            head.append(f"{n} ({'all frames' if sub == 'all' else 'solvable frames'})")
            cols.append(s["optimisers"][n][sub])
    rows = [["frames", P["frames"]] + [c["frames"] for c in cols],
            ["successes", P["successes"]] + [c["successes"] for c in cols],
            ["success rate (%)", 100 * P["rate"]] + [100 * c["rate"] for c in cols],
            ["mean position error (cm)", P["position_cm_mean"]] + [c["position_cm"]["mean"] for c in cols],
            ["max position error (cm)", P["position_cm_max"]] + [c["position_cm"]["max"] for c in cols],
            ["mean heading error (°)", P["heading_deg_mean"]] + [c["heading_deg"]["mean"] for c in cols],
            ["max heading error (°)", P["heading_deg_max"]] + [c["heading_deg"]["max"] for c in cols],
            ["median position error (cm)", "n/a"] + [c["position_cm"]["median"] for c in cols],
            ["median heading error (°)", "n/a"] + [c["heading_deg"]["median"] for c in cols]]
    L += [md_table(head, rows), "", "Errors are over the successful frames, as in the paper's Table 1.", ""]
    L += ["## Table 2 — fitness evaluations per frame", "",
          md_table(["approach", "paper", "this run: median", "mean", "max"],
                   [[f"{'exhaustive (without PSO)' if n == 'exhaustive' else n}",
                     P["evaluations_exhaustive"] if n == "exhaustive" else "2000 (max)",
                     s["optimisers"][n]["evaluations"]["median"], s["optimisers"][n]["evaluations"]["mean"],
                     s["optimisers"][n]["evaluations"]["max"]] for n in opts], digits=0), ""]
    L += ["## Time per stage (ms; median / p90)", "", _stage_table(s), "",
          "`wall` is the locate call timed from outside; `total` is the matcher's own sum. Render and oracle: "
          f"{fmt(s['oracle']['render_ms']['render']['median'], 1)} / "
          f"{fmt(s['oracle']['render_ms']['oracle']['median'], 1)} ms median per frame.", ""]
    o = s["oracle"]
    L += ["## Solvable frames (oracle)", "",
          f"{o['solvable']} of {o['frames']} frames ({100 * o['solvable_rate']:.1f} %) are solvable; the rest "
          "cannot be located from one image by any method (one straight line or none in view, a view out over the "
          "border, the symmetric twin fits as well).", ""]
    L += [md_table(["optimiser", "claimed confidence on unsolvable frames", "'not confident' precision",
                    "'not confident' recall", "truth inside the 1-σ ellipse (successful frames; 68 % if calibrated)"],
                   [_conf_row(n, s["optimisers"][n]["confidence"]) for n in opts]), ""]
    if "comparison" in s:
        c = s["comparison"]
        L += ["## PSO vs exhaustive (same frames)", "",
              md_table(["measure", "value"],
                       [["PSO success / exhaustive success (solvable)", c["success_ratio_solvable"]],
                        ["PSO success / exhaustive success (all)", c["success_ratio_all"]],
                        ["PSO optimise-step median / exhaustive", c["optimise_median_ratio"]]], digits=3), ""]
    L += ["## Targets (issue 3, default preset)", "",
          md_table(["target", "measured", "goal", "met"],
                   [[t["target"], t["measured"], t["goal"], t["met"]] for t in s["targets"]], digits=3), ""]
    L += ["## Failure classes", "", _failure_table(s), "",
          "A failed frame may be in several classes; see `frames.csv` for every frame.", ""]
    L += ["## Figures", ""] + [f"- `{Path(p).name}`" for p in s.get("figures", {}).values()]
    return "\n".join(L)


def _stage_table(s: dict[str, Any]) -> str:
    opts = s["settings"]["optimisers"]
    rows = []
    for st in STAGES + ("wall",):
        row = [st]
        for n in opts:
            d = s["optimisers"][n]["stages_ms"].get(st)
            row.append("n/a" if d is None else f"{fmt(d['median'])} / {fmt(d['p90'])}")
        rows.append(row)
    return md_table(["stage"] + list(opts), rows)


def _conf_row(name: str, c: dict[str, Any]) -> list[Any]:
    if not c.get("available"):
        return [name, "n/a (no `confident` flag in results)", "n/a", "n/a", "n/a"]
    pr = c["flag_vs_failure"]
    el = c.get("ellipse_1sigma", {})
    inside = "n/a" if not el.get("frames") else f"{fmt(100 * el['inside'], 1)} % of {el['frames']}"
    wrong = c.get("claimed_wrong_on_unsolvable")
    claims = (f"{c['claimed_on_unsolvable']} of {c['unsolvable']} ({fmt(100 * c['claimed_on_unsolvable_rate'], 1)} %"
              + ("" if wrong is None else f"; {wrong} of them wrong") + ")")
    return [name, claims, pr["precision"], pr["recall"], inside]


def _failure_table(s: dict[str, Any]) -> str:
    keys = ["failed", "raised", "wrong_side", "heading_wrong", "position_only", "prior_off_45", "blur_2px",
            "robot_3m", "outside_lines", "few_oracle_points"]
    rows = []
    for n in s["settings"]["optimisers"]:
        for sub in ("solvable", "unsolvable"):
            d = s["optimisers"][n]["failures"][sub]
            rows.append([f"{n}, {sub}"] + [d.get(k, 0) for k in keys])
    return md_table(["frames"] + keys, rows)


# ====================================================================== sequence mode
def run_track(cfg: BenchConfig) -> dict[str, Any]:
    """Track the match as one sequence (frames rendered by the workers, tracked here in order)."""
    from mapmatch.locator import Locator
    from mapmatch.tracking import Tracker

    from .plugin import default_camera

    t0 = time.perf_counter()
    match = make_match(cfg)
    loc = Locator("soccer_field", camera=default_camera(), optimiser=cfg.optimisers[0], preset=cfg.preset,
                  field=cfg.field)
    tracker = Tracker(loc, rng=cfg.seed)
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
    summary["figures"] = {"sequence": str(figs.sequence_errors(Path(cfg.out) / "fig_track_errors.png", pe,
                                                               fps=cfg.scenario().fps,
                                                               events=summary["kidnaps"]["frames"],
                                                               flagged=flagged))}
    return _write(cfg, summary, records)


def imu_readings(match: Sequence[Any], cfg: BenchConfig) -> list[np.ndarray | None]:
    """Per frame, the attitude reading the tracker is given: ``(tilt_deg, roll_deg)``, off
    the frame's true attitude by one constant bias and white noise, each of 1-σ
    ``imu_deg / √2`` (an IMU's drift and the head's calibration, and its noise); all None
    without ``imu_deg``. Seeded by the run's seed alone."""
    if cfg.imu_deg is None:
        return [None] * len(match)
    gen = np.random.default_rng([cfg.seed, 0x1A0])
    sd = cfg.imu_deg / math.sqrt(2.0)
    bias = gen.normal(0.0, sd, 2)
    noise = gen.normal(0.0, sd, (len(match), 2))
    return [np.array([f.tilt_deg, f.roll_deg]) + bias + n for f, n in zip(match, noise)]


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


def _yardstick_line(y: dict[str, Any]) -> str:
    if not y.get("n"):
        return ""
    return (f" The machine's yardstick (a fixed workload, `mapmatch.bench.yardstick`) took "
            f"{fmt(y['median_ms'], 3)} ms (median of {y['n']} samples, {fmt(y['min_ms'], 3)}–{fmt(y['max_ms'], 3)}): "
            f"the step median is {fmt(y['step_median_per_yardstick'], 2)} yardsticks.")


def track_markdown(s: dict[str, Any]) -> str:
    """The report of a sequence-mode run."""
    st = s["settings"]
    a, so, k, fl = s["all"], s["solvable"], s["kidnaps"], s["not_confident_flag"]
    tr = s["trackable"]
    L = [f"# Soccer-field bench — sequence mode, preset `{st['preset']}`", "", f"`{st['command']}`", "",
         f"{st['frames']} frames, seed {st['seed']}, {st['date']}, {st['machine']}, wall time {st['wall_s']:.0f} s; "
         f"one tracker over the whole match, noisy odometry, {len(k['frames'])} kidnap(s)"
         + {"view": ", starting and put where the view locates the robot",
            "anywhere": ", starting and put anywhere"}.get(st.get("placement", ""), "")
         + (f", an attitude reading {st['imu_deg']:g}° off (1-σ)." if st.get("imu_deg") else ", no attitude reading."),
         "",
         md_table(["measure", "all frames", "trackable frames", "solvable frames"],
                  [["frames", a["frames"], tr["frames"], so["frames"]],
                   ["success rate (%)", 100 * a["rate"], 100 * tr["rate"], 100 * so["rate"]],
                   ["mean position error (cm)", a["position_cm"]["mean"], tr["position_cm"]["mean"],
                    so["position_cm"]["mean"]],
                   ["mean heading error (°)", a["heading_deg"]["mean"], tr["heading_deg"]["mean"],
                    so["heading_deg"]["mean"]]]), "",
         "Trackable frames: from the first solvable frame since the start or the last kidnap on "
         "(lineless frames inside a track count; the frames a kidnap leaves before its first "
         "solvable view do not: nothing can tell where the robot was put).", "",
         f"Kidnaps at frames {k['frames']}: frames to recover {k['recovery_frames']} "
         f"(None: not recovered before the next event); counted from the first solvable frame after "
         f"the kidnap: {k.get('recovery_from_solvable')}.", "",
         f"Tracking step: median {fmt(s['step_ms']['median'])} ms, p90 {fmt(s['step_ms']['p90'])} ms; "
         f"{s['global_searches']} global searches." + _yardstick_line(s.get("yardstick", {})), "",
         ("'not confident' flag vs failures: " + (f"precision {fmt(fl['precision'], 3)}, recall {fmt(fl['recall'], 3)} "
                                                  f"({fl['flagged']} flagged, {fl['failed']} failed)"
                                                  if fl.get("available") else "n/a (no flag in results)")), "",
         _ellipse_line(s.get("ellipse_1sigma", {})), "",
         "## Targets (issue 5)", "",
         md_table(["target", "measured", "goal", "met"],
                  [[t["target"], t["measured"], t["goal"], t["met"]] for t in s["targets"]], digits=3)]
    return "\n".join(L)
