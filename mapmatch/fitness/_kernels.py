"""Compiled loops of equation (11) on map cells and of the negative evidence
(``_ckernels.c``, built at install time; these wrappers allocate the outputs).

Grid positions follow :class:`~mapmatch.grid.MapGrid`: the cell of world point ``(gx, gy)``
in a raster padded by ``pad`` cells is ``((gx − x0)/cell − ½ + pad, (gy − y0)/cell − ½ + pad)``
(column, row), read with the position clamped into the raster, so no pose, however wild,
reads outside it."""

from __future__ import annotations

import numpy as np

from .._native import f8 as _f8
from .._native import i8 as _i8
from .._native import real as _real
from .._native import rows as _rows
from . import _ckernels as _c

_empty = np.empty

__all__ = ["cell_scores", "missed_shares", "penalised_cells", "unseen_samples", "missed_poses", "missed_attitude_poses"]


# ----------------------------------------------------------------- the swarm's objective
def cell_scores(wflat, base, off, weights, hidx, uniform):
    """Equation (11) on map cells: ``Σ_j weights[h, j] · wflat[base + off[h, j]]`` per candidate.

    Parameters
    ----------
    wflat : ndarray of float32, shape (cells,)
        The padded ``w``, flattened.
    base : ndarray of int64, shape (n,)
        Flat cell of each candidate.
    off, weights : ndarray, shape (H, k)
        Flat offsets of each heading's search-matrix cells and their weights (``p / Σ p``;
        0 pads short rows).
    hidx : ndarray of int64, shape (n,)
        Heading row of each candidate.
    uniform : bool
        All weights of the single row equal (the paper's binary ``p``): a plain mean.

    Returns
    -------
    ndarray, shape (n,)
    """
    try:
        out = _empty(len(base))
        _c.cell_scores(wflat, base, off, weights, hidx, uniform, out)
    except TypeError:
        wflat, base, off, weights, hidx = _real(wflat), _i8(base, "base"), _i8(off, "off"), _f8(weights), _i8(
            hidx, "hidx")
        out = _empty(_rows(base))
        _c.cell_scores(wflat, base, off, weights, hidx, uniform, out)
    return out


def missed_shares(lflat, base, off, unseen, epsilon):
    """Negative evidence on map cells: ``Σ unseen · L / (Σ L + ε)`` over the footprint
    samples at flat offsets ``off`` (k,) from each candidate's cell ``base`` (n,)."""
    try:
        out = _empty(len(base))
        _c.missed_shares(lflat, base, off, unseen, epsilon, out)
    except TypeError:
        lflat, base, off, unseen = _real(lflat), _i8(base, "base"), _i8(off, "off"), _f8(unseen)
        out = _empty(_rows(base))
        _c.missed_shares(lflat, base, off, unseen, epsilon, out)
    return out


def penalised_cells(X, geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight):
    """Equation (11) minus ``weight`` × the negative evidence, for positions on map cells.

    Each candidate ``(x, y)`` (rows of ``X``) is rounded to its cell (half to even, as
    ``np.rint``) and clamped onto the grid; ``geo`` = (x0, y0, cell, rows, cols, pad) of a
    raster padded by ``pad`` ≥ every offset's reach, so every read stays inside. Then
    :func:`cell_scores` (one heading row ``off``, ``weights`` of shape (k,)) minus
    ``weight`` × :func:`missed_shares` (``lflat``, ``foff``, ``unseen``, ``epsilon``).
    """
    try:
        out = _empty(len(X))
        _c.penalised_cells(X, geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight, out)
    except TypeError:
        X, geo, wflat, off, weights = _f8(X), _f8(geo), _real(wflat), _i8(off, "off"), _f8(weights)
        lflat, foff, unseen = _real(lflat), _i8(foff, "foff"), _f8(unseen)
        out = _empty(_rows(X))
        _c.penalised_cells(X, geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight, out)
    return out


def unseen_samples(points, cell, samples, tolerance):
    """Which footprint samples have no observed point within their tolerance.

    Points and samples are rounded to cells of ``cell`` metres (half to even, as
    ``np.rint``); a sample is seen when a point's cell centre lies within
    ``tolerance`` (metres, per sample) of its cell centre.

    Parameters
    ----------
    points : ndarray, shape (m, 2)
        Observed points, camera ground frame, metres.
    cell : float
        Raster cell, metres.
    samples : ndarray, shape (k, 2)
        Footprint samples, same frame, metres.
    tolerance : ndarray, shape (k,)
        Metres.

    Returns
    -------
    ndarray of bool, shape (k,)
    """
    try:
        out = _empty(len(samples), np.bool_)
        _c.unseen_samples(points, cell, samples, tolerance, out)
    except TypeError:
        points, samples, tolerance = _f8(points), _f8(samples), _f8(tolerance)
        out = _empty(_rows(samples), np.bool_)
        _c.unseen_samples(points, cell, samples, tolerance, out)
    return out


def missed_poses(X, geo, lraster, samples, unseen, epsilon):
    """Negative evidence of free poses ``(x, y, heading, ...)`` (rows of ``X``), shape (n,).

    Each footprint sample (``samples``, (k, 2), camera ground frame, in cells) is rotated by
    the pose's heading, put at the pose's cell position, rounded to a cell (half to even) and
    clamped into the padded feature raster ``lraster``; the result is ``Σ unseen · L /
    (Σ L + ε)``. ``geo`` = (x0, y0, cell, pad) of the raster.
    """
    try:
        out = _empty(len(X))
        _c.missed_poses(X, geo, lraster, samples, unseen, epsilon, out)
    except TypeError:
        X, geo, lraster, samples, unseen = _f8(X), _f8(geo), _real(lraster), _f8(samples), _f8(unseen)
        out = _empty(_rows(X))
        _c.missed_poses(X, geo, lraster, samples, unseen, epsilon, out)
    return out


def missed_attitude_poses(X, rays, cam, geo, lraster, unseen, epsilon):
    """:func:`missed_poses` of full poses ``(x, y, heading, Δtilt, Δroll, height scale)``.

    Each footprint sample is its pixel's camera-frame ray (a column of ``rays``, (3, k))
    turned by the pose's rotation (nominal ``cam`` = (tilt, roll, height) plus the pose's
    corrections) and met with the ground at the scaled height, so the footprint moves with
    the attitude as the re-projected lines do; a ray that misses the ground counts
    neither as expected nor as missed. Rounding and clamping as :func:`missed_poses`.
    """
    try:
        out = _empty(len(X))
        _c.missed_attitude_poses(X, rays, cam, geo, lraster, unseen, epsilon, out)
    except TypeError:
        X, rays, cam, geo, lraster, unseen = _f8(X), _f8(rays), _f8(cam), _f8(geo), _real(lraster), _f8(unseen)
        out = _empty(_rows(X))
        _c.missed_attitude_poses(X, rays, cam, geo, lraster, unseen, epsilon, out)
    return out
