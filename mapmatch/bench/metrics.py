"""Success criterion, pose errors and their summaries (the paper's Table 1 and beyond).

All functions take arrays and ignore nothing silently: a frame the locator could not
answer carries NaN errors and counts as a failure.
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np

__all__ = [
    "SUCCESS_M", "SUCCESS_DEG", "angle_error_deg", "position_error_m", "success", "percentile",
    "error_summary", "stage_summary", "rounds", "precision_recall", "recovery_frames", "trackable_frames",
]

SUCCESS_M = 0.30
"""A frame fails when its position error exceeds this (the paper: 30 cm)."""
SUCCESS_DEG = 15.0
"""... or when its heading error exceeds this (the paper: 15°)."""


def angle_error_deg(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """Absolute smallest difference of two angles.

    Parameters
    ----------
    a, b : array_like of float
        Angles in degrees (any range; broadcast together).

    Returns
    -------
    ndarray of float
        ``|a − b|`` wrapped to [0, 180] degrees (NaN where either is NaN).
    """
    d = np.mod(np.asarray(a, float) - np.asarray(b, float) + 180.0, 360.0) - 180.0
    return np.abs(d)


def position_error_m(x: np.ndarray, y: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> np.ndarray:
    """Euclidean distance between estimated ``(x, y)`` and true ``(tx, ty)``, metres, shape (n,)."""
    return np.hypot(np.asarray(x, float) - tx, np.asarray(y, float) - ty)


def success(pos_err_m: np.ndarray, head_err_deg: np.ndarray, *, max_m: float = SUCCESS_M,
            max_deg: float = SUCCESS_DEG) -> np.ndarray:
    """The paper's criterion: a frame succeeds when neither error exceeds its limit.

    Parameters
    ----------
    pos_err_m : array_like, shape (n,)
        Position errors, metres (NaN: no answer).
    head_err_deg : array_like, shape (n,)
        Heading errors, degrees, in [0, 180] (NaN: no answer).
    max_m, max_deg : float, keyword-only
        Limits; an error equal to a limit still succeeds.

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    p, h = np.asarray(pos_err_m, float), np.asarray(head_err_deg, float)
    with np.errstate(invalid="ignore"):
        return (p <= max_m) & (h <= max_deg)  # NaN compares False: a failure


def percentile(values: Iterable[float], q: float) -> float:
    """The ``q``-th percentile (0..100) of the finite values; NaN when there are none."""
    v = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, float)
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if len(v) else float("nan")


def _stats(v: np.ndarray) -> dict[str, float]:
    v = v[np.isfinite(v)]
    if not len(v):
        return {k: float("nan") for k in ("mean", "median", "p90", "max")}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "p90": float(np.percentile(v, 90)),
            "max": float(v.max())}


def error_summary(pos_err_m: np.ndarray, head_err_deg: np.ndarray, *, mask: np.ndarray | None = None,
                  max_m: float = SUCCESS_M, max_deg: float = SUCCESS_DEG) -> dict[str, object]:
    """Table 1 of the paper for a set of frames.

    Parameters
    ----------
    pos_err_m, head_err_deg : array_like, shape (n,)
        Per-frame errors (metres, degrees; NaN: no answer).
    mask : array_like of bool, shape (n,), optional, keyword-only
        Frames to include (e.g. the oracle-solvable ones); all when omitted.
    max_m, max_deg : float, keyword-only
        Success limits.

    Returns
    -------
    dict
        ``frames``, ``successes``, ``rate`` (0..1), and ``position_cm`` / ``heading_deg``
        dicts of ``mean, median, p90, max`` over the *successful* frames (as the paper's
        Table 1, whose maxima are below the limits), plus ``position_cm_all`` /
        ``heading_deg_all`` over every answered frame.
    """
    p, h = np.asarray(pos_err_m, float), np.asarray(head_err_deg, float)
    if mask is not None:
        m = np.asarray(mask, bool)
        p, h = p[m], h[m]
    ok = success(p, h, max_m=max_m, max_deg=max_deg)
    n = int(len(p))
    return {
        "frames": n,
        "successes": int(ok.sum()),
        "rate": float(ok.mean()) if n else float("nan"),
        "position_cm": _stats(100.0 * p[ok]),
        "heading_deg": _stats(h[ok]),
        "position_cm_all": _stats(100.0 * p),
        "heading_deg_all": _stats(h),
    }


def stage_summary(timings: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """Median and 90th percentile of each timed stage.

    Parameters
    ----------
    timings : sequence of mapping of str to float
        Per-frame milliseconds by stage (e.g. ``LocateResult.timings_ms``); a stage missing
        from a frame is skipped for that frame.

    Returns
    -------
    dict of str to dict
        ``{stage: {"median": ms, "p90": ms, "n": frames}}`` in first-seen stage order.
    """
    stages: dict[str, list[float]] = {}
    for t in timings:
        for k, v in t.items():
            stages.setdefault(k, []).append(float(v))
    return {k: {"median": percentile(v, 50), "p90": percentile(v, 90), "n": len(v)} for k, v in stages.items()}


def rounds(values: np.ndarray, n_rounds: int = 20, *, mask: np.ndarray | None = None) -> np.ndarray:
    """Mean of consecutive, near-equal blocks of frames (the paper's 20 "rounds").

    Parameters
    ----------
    values : array_like, shape (n,)
        Per-frame values in frame order.
    n_rounds : int
        Number of blocks (fewer when there are fewer frames).
    mask : array_like of bool, shape (n,), optional, keyword-only
        Frames that count (e.g. the successful ones); others are left out of the means.

    Returns
    -------
    ndarray, shape (min(n_rounds, n),)
        Block means (NaN for a block without counted frames).
    """
    v = np.asarray(values, float)
    m = np.isfinite(v) if mask is None else (np.asarray(mask, bool) & np.isfinite(v))
    k = max(1, min(int(n_rounds), len(v)))
    out = np.full(k, np.nan)
    for i, idx in enumerate(np.array_split(np.arange(len(v)), k)):
        sel = idx[m[idx]]
        if len(sel):
            out[i] = v[sel].mean()
    return out


def precision_recall(flagged: np.ndarray, failed: np.ndarray) -> dict[str, float]:
    """Precision and recall of a warning flag against actual failures.

    Parameters
    ----------
    flagged : array_like of bool, shape (n,)
        Frames the locator marked "not confident".
    failed : array_like of bool, shape (n,)
        Frames that actually failed the success criterion.

    Returns
    -------
    dict
        ``precision`` (share of flagged frames that failed), ``recall`` (share of failures
        that were flagged), and the counts ``flagged``, ``failed``, ``both``; NaN where a
        ratio has no denominator.
    """
    f, y = np.asarray(flagged, bool), np.asarray(failed, bool)
    both = int((f & y).sum())
    nf, ny = int(f.sum()), int(y.sum())
    return {"precision": both / nf if nf else float("nan"), "recall": both / ny if ny else float("nan"),
            "flagged": nf, "failed": ny, "both": both}


def recovery_frames(ok: np.ndarray, events: Sequence[int], *, horizon: int | None = None,
                    ready: np.ndarray | None = None) -> list[int | None]:
    """Frames until the first success at or after each event (0: the event frame itself succeeded).

    Parameters
    ----------
    ok : array_like of bool, shape (n,)
        Per-frame success.
    events : sequence of int
        Frame indices of the events (kidnaps).
    horizon : int, optional, keyword-only
        Look no further than this many frames (default: to the next event or the end).
    ready : array_like of bool, shape (n,), optional, keyword-only
        Frames on which a success is possible at all (e.g. the oracle's solvable ones):
        the count starts at the first ready frame at or after the event (a kidnap into a
        view nothing can locate is not held against the locator while it lasts). None
        when no ready frame comes before the next event.

    Returns
    -------
    list of int or None
        One entry per event; None when no success follows before the horizon.
    """
    ok = np.asarray(ok, bool)
    go = np.ones(len(ok), bool) if ready is None else np.asarray(ready, bool)
    ev = sorted(int(e) for e in events)
    out: list[int | None] = []
    for i, e in enumerate(ev):
        stop = ev[i + 1] if i + 1 < len(ev) else len(ok)
        first = np.flatnonzero(go[e:stop])
        if len(first) == 0:
            out.append(None)
            continue
        start = e + int(first[0])
        if horizon is not None:
            stop = min(stop, start + horizon + 1)
        hits = np.flatnonzero(ok[start:stop])
        out.append(int(hits[0]) if len(hits) else None)
    return out


def trackable_frames(ready: np.ndarray, events: Sequence[int]) -> np.ndarray:
    """Frames of a sequence on which a tracker can know its pose at all.

    A frame is trackable from the first ``ready`` frame (e.g. one the oracle calls
    solvable) of the sequence on, except that an event that the odometry does not see (a
    kidnap) makes the frames up to the next ready one untrackable again: until the view
    shows where the robot was put, no method can tell. A lineless frame in the middle of a
    track stays trackable (odometry carries the pose through it).

    Parameters
    ----------
    ready : array_like of bool, shape (n,)
        Frames that locate the camera on their own.
    events : sequence of int
        Frame indices of the teleports.

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    go = np.asarray(ready, bool)
    out = np.zeros(len(go), bool)
    cuts = sorted({0, *(int(e) for e in events if 0 <= int(e) < len(go))}) + [len(go)]
    for a, b in zip(cuts[:-1], cuts[1:]):
        first = np.flatnonzero(go[a:b])
        if len(first):
            out[a + int(first[0]):b] = True
    return out
