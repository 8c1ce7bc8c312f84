"""Compiled loop of the line test: white runs between green, per row or column."""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["line_runs"]

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def line_runs(white, green, limit, axis):
    """Each white cell's run along ``axis``: no longer than its row's limit, ended by green?

    Parameters
    ----------
    white, green : ndarray of bool, shape (rows, cols)
        The masks (e.g. a feature extractor's pooled blocks).
    limit : ndarray of int, shape (rows,)
        Longest allowed run, in cells, for the cells of each row.
    axis : int
        0: runs down the columns; 1: along the rows.

    Returns
    -------
    short, ends : ndarray of bool, shape (rows, cols)
        For white cells: the run is at most ``limit[row]`` long; both cells that end it
        are green (the border counts as green). False for the other cells.
    """
    rows, cols = white.shape
    short = np.zeros((rows, cols), np.bool_)
    ends = np.zeros((rows, cols), np.bool_)
    lines, n = (cols, rows) if axis == 0 else (rows, cols)
    for a in range(lines):
        k = 0
        while k < n:
            r, c = (k, a) if axis == 0 else (a, k)
            if not white[r, c]:
                k += 1
                continue
            s = k
            while k < n and (white[k, a] if axis == 0 else white[a, k]):
                k += 1
            e = k - 1  # the run is cells s..e of this line
            before = s == 0 or (green[s - 1, a] if axis == 0 else green[a, s - 1])
            after = e == n - 1 or (green[e + 1, a] if axis == 0 else green[a, e + 1])
            length = e - s + 1
            for q in range(s, e + 1):
                r, c = (q, a) if axis == 0 else (a, q)
                short[r, c] = length <= limit[r]
                ends[r, c] = before and after
    return short, ends
