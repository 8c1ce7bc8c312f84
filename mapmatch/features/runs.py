"""White runs between green, per row or column: the thin-band test of a line extractor
(``_ckernels.c``, built when mapmatch is installed; it runs without the GIL)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import _ckernels as _c

__all__ = ["line_runs"]

_BOOL = np.dtype(np.bool_)
_I8 = np.dtype(np.int64)


def _mask(a):
    """A mask as an aligned, C-contiguous bool array (truthiness of other dtypes)."""
    return np.require(a, _BOOL, "CA")


def _limit(a):
    """Row limits as integers: integer dtypes are read as they are (int64 when converted);
    real ones are floored (``length <= limit`` is then the same test for the integer
    lengths); NaN compares false."""
    a = np.asarray(a)
    if a.dtype.kind == "f":
        with np.errstate(invalid="ignore"):
            a = np.clip(np.floor(a), -2.0**62, 2.0**62).astype(_I8)
    return np.require(a, _I8, "CA")


def line_runs(white: ArrayLike, green: ArrayLike, limit: ArrayLike, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Each white cell's run along ``axis``: no longer than its row's limit, ended by green?

    Parameters
    ----------
    white, green : ndarray of bool, shape (rows, cols)
        The masks (e.g. a feature extractor's pooled blocks).
    limit : ndarray of int, shape (rows,)
        Longest allowed run, in cells, for the cells of each row (any integer dtype).
    axis : int
        0: runs down the columns; 1: along the rows.

    Returns
    -------
    short, ends : ndarray of bool, shape (rows, cols)
        For white cells: the run is at most ``limit[row]`` long; both cells that end it
        are green (the border counts as green). False for the other cells.
    """
    try:
        short, ends = np.zeros(white.shape, _BOOL), np.zeros(white.shape, _BOOL)
        _c.line_runs(white, green, limit, axis, short, ends)
    except (TypeError, AttributeError):
        white, green, limit = _mask(white), _mask(green), _limit(limit)
        short, ends = np.zeros(white.shape, _BOOL), np.zeros(white.shape, _BOOL)
        _c.line_runs(white, green, limit, axis, short, ends)
    return short, ends
