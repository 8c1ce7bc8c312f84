"""Independent frames: every frame of the match located from scratch, and the summary of
such a run (Tables 1–2, times, oracle, PSO against exhaustive search, targets, failures)."""

from __future__ import annotations

import functools
import time
from typing import Any

import numpy as np

from mapmatch.bench.metrics import (SUCCESS_DEG, SUCCESS_M, angle_error_deg, error_summary, precision_recall,
                                    rounds, stage_summary, success)
from mapmatch.bench.progress import progress
from mapmatch.bench.runner import run_pool

from .config import BenchConfig, _settings
from .frames import _ellipse_coverage, _errors, _worker_factory, make_match
from .report import _write, draw_figures

__all__ = ["PAPER", "TARGETS", "N_ROUNDS", "run", "summarise", "failure_classes"]

PAPER = {"frames": 56558, "successes": 52827, "rate": 52827 / 56558, "position_cm_mean": 11.23,
         "position_cm_max": 29.35, "heading_deg_mean": 6.25, "heading_deg_max": 14.78,
         "evaluations_exhaustive": 21600, "evaluations_pso_max": 2000}
TARGETS = {"success_rate": 0.98, "position_cm_mean": 3.0, "heading_deg_mean": 1.0, "pso_vs_exhaustive": 0.99,
           "evaluations_max": 2000, "optimise_ratio": 0.5, "total_ms_median": 10.0}
N_ROUNDS = 20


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
    out["targets_real_robots"] = _targets_real_robots(out, records, cfg, solv)
    return out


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


def _comparison(opt: dict[str, Any]) -> dict[str, float]:
    p, e = opt["pso"], opt["exhaustive"]

    def ratio(a: float, b: float) -> float:
        return a / b if b else float("nan")

    return {"success_ratio_solvable": ratio(p["solvable"]["rate"], e["solvable"]["rate"]),
            "success_ratio_all": ratio(p["all"]["rate"], e["all"]["rate"]),
            "optimise_median_ratio": ratio(p["stages_ms"].get("optimise", {}).get("median", float("nan")),
                                           e["stages_ms"].get("optimise", {}).get("median", float("nan")))}


def _targets(s: dict[str, Any], cfg: BenchConfig) -> list[dict[str, Any]]:
    """The bench's targets for the default preset (measured for any preset, for comparison)."""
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


def _targets_real_robots(s: dict[str, Any], records: list[dict[str, Any]], cfg: BenchConfig,
                         solv: np.ndarray) -> list[dict[str, Any]]:
    """The targets of issue 25: the default camera ≥ 99 % of solvable frames at a median of at
    most 5 ms, every other camera profile ≥ 97 %; without a compass ≥ 97 % up to the field's
    symmetry, the truth among the hypotheses in every frame counted."""
    name = "pso" if "pso" in s["optimisers"] else cfg.optimisers[0]
    o = s["optimisers"][name]
    rate = o["solvable"]["rate"]
    rows = []
    if not cfg.compass:
        listed = np.array([bool(r[name].get("truth_listed")) for r in records], bool)
        rows.append(("success over solvable frames, up to the field's symmetry", rate, ">= 0.97", rate >= 0.97))
        rows.append(("frames whose hypotheses hold the truth (solvable frames)",
                     float(listed[solv].mean()) if solv.any() else float("nan"), ">= 0.97",
                     bool(solv.any() and listed[solv].mean() >= 0.97)))
    elif cfg.profile == "default" and cfg.tilt_deg is None and not cfg.realism:
        total = o["stages_ms"].get("total", {}).get("median")
        rows.append(("success over solvable frames", rate, ">= 0.99", rate >= 0.99))
        rows.append(("end-to-end median (ms, one core)", total, "<= 5", (total or np.inf) <= 5.0))
    else:
        rows.append((f"success over solvable frames ({cfg.profile}{', realism' if cfg.realism else ''})", rate,
                     ">= 0.97", rate >= 0.97))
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
