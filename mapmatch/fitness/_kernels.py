"""Compiled loops of equation (11) on map cells and of the negative evidence.

A frame's swarm scores some 1 600 placements in 30 rounds; each score reads a few hundred
cells. Grid positions follow :class:`~mapmatch.grid.MapGrid`: the cell of world point
``(gx, gy)`` in a raster padded by ``pad`` cells is ``((gx − x0)/cell − ½ + pad,
(gy − y0)/cell − ½ + pad)`` (column, row), read with the position clamped into the raster
(so no pose, however wild, reads outside it).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}

from ..geometry._kernels import _DEG, _rotation, _turned

__all__ = ["cell_scores", "missed_attitude_poses", "missed_poses", "missed_shares", "penalised_cells",
           "unseen_samples"]


@nb.njit(inline="always", **_JIT)
def _cell(q, n):
    """A rounded cell coordinate clamped into ``[0, n − 1]`` (NaN: 0)."""
    return min(max(q, 0.0), n - 1.0) if q == q else 0.0

@nb.njit(inline="always", **_JIT)
def _raster_at(a, row, col):
    """``a`` at a rounded (row, col) cell position, clamped into the raster (NaN: 0)."""
    return a[int(_cell(row, a.shape[0])), int(_cell(col, a.shape[1]))]

@nb.njit(inline="always", **_JIT)
def _tallied(lraster, row, col, unseen, expected, missed):
    """One footprint sample's share of the negative evidence: the feature raster at its cell
    adds to ``expected``, and to ``missed`` as much as the sample was unseen."""
    v = _raster_at(lraster, row, col)
    return expected + v, missed + v * unseen

@nb.njit(inline="always", **_JIT)
def _bilinear(a, qc, qr):
    """Bilinear value of raster ``a`` at (column, row), clamped inside; and its derivatives
    per cell along columns and rows."""
    cmax, rmax = a.shape[1] - 1.001, a.shape[0] - 1.001
    if not qc >= 0.0:  # also NaN
        qc = 0.0
    elif qc > cmax:
        qc = cmax
    if not qr >= 0.0:
        qr = 0.0
    elif qr > rmax:
        qr = rmax
    c0, r0 = int(qc), int(qr)
    fx, fy = qc - c0, qr - r0
    v00, v01, v10, v11 = a[r0, c0], a[r0, c0 + 1], a[r0 + 1, c0], a[r0 + 1, c0 + 1]
    top = v00 * (1.0 - fx) + v01 * fx
    bot = v10 * (1.0 - fx) + v11 * fx
    return top * (1.0 - fy) + bot * fy, (v01 - v00) * (1.0 - fy) + (v11 - v10) * fy, bot - top

@nb.njit(**_JIT)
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
    n = base.shape[0]
    out = np.empty(n)
    for i in range(n):
        b, h = base[i], hidx[i]
        out[i] = _cell_score(wflat, b, off[h], weights[h], uniform)
    return out

@nb.njit(**_JIT)
def missed_shares(lflat, base, off, unseen, epsilon):
    """Negative evidence on map cells: ``Σ unseen · L / (Σ L + ε)`` over the footprint
    samples at flat offsets ``off`` (k,) from each candidate's cell ``base`` (n,)."""
    out = np.empty(base.shape[0])
    for i in range(base.shape[0]):
        out[i] = _missed_share(lflat, base[i], off, unseen, epsilon)
    return out

@nb.njit(**_JIT)
def penalised_cells(X, geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight):
    """Equation (11) minus ``weight`` × the negative evidence, for positions on map cells.

    Each candidate ``(x, y)`` (rows of ``X``) is rounded to its cell (half to even, as
    ``np.rint``) and clamped onto the grid; ``geo`` = (x0, y0, cell, rows, cols, pad) of a
    raster padded by ``pad`` ≥ every offset's reach, so every read stays inside. Then
    :func:`cell_scores` (one heading row ``off``, ``weights`` of shape (k,)) minus
    ``weight`` × :func:`missed_shares` (``lflat``, ``foff``, ``unseen``, ``epsilon``).
    """
    x0, y0, cell, rows, cols, pad = geo[0], geo[1], geo[2], int(geo[3]), int(geo[4]), int(geo[5])
    width = cols + 2 * pad
    n = X.shape[0]
    out = np.empty(n)
    for i in range(n):
        c = np.rint((X[i, 0] - x0) / cell - 0.5)
        r = np.rint((X[i, 1] - y0) / cell - 0.5)
        b = (int(_cell(r, rows)) + pad) * width + int(_cell(c, cols)) + pad
        out[i] = _cell_score(wflat, b, off, weights, uniform) - weight * _missed_share(lflat, b, foff, unseen, epsilon)
    return out

@nb.njit(inline="always", **_JIT)
def _cell_score(wflat, b, off, weights, uniform):
    """Eq. (11) with the camera on flat cell ``b``: the mean of ``wflat`` at ``b + off``, or
    its ``weights``-weighted sum."""
    return _gather_sum(wflat, b, off) / off.shape[0] if uniform else _gather_dot(wflat, b, off, weights)

@nb.njit(inline="always", **_JIT)
def _missed_share(lflat, b, off, unseen, epsilon):
    """The negative evidence with the camera on flat cell ``b``: ``Σ unseen · L / (Σ L + ε)``."""
    return _gather_dot(lflat, b, off, unseen) / (_gather_sum(lflat, b, off) + epsilon)

# Four running sums, not one: a single sum waits for each addition to finish before the
# next (the adds' latency, not the reads, bounded these loops); the order is fixed, so the
# result is the same on every machine.
@nb.njit(inline="always", **_JIT)
def _gather_sum(a, b, off):
    """``Σ_j a[b + off[j]]``."""
    s0 = s1 = s2 = s3 = 0.0
    k = off.shape[0]
    j = 0
    while j + 4 <= k:
        s0 += a[b + off[j]]
        s1 += a[b + off[j + 1]]
        s2 += a[b + off[j + 2]]
        s3 += a[b + off[j + 3]]
        j += 4
    while j < k:
        s0 += a[b + off[j]]
        j += 1
    return (s0 + s1) + (s2 + s3)

@nb.njit(inline="always", **_JIT)
def _gather_dot(a, b, off, weights):
    """``Σ_j a[b + off[j]] · weights[j]``."""
    s0 = s1 = s2 = s3 = 0.0
    k = off.shape[0]
    j = 0
    while j + 4 <= k:
        s0 += a[b + off[j]] * weights[j]
        s1 += a[b + off[j + 1]] * weights[j + 1]
        s2 += a[b + off[j + 2]] * weights[j + 2]
        s3 += a[b + off[j + 3]] * weights[j + 3]
        j += 4
    while j < k:
        s0 += a[b + off[j]] * weights[j]
        j += 1
    return (s0 + s1) + (s2 + s3)

@nb.njit(**_JIT)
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
    k = samples.shape[0]
    unseen = np.ones(k, np.bool_)
    if k == 0:
        return unseen
    reach = 0.0
    for s in range(k):
        if abs(samples[s, 0]) < np.inf and abs(samples[s, 1]) < np.inf:  # NaN or inf: unseen
            reach = max(reach, abs(samples[s, 0]), abs(samples[s, 1]))
    R = int(math.ceil(reach / cell + max(tolerance.max(), 0.0) / cell)) + 1
    n = 2 * R + 1
    raster = np.zeros((n, n), np.bool_)
    for i in range(points.shape[0]):
        c, r = np.rint(points[i, 0] / cell), np.rint(points[i, 1] / cell)
        if abs(c) <= R and abs(r) <= R:  # also false for NaN
            raster[int(r) + R, int(c) + R] = True
    for s in range(k):
        if not (abs(samples[s, 0]) < np.inf and abs(samples[s, 1]) < np.inf):
            continue
        c0, r0 = int(np.rint(samples[s, 0] / cell)) + R, int(np.rint(samples[s, 1] / cell)) + R
        rad = tolerance[s] / cell
        span = int(rad) if rad > 0 else -1
        found = False
        for dr in range(-span, span + 1):
            for dc in range(-span, span + 1):
                r, c = r0 + dr, c0 + dc
                if 0 <= r < n and 0 <= c < n and dr * dr + dc * dc <= rad * rad and raster[r, c]:
                    found = True
                    break
            if found:
                break
        unseen[s] = not found
    return unseen

@nb.njit(**_JIT)
def missed_poses(X, geo, lraster, samples, unseen, epsilon):
    """Negative evidence of free poses ``(x, y, heading, ...)`` (rows of ``X``), shape (n,).

    Each footprint sample (``samples``, (k, 2), camera ground frame, in cells) is rotated by
    the pose's heading, put at the pose's cell position, rounded to a cell (half to even) and
    clamped into the padded feature raster ``lraster``; the result is ``Σ unseen · L /
    (Σ L + ε)``. ``geo`` = (x0, y0, cell, pad) of the raster.
    """
    x0, y0, cell, pad = geo[0], geo[1], geo[2], geo[3]
    n, k = X.shape[0], samples.shape[0]
    out = np.empty(n)
    for i in range(n):
        h = X[i, 2] * _DEG
        c, s = math.cos(h), math.sin(h)
        cx = (X[i, 0] - x0) / cell - 0.5 + pad
        cy = (X[i, 1] - y0) / cell - 0.5 + pad
        expected = missed = 0.0
        for j in range(k):
            col = np.rint(cx + c * samples[j, 0] - s * samples[j, 1])
            row = np.rint(cy + s * samples[j, 0] + c * samples[j, 1])
            expected, missed = _tallied(lraster, row, col, unseen[j], expected, missed)
        out[i] = missed / (expected + epsilon)
    return out

@nb.njit(**_JIT)
def missed_attitude_poses(X, rays, cam, geo, lraster, unseen, epsilon):
    """:func:`missed_poses` of full poses ``(x, y, heading, Δtilt, Δroll, height scale)``.

    Each footprint sample is its pixel's camera-frame ray (a column of ``rays``, (3, k))
    turned by the pose's rotation (nominal ``cam`` = (tilt, roll, height) plus the pose's
    corrections) and met with the ground at the scaled height, so the footprint moves with
    the attitude as the re-projected lines do; a ray that misses the ground counts
    neither as expected nor as missed. Rounding and clamping as :func:`missed_poses`.
    """
    tilt0, roll0, height = cam[0], cam[1], cam[2]
    x0, y0, cell, pad = geo[0], geo[1], geo[2], geo[3]
    n, k = X.shape[0], rays.shape[1]
    inv = 1.0 / cell
    out = np.empty(n)
    for i in range(n):
        R, _, _, _, _ = _rotation(X[i, 2], tilt0 + X[i, 3], roll0 + X[i, 4])
        hs = height * X[i, 5]
        cx = (X[i, 0] - x0) * inv - 0.5 + pad
        cy = (X[i, 1] - y0) * inv - 0.5 + pad
        expected = missed = 0.0
        for j in range(k):
            rx, ry, rz = _turned(R, rays, j)
            if -rz <= 1e-6:
                continue
            t = hs / -rz
            col = np.rint(cx + rx * t * inv)
            row = np.rint(cy + ry * t * inv)
            expected, missed = _tallied(lraster, row, col, unseen[j], expected, missed)
        out[i] = missed / (expected + epsilon)
    return out
