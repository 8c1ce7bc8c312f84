"""The bench's report: ``report.md``, ``report.json``, ``frames.csv`` (one row per frame)
and the figures (Fig. 9–12 of an independent-frames run)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mapmatch.bench import figures as figs
from mapmatch.bench.report import fmt, md_table, write_report
from mapmatch.errors import MapmatchError

from ..sim.match import MatchFrame
from .config import BenchConfig
from .frames import FrameWorker

__all__ = ["STAGES", "markdown", "track_markdown", "draw_figures"]

STAGES = ("extract", "ipm", "heading", "optimise", "refine", "total")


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
            "wall_ms", "error", "est_tilt_deg", "est_roll_deg", "looks_spread_m"]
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


def markdown(s: dict[str, Any]) -> str:
    """The report of an independent-frames run."""
    st, P = s["settings"], s["paper"]
    opts = st["optimisers"]
    L = [f"# Soccer-field bench — preset `{st['preset']}`"
         + (f", camera `{st.get('camera_profile')}`" if st.get("camera_profile", "default") != "default" else "")
         + (", realism" if st.get("realism") else "") + ("" if st.get("compass", True) else ", no compass"), "",
         f"`{st['command']}`", "",
         f"{st['frames']} frames, seed {st['seed']}, {st['date']}, {st['machine']}, {st['workers']} worker(s), "
         f"wall time {st['wall_s']:.0f} s. Success: {st['success']} (the paper's criterion). Each frame is located "
         "independently (single-frame global localisation). \"Solvable\" frames are those the oracle (exact "
         "visible line points, exact heading, exhaustive search) places within 30 cm, with no equally good "
         "placement farther off."
         + (f" Each frame's locate is given an attitude reading (an IMU's with the head's joints) "
            f"{st['imu_deg']:g}° off the true tilt and roll (1-σ: half a constant bias, half noise)."
            if st.get("imu_deg") else ""), "",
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
                    "'not confident' recall", "truth inside the 1-σ ellipse (confident successful frames; 68 % if calibrated)"],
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
    if s.get("targets_real_robots"):
        L += ["## Targets (issue 25: real robots)", "",
              md_table(["target", "measured", "goal", "met"],
                       [[t["target"], t["measured"], t["goal"], t["met"]] for t in s["targets_real_robots"]],
                       digits=3), ""]
    L += ["## Failure classes", "", _failure_table(s), "",
          "A failed frame may be in several classes; see `frames.csv` for every frame.", ""]
    L += ["## Figures", ""] + ([f"- `{Path(p).name}`" for p in s["figures"].values()] if s.get("figures")
                               else ["None: they need matplotlib (`pip install 'mapmatch[bench]'`)."])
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


def _ellipse_line(el: dict[str, float]) -> str:
    if not el.get("frames"):
        return "1-σ ellipse: n/a (no covariance in results)"
    return (f"Truth inside the reported 1-σ position ellipse: {100 * el['inside']:.1f} % of {el['frames']} "
            f"confident successful frames (68 % if calibrated; a tracked frame's covariance is the "
            f"track's posterior, or its fix's, × `Tracker.covariance_scale`).")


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


def _yardstick_line(y: dict[str, Any]) -> str:
    if not y.get("n"):
        return ""
    return (f" The machine's yardstick (a fixed workload, `mapmatch.bench.yardstick`) took "
            f"{fmt(y['median_ms'], 3)} ms (median of {y['n']} samples, {fmt(y['min_ms'], 3)}–{fmt(y['max_ms'], 3)}): "
            f"the step median is {fmt(y['step_median_per_yardstick'], 2)} yardsticks.")


def draw_figures(records: list[dict[str, Any]], cfg: BenchConfig, match: list[MatchFrame],
                 summary: dict[str, Any]) -> dict[str, str]:
    """Fig. 9–12 (fitness surface and swarm of one traced frame; errors per round, histograms);
    none without matplotlib (the ``bench`` extra)."""
    if not figs.available():
        return {}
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
