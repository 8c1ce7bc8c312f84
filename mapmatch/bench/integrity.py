"""The integrity report shared by the plugins' ``mapmatch bench --integrity``: how often an
answer is confident and wrong, per failure mode, and whether confidence, covariance and
protection radius mean what they say.

A row is one answer: its ``group`` (the failure mode), whether it was ``found``,
``confident`` and ``right``, whether the frame has a right answer at all (``truth``), its
errors, its 2 × 2 position covariance and its protection radius.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .report import md_table

__all__ = ["summarise_integrity", "integrity_markdown", "reliability", "row_of", "TARGETS"]

# the targets every plugin's integrity bench is held to
TARGETS = {"confident_wrong_pooled": 0.01, "confident_wrong_group": 0.02, "right_confident_ordinary": 0.95,
           "ellipse_low": 0.63, "ellipse_high": 0.73, "protection": 0.99}


def row_of(group: str, truth: tuple[float, float, float] | None, result: Any, *, success_m: float,
           success_deg: float, error: str = "") -> dict[str, Any]:
    """The integrity row of one answer.

    Parameters
    ----------
    group : str
        The failure mode.
    truth : (x, y, heading_deg) or None
        The true pose; None when no pose is right (the view is not of this map).
    result : LocateResult or None
        The answer (None: the call raised).
    success_m, success_deg : float
        An answer is right within these of the truth (metres, degrees).
    error : str
        The exception's name when the call raised.
    """
    found = result is not None and bool(getattr(result, "found", True))
    confident = bool(found and result.confident)
    row: dict[str, Any] = {"group": group, "found": found, "confident": confident, "truth": truth is not None,
                           "confidence": None if result is None else result.confidence, "error": error,
                           "right": False, "pos_err_m": math.nan}
    if result is None:
        return row
    cov = getattr(result, "covariance", None)
    row["cov_xy"] = None if cov is None else np.asarray(cov, float)[:2, :2].tolist()
    row["protection_m"] = getattr(result, "protection_radius_m", None)
    row["mode"] = getattr(result, "mode", None)  # a tracker's: track, global or predict
    ev = getattr(result, "evidence", None)
    if ev is not None:
        row.update({f"ev_{k}": v for k, v in ev.to_dict().items()})
    if truth is None:
        row["pos_err_m"] = math.inf  # no place is right
        return row
    x, y, h = truth
    d = (result.heading_deg - h + 180.0) % 360.0 - 180.0
    row.update(dx=result.x - x, dy=result.y - y, pos_err_m=math.hypot(result.x - x, result.y - y),
               head_err_deg=abs(d))
    row["right"] = bool(found and row["pos_err_m"] <= success_m and row["head_err_deg"] <= success_deg)
    return row


def reliability(confidence: np.ndarray, right: np.ndarray, *, bins: int = 10) -> list[dict[str, float]]:
    """The reliability diagram: per confidence bin, the answers' mean confidence and the share right."""
    c, r = np.asarray(confidence, float), np.asarray(right, bool)
    edges = np.linspace(0.0, 1.0, bins + 1)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        k = (c >= lo) & ((c < hi) | (hi == 1.0))
        if k.any():
            out.append({"low": float(lo), "high": float(hi), "answers": int(k.sum()), "mean_confidence": float(c[k].mean()),
                        "right": float(r[k].mean())})
    return out


def _group(rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    found = [r for r in rows if r["found"]]
    conf = [r for r in rows if r["confident"]]
    right = [r for r in rows if r["right"]]
    cw = [r for r in conf if not r["right"]]
    out = {"frames": n, "answers": len(found), "not_found": n - len(found), "errors": sum(bool(r.get("error")) for r in rows),
           "right": len(right), "wrong": sum(1 for r in found if not r["right"]), "confident": len(conf),
           "confident_wrong": len(cw), "confident_wrong_share": len(cw) / len(conf) if conf else 0.0,
           "right_confident_share": sum(r["confident"] for r in right) / len(right) if right else math.nan}
    inside, prot = [], []
    for r in conf:
        cov = r.get("cov_xy")
        if r["right"] and cov is not None and math.isfinite(r.get("pos_err_m", math.nan)):
            d = np.array([r["dx"], r["dy"]])
            try:
                inside.append(float(d @ np.linalg.solve(np.asarray(cov, float), d)) <= 2.30)
            except np.linalg.LinAlgError:
                inside.append(False)
        if r.get("protection_m") is not None:
            # a confident answer for a view of no place on the map is off by more than any radius
            err = r.get("pos_err_m", math.nan) if r.get("truth", True) else math.inf
            prot.append(math.isfinite(err) and err <= r["protection_m"])
    out["ellipse_inside"] = float(np.mean(inside)) if inside else math.nan
    out["ellipse_answers"] = len(inside)
    out["protection_holds"] = float(np.mean(prot)) if prot else math.nan
    return out


def summarise_integrity(rows: Iterable[Mapping[str, Any]], *, ordinary: Sequence[str] = ("ordinary",),
                        modes: Sequence[str] | None = None) -> dict[str, Any]:
    """Per group and pooled: answers, not found, right, wrong, confident, confident and
    wrong, the share of right answers that are confident, the 1-σ ellipse's and the
    protection radius's hit rates, the reliability diagram, and the targets met.

    Parameters
    ----------
    rows : iterable of mapping
        :func:`row_of` rows.
    ordinary : sequence of str, keyword-only
        The groups of frames as the camera was told (the rest are failure modes).
    modes : sequence of str or None, keyword-only
        One group per mode of use (single frame, tracked with and without odometry) on
        which the covariance's targets (1-σ ellipse, protection radius) are judged;
        default ``ordinary``. The failure groups' hit rates are reported beside them: a
        camera that is not what it was told biases the answer beyond any covariance
        fitted to the camera as told.
    """
    rows = list(rows)
    groups = list(dict.fromkeys(r["group"] for r in rows))
    per = {g: _group([r for r in rows if r["group"] == g]) for g in groups}
    failure = [r for r in rows if r["group"] not in ordinary]
    pooled = _group(failure) if failure else _group(rows)
    conf = np.array([r.get("confidence") or 0.0 for r in rows], float)
    rel = reliability(conf, np.array([r["right"] for r in rows], bool))
    worst = max((p["confident_wrong_share"] for g, p in per.items() if g not in ordinary), default=0.0)
    ordinary_right = [p["right_confident_share"] for g, p in per.items() if g in ordinary and p["right"]]
    targets = [
        {"target": "confident and wrong, failure groups pooled", "measured": pooled["confident_wrong_share"],
         "goal": f"≤ {TARGETS['confident_wrong_pooled']:.0%}",
         "met": pooled["confident_wrong_share"] <= TARGETS["confident_wrong_pooled"]},
        {"target": "confident and wrong, worst failure group", "measured": worst,
         "goal": f"≤ {TARGETS['confident_wrong_group']:.0%}", "met": worst <= TARGETS["confident_wrong_group"]},
        {"target": "right answers confident, ordinary groups", "measured": min(ordinary_right, default=math.nan),
         "goal": f"≥ {TARGETS['right_confident_ordinary']:.0%}",
         "met": bool(ordinary_right) and min(ordinary_right) >= TARGETS["right_confident_ordinary"]},
    ]
    judged = [per[g] for g in (ordinary if modes is None else modes) if g in per]
    ell = [p["ellipse_inside"] for p in judged if math.isfinite(p["ellipse_inside"]) and p["ellipse_answers"] >= 20]
    if ell:
        targets.append({"target": "1-σ ellipse holds the truth, per mode (≥ 20 confident right answers)",
                        "measured": f"{min(ell):.1%}–{max(ell):.1%}", "goal": "68 ± 5 %",
                        "met": TARGETS["ellipse_low"] <= min(ell) and max(ell) <= TARGETS["ellipse_high"]})
    prot = [p["protection_holds"] for p in judged if math.isfinite(p["protection_holds"])]
    if prot:
        targets.append({"target": "protection radius holds, per mode (confident answers)", "measured": min(prot),
                        "goal": f"≥ {TARGETS['protection']:.0%}", "met": min(prot) >= TARGETS["protection"]})
    return {"groups": per, "pooled_failure": pooled, "reliability": rel, "targets": targets,
            "modes": [g for g in (ordinary if modes is None else modes) if g in per]}


def integrity_markdown(summary: Mapping[str, Any], *, title: str, command: str, success: str = "30 cm and 15°") -> str:
    """The report: one row per group, the pooled failure modes, the targets, the reliability diagram."""
    rows = []
    for g, p in list(summary["groups"].items()) + [("failure modes pooled", summary["pooled_failure"])]:
        rows.append([g, p["frames"], p["answers"], p["not_found"], p["right"], p["wrong"], p["confident"],
                     p["confident_wrong"], f"{p['confident_wrong_share']:.1%}",
                     "n/a" if not math.isfinite(p["right_confident_share"]) else f"{p['right_confident_share']:.1%}",
                     "n/a" if not math.isfinite(p["ellipse_inside"]) else f"{p['ellipse_inside']:.1%}",
                     "n/a" if not math.isfinite(p["protection_holds"]) else f"{p['protection_holds']:.1%}"])
    L = [f"# {title}", "", f"`{command}`", "",
         f"An answer is right within {success} of the truth; a frame without a right answer (it "
         "shows no field, or a place that is not on the map) is wrong whenever it is found.", "",
         md_table(["group", "frames", "answers", "not found", "right", "wrong", "confident", "confident & wrong",
                   "of confident", "right ones confident", "1-σ ellipse", "protection radius"], rows), "",
         "## Targets", "",
         "The covariance's targets are judged per mode, on "
         + ", ".join(f"`{g}`" for g in summary.get("modes", ())) + "; the failure groups' hit rates are in the "
         "table above.", "",
         md_table(["target", "measured", "goal", "met"],
                  [[t["target"], t["measured"] if isinstance(t["measured"], str) else f"{t['measured']:.1%}",
                    t["goal"], t["met"]] for t in summary["targets"]]), "",
         "## Reliability (all answers)", "",
         md_table(["confidence", "answers", "mean confidence", "right"],
                  [[f"{b['low']:.1f}–{b['high']:.1f}", b["answers"], b["mean_confidence"], b["right"]]
                   for b in summary["reliability"]], digits=2), ""]
    return "\n".join(L)
