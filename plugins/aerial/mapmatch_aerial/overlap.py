"""How much of the camera's view the map covers at a pose (``LocateResult.extra["overlap"]``).

A real map of a survey rarely covers a whole photo: trees, water and the land beyond the
survey are missing, and a high camera may see far past the map's edge. The answer says on
how much it rests: the share of the ground the camera sees (its top view, within range)
that falls on the map's data at the answer.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .topview import TopViewRaster

__all__ = ["overlap_share", "similarity_to_map"]


def similarity_to_map(x: float, y: float, heading_deg: float,
                      scale: float = 1.0) -> Callable[[np.ndarray], np.ndarray]:
    """Ground offsets (camera ground frame, metres) → map points for a pose ``(x, y, heading)``
    whose view is ``scale`` times the nominal one (an altitude error)."""
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    M = scale * np.array([[c, -s], [s, c]])

    def to_map(g: np.ndarray) -> np.ndarray:
        return np.asarray(g, float) @ M.T + [x, y]

    return to_map


def overlap_share(top: TopViewRaster, on_map: Callable[[np.ndarray], np.ndarray],
                  to_map: Callable[[np.ndarray], np.ndarray], *, samples: int = 4096) -> float:
    """The share of the top view's valid cells that land on map data, in [0, 1].

    Parameters
    ----------
    top : TopViewRaster
        The camera's view on the ground.
    on_map : callable
        ``on_map(xy) -> bool array``: whether map points (n, 2) fall on map data.
    to_map : callable
        ``to_map(g) -> xy``: ground offsets (n, 2) → map points (n, 2), metres.
    samples : int, keyword-only
        About this many cells are tested (an even subsample).
    """
    rows, cols = np.nonzero(top.valid)
    if len(rows) == 0:
        return 0.0
    k = np.linspace(0, len(rows) - 1, min(samples, len(rows))).astype(np.int64)
    g = top.cell_to_ground(np.column_stack([cols[k], rows[k]]).astype(float))
    xy = to_map(g)
    ok = np.isfinite(xy).all(axis=1)
    hit = np.zeros(len(xy), bool)
    hit[ok] = on_map(xy[ok])
    return float(hit.mean())
