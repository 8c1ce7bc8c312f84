"""The lattices a search steps through (headings, scales) and the box it may search."""

from __future__ import annotations

import math

import numpy as np

from ..errors import MapmatchError

__all__ = ["heading_lattice", "scale_lattice", "clip_box"]


def heading_lattice(centre_deg: float, half_range_deg: float, step_deg: float) -> np.ndarray:
    """Headings ``centre ± k·step`` within ``half_range_deg``, degrees; the whole circle in
    equal steps (starting at ``centre``) once ``half_range_deg ≥ 180``.

    Examples
    --------
    >>> heading_lattice(10.0, 4.0, 2.0).tolist()
    [6.0, 8.0, 10.0, 12.0, 14.0]
    >>> len(heading_lattice(0.0, 180.0, 3.0))
    120
    """
    if half_range_deg >= 180.0:
        n = max(1, int(round(360.0 / step_deg)))
        return centre_deg + np.arange(n) * (360.0 / n)
    n = int(math.floor(half_range_deg / step_deg + 1e-9))
    return centre_deg + step_deg * np.arange(-n, n + 1)


def scale_lattice(half_range: float, step: float) -> np.ndarray:
    """Scales ``1 ± k·step`` within ``half_range`` (``[1.0]`` for a range of 0).

    Examples
    --------
    >>> scale_lattice(0.1, 0.05).tolist()
    [0.9, 0.95, 1.0, 1.05, 1.1]
    """
    if half_range <= 0:
        return np.array([1.0])
    n = int(math.floor(half_range / step + 1e-9))
    return 1.0 + step * np.arange(-n, n + 1)


def clip_box(box: np.ndarray, bounds: np.ndarray, *, error: type[MapmatchError] = MapmatchError) -> np.ndarray:
    """``box`` = ``[[xmin, xmax], [ymin, ymax]]`` cut to ``bounds`` (same layout), metres.

    Raises
    ------
    MapmatchError (or ``error``)
        When ``box`` is not finite or does not overlap ``bounds``.
    """
    b = np.asarray(box, float).reshape(2, 2)
    lo, hi = np.maximum(b[:, 0], bounds[:, 0]), np.minimum(b[:, 1], bounds[:, 1])
    if not (np.isfinite(b).all() and (lo <= hi).all()):
        raise error(f"search box {b.tolist()} does not overlap the search bounds {np.asarray(bounds).tolist()}")
    return np.column_stack([lo, hi])
