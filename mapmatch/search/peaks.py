"""Separated peaks of a search: the best poses that are not the same place."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["separated_peaks", "grid_peaks"]


def separated_peaks(rows: np.ndarray, best: np.ndarray | None, k: int, separation_m: float, *,
                    strict: bool = False) -> list[np.ndarray]:
    """Up to ``k`` rows of ``(x, y, heading, score, ...)``, best score first, each
    ``separation_m`` away from ``best`` and from each other (greedy non-maximum suppression).

    Parameters
    ----------
    rows : ndarray, shape (n, ≥ 4)
        Candidate poses, metres and degrees, with their score in column 3.
    best : ndarray, shape (≥ 2,), or None
        A pose already taken (none of the rows returned lies near it); None: no such pose.
    k : int
        Most rows returned.
    separation_m : float
        Smallest distance between two returned rows (and from ``best``), metres.
    strict : bool, keyword-only
        Two rows exactly ``separation_m`` apart are the same place (default: distinct).

    Returns
    -------
    list of ndarray
        Rows of ``rows``, best score first (the first of equal scores).
    """
    if k <= 0 or len(rows) == 0:
        return []
    neg = -rows[:, 3]
    # the peaks live among the best samples: sort only the best 4096
    top = np.argpartition(neg, 4095)[:4096] if len(rows) > 4096 else np.arange(len(rows))
    order = top[np.argsort(neg[top], kind="stable")] if strict else top[np.argsort(neg[top])]
    cand = rows[order]

    def apart(a: np.ndarray, x: float, y: float) -> np.ndarray:
        d = np.hypot(a[:, 0] - x, a[:, 1] - y)
        return d > separation_m if strict else d >= separation_m

    # greedy in score order, vectorised: after each pick, drop what lies near it
    ok = np.ones(len(cand), bool) if best is None else apart(cand, best[0], best[1])
    picked: list[np.ndarray] = []
    while len(picked) < k and ok.any():
        r = cand[int(np.argmax(ok))]  # the best candidate still allowed
        picked.append(r)
        ok &= apart(cand, r[0], r[1])
    return picked


def grid_peaks(values: np.ndarray, n: int, *, window: int = 5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``n`` best local maxima of a 2-D score map (a dense correlation).

    Parameters
    ----------
    values : ndarray of float32, shape (rows, cols)
        Scores.
    n : int
        Most maxima returned.
    window : int, keyword-only
        A maximum is the largest value of its ``window × window`` neighbourhood.

    Returns
    -------
    rows, cols : ndarray of int, shape (m,)
        Their cells, best first (the first of equal scores in row-major order).
    scores : ndarray, shape (m,)
    """
    dil = cv2.dilate(values, np.ones((window, window), np.uint8))
    rr, cc = np.nonzero(values >= dil)
    if len(rr) == 0:
        return rr, cc, values[rr, cc]
    vals = values[rr, cc]
    top = np.argsort(-vals, kind="stable")[:n]
    return rr[top], cc[top], vals[top]
