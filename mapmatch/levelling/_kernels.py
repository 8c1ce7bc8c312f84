"""Compiled loops of the levelling: a Hough segment refined in the image, and the squareness
cost of candidate tilt and roll corrections (``_ckernels.c``, built at install time)."""

from __future__ import annotations

import numpy as np

from .._native import f8 as _f8
from .._native import rows as _rows
from . import _ckernels as _c

_empty = np.empty

__all__ = ["segment_fit", "squareness_costs"]


# ----------------------------------------------------------------- the levelling
def segment_fit(points, uv, seg, inlier_m, margin_m, max_points):
    """A Hough segment of the top view refined in the image (the levelling's line fit).

    The pixels whose top-view points lie within ``inlier_m`` of the segment (and within
    ``margin_m`` past its ends) are fitted with a least-squares line, trimmed once of what
    lies more than 2.5 RMS (at least 1 px) off it; at most ``max_points`` of them, evenly
    spread (as ``np.linspace``). Returns the extreme pixels' feet on the line,
    ``(u0, v0, u1, v1)``, or NaNs when fewer than 10 pixels are near.

    Parameters
    ----------
    points, uv : ndarray, shape (m, 2)
        Top-view points (metres) and their pixels.
    seg : ndarray, shape (4,)
        ``(x0, y0, x1, y1)``, metres.
    """
    out = _empty(4)
    try:
        _c.segment_fit(points, uv, seg, inlier_m, margin_m, max_points, out)
    except TypeError:
        _c.segment_fit(_f8(points), _f8(uv), _f8(seg), inlier_m, margin_m, max_points, out)
    return out


def squareness_costs(corrections, rays, tilt0, roll0, height, robust, prior_weight):
    """The levelling's cost of attitude corrections ``(Δtilt, Δroll)`` (n, 2), shape (n,).

    ``rays`` (3, 2k) are the camera-frame rays of k segments' endpoints. Under each
    correction the endpoints are put on the ground (heading 0); the cost is the
    length-weighted robust mean of sin² 2(θ − θ₀) of the segments' directions θ about
    their dominant direction θ₀ (mod 90°), plus ``prior_weight`` × the squared correction.
    Segments with an endpoint above the horizon do not count.
    """
    try:
        out = _empty(len(corrections))
        _c.squareness_costs(corrections, rays, tilt0, roll0, height, robust, prior_weight, out)
    except TypeError:
        corrections, rays = _f8(corrections), _f8(rays)
        out = _empty(_rows(corrections))
        _c.squareness_costs(corrections, rays, tilt0, roll0, height, robust, prior_weight, out)
    return out
