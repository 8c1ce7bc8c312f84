"""Compiled loops of the hot paths: the swarm's objective and move, and the polish.

A frame's swarm scores some 1 600 placements in 30 rounds, and its polish re-projects a
few hundred pixels under a few poses per step. Written with numpy, each round or step is
tens of array operations on arrays of a few hundred numbers, and their per-call overhead,
not the arithmetic, was most of the frame's time. These loops (numba; compiled on first
use, cached on disk, free of the GIL) do the same arithmetic per point in one pass:

* the swarm: :func:`penalised_cells` (eq. 11 minus the negative evidence on map cells),
  :func:`cell_scores`, :func:`missed_shares`, :func:`swarm_move` (eq. 6–7) and
  :func:`swarm_remember` (personal bests); :func:`unseen_samples` builds the negative
  evidence of a frame, :func:`missed_poses` reads it at free poses and
  :func:`missed_attitude_poses` at full ones;
* the polish: :func:`attitude_scores` (eq. 11 of full poses), :func:`distances_jacobian`
  and :func:`levenberg_marquardt`;
* the levelling: :func:`segment_fit` (a line refined in the image) and
  :func:`squareness_costs`;
* the inverse perspective map of a pinhole camera: :func:`ground_points`;
* feature extraction: :func:`line_runs` (white runs between green, per row or column).

All angles are degrees; poses are rows ``(x, y, heading, Δtilt, Δroll, height scale)``.
Grid positions follow :class:`~mapmatch.grid.MapGrid`: the cell of world point
``(gx, gy)`` in a raster padded by ``pad`` cells is ``((gx − x0)/cell − ½ + pad,
(gy − y0)/cell − ½ + pad)`` (column, row), read by bilinear interpolation with the
position clamped into the raster (so no pose, however wild, reads outside it).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["attitude_scores", "cell_scores", "distances_jacobian", "ground_points", "levenberg_marquardt", "line_runs",
           "missed_attitude_poses", "missed_poses", "missed_shares", "penalised_cells", "segment_fit",
           "squareness_costs", "swarm_move", "swarm_remember", "unseen_samples"]

_DEG = math.pi / 180.0
_JIT = {"cache": True, "nogil": True}


@nb.njit(inline="always", **_JIT)
def _rotation(h_deg, tilt_deg, roll_deg):
    """World-from-camera rotation (conventions: Rz · Ry · Rx · B), its 9 entries, and the
    heading's and tilt's cosine and sine."""
    h, t, r = h_deg * _DEG, tilt_deg * _DEG, roll_deg * _DEG
    ch, sh, ct, st, cr, sr = math.cos(h), math.sin(h), math.cos(t), math.sin(t), math.cos(r), math.sin(r)
    a, b = ch * st, sh * st
    R = (sh * cr - a * sr, -sh * sr - a * cr, ch * ct,
         -ch * cr - b * sr, ch * sr - b * cr, sh * ct,
         -ct * sr, -ct * cr, -st)
    return R, ch, sh, ct, st


@nb.njit(inline="always", **_JIT)
def _turned(R, rays, j):
    """Pixel ``j``'s camera-frame ray (a column of ``rays``) in the world frame: ``R`` · ray."""
    u, v, w = rays[0, j], rays[1, j], rays[2, j]
    return R[0] * u + R[1] * v + R[2] * w, R[3] * u + R[4] * v + R[5] * w, R[6] * u + R[7] * v + R[8] * w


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
def _residuals(rays, pose, cam, dist, geo, off_map, r, Jt, jacobian):
    """Distances ``r`` (m,) of one pose's ground points from the centre lines and, when
    ``jacobian``, their derivatives ``Jt`` (6, m); see :func:`distances_jacobian`."""
    tilt0, roll0, height, max_range = cam[0], cam[1], cam[2], cam[3]
    x0, y0, cell, pad = geo[0], geo[1], geo[2], geo[3]
    R, ch, sh, ct, st = _rotation(pose[2], tilt0 + pose[3], roll0 + pose[4])
    hs = height * pose[5]
    inv = 1.0 / cell
    cc, sc, sa = ch * ct, sh * ct, st
    for j in range(rays.shape[1]):
        rx, ry, rz = _turned(R, rays, j)
        down = -rz
        t = hs / down if down > 1e-6 else hs
        ox, oy = rx * t, ry * t
        if not (down > 1e-6 and ox * ox + oy * oy <= max_range * max_range):
            r[j] = off_map
            if jacobian:
                for q in range(6):
                    Jt[q, j] = 0.0
            continue
        d, dc, dr = _bilinear(dist, (ox + pose[0] - x0) * inv - 0.5 + pad, (oy + pose[1] - y0) * inv - 0.5 + pad)
        r[j] = d
        if not jacobian:
            continue
        gx, gy = dc * inv, dr * inv  # ∂d/∂(world x, y), per metre
        # a ray turning by (dx, dy, dz) moves its ground point by t · (dx, dy) + t · ray_xy · dz / down
        tx, ty = gx * t * _DEG, gy * t * _DEG
        tz = (tx * rx + ty * ry) / down
        Jt[0, j], Jt[1, j] = gx, gy
        Jt[2, j] = (gy * ox - gx * oy) * _DEG  # heading: the offset turns in the ground plane
        # tilt turns the ray about the camera's pitch axis (−sin h, cos h, 0)
        Jt[3, j] = tx * (ch * rz) + ty * (sh * rz) - tz * (sh * ry + ch * rx)
        # roll about the optical axis (cos h cos a, sin h cos a, −sin a)
        Jt[4, j] = tx * (sc * rz + sa * ry) - ty * (sa * rx + cc * rz) + tz * (cc * ry - sc * rx)
        Jt[5, j] = (gx * ox + gy * oy) / pose[5]


@nb.njit(**_JIT)
def distances_jacobian(rays, X, cam, dist, geo, off_map):
    """Distances of the pixels' ground points from the map's centre lines, with derivatives.

    Parameters
    ----------
    rays : ndarray, shape (3, m)
        Camera-frame pixel directions (:func:`~mapmatch.attitude.camera_rays`).
    X : ndarray, shape (n, 6)
        Poses.
    cam : ndarray, shape (4,)
        Nominal tilt (°), roll (°), height (m) and the range beyond which a point is off
        the map (m).
    dist : ndarray, shape (rows, cols)
        Padded distance field, metres.
    geo : ndarray, shape (4,)
        Grid origin x0, y0 (m), cell size (m) and padding (cells).
    off_map : float
        Distance of points whose ray misses the ground or reaches beyond range.

    Returns
    -------
    d : ndarray, shape (n, m)
        Metres.
    Jt : ndarray, shape (n, 6, m)
        ``∂d/∂pose`` per metre (x, y), per degree (heading, Δtilt, Δroll), per unit height
        scale; 0 for off-map points.
    """
    n, m = X.shape[0], rays.shape[1]
    d = np.empty((n, m))
    Jt = np.empty((n, 6, m))
    for k in range(n):
        _residuals(rays, X[k], cam, dist, geo, off_map, d[k], Jt[k], True)
    return d, Jt


@nb.njit(**_JIT)
def attitude_scores(rays, X, cam, w, geo, outside, weights):
    """Equation (11) of full poses: the mean (or ``weights``-weighted sum) of the bilinear
    ``w`` at each pixel's ground point, ``outside`` for points off the ground or beyond
    range. ``weights`` of shape (0,) means the plain mean. Returns shape (n,)."""
    tilt0, roll0, height, max_range = cam[0], cam[1], cam[2], cam[3]
    x0, y0, cell, pad = geo[0], geo[1], geo[2], geo[3]
    n, m = X.shape[0], rays.shape[1]
    inv = 1.0 / cell
    out = np.empty(n)
    for k in range(n):
        R, _, _, _, _ = _rotation(X[k, 2], tilt0 + X[k, 3], roll0 + X[k, 4])
        hs = height * X[k, 5]
        total = 0.0
        for j in range(m):
            rx, ry, rz = _turned(R, rays, j)
            down = -rz
            val = outside
            if down > 1e-6:
                t = hs / down
                ox, oy = rx * t, ry * t
                if ox * ox + oy * oy <= max_range * max_range:
                    val, _, _ = _bilinear(w, (ox + X[k, 0] - x0) * inv - 0.5 + pad,
                                          (oy + X[k, 1] - y0) * inv - 0.5 + pad)
            total += val if weights.shape[0] == 0 else val * weights[j]
        out[k] = total / m if weights.shape[0] == 0 else total
    return out


@nb.njit(**_JIT)
def _cost(x, r, c2, prior_w, mu):
    """Cauchy cost of one pose's residuals ``r`` (m,) plus Gaussian priors (σ⁻² ``prior_w``)
    on Δtilt, Δroll and the height scale around ``mu`` (3,); dimensionless."""
    cost = 0.0
    for j in range(r.shape[0]):
        cost += 0.5 * math.log1p(r[j] * r[j] / c2)
    for q in range(3):
        e = x[3 + q] - mu[q]
        cost += 0.5 * prior_w[q] * e * e
    return cost


@nb.njit(**_JIT)
def _normal(x, r, Jt, c2, prior_w, mu, A, g):
    """IRLS normal matrix ``A`` (6, 6) and gradient ``g`` (6,) of :func:`_cost` at one pose."""
    A[:] = 0.0
    g[:] = 0.0
    for j in range(r.shape[0]):
        wj = 1.0 / (1.0 + r[j] * r[j] / c2) / c2
        for a in range(6):
            ja = Jt[a, j] * wj
            if ja == 0.0:
                continue
            g[a] += ja * r[j]
            for b in range(a, 6):
                A[a, b] += ja * Jt[b, j]
    for a in range(6):
        for b in range(a):
            A[a, b] = A[b, a]
    for q in range(3):
        A[3 + q, 3 + q] += prior_w[q]
        g[3 + q] += prior_w[q] * (x[3 + q] - mu[q])


@nb.njit(**_JIT)
def _solve(M, b, out):
    """``out = M⁻¹ b`` for a 6 × 6 system, Gaussian elimination with partial pivoting
    (``M``, ``b`` overwritten); a singular system gives a zero step."""
    n = 6
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[p, c]):
                p = i
        if M[p, c] == 0.0 or not math.isfinite(M[p, c]):
            out[:] = 0.0
            return
        if p != c:
            for k in range(n):
                M[c, k], M[p, k] = M[p, k], M[c, k]
            b[c], b[p] = b[p], b[c]
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            for k in range(c, n):
                M[i, k] -= f * M[c, k]
            b[i] -= f * b[c]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= M[i, k] * out[k]
        out[i] = s / M[i, i]


@nb.njit(**_JIT)
def levenberg_marquardt(rays, X0, lo, hi, cam, dist, geo, iterations, scale, prior_w, prior_mu, ladder, converged):
    """Levenberg–Marquardt on the Cauchy loss of the line distances, each pose on its own.

    Each step tries the damping ``λ × ladder[i]`` for every ``i`` and takes the best
    (``λ`` then becomes that damping, kept within [1e-5, 1e3]); a pose stops when no
    damping lowers its cost or its step is below ``converged`` in every axis. Points off
    the map cost a constant (distance ``10 · scale``) and do not pull.

    Parameters
    ----------
    rays, cam, dist, geo
        As :func:`distances_jacobian`.
    X0, lo, hi : ndarray, shape (k, 6)
        Start poses (already inside their boxes) and the boxes.
    iterations : int
        Largest number of steps per pose.
    scale : float
        Scale of the Cauchy loss, metres.
    prior_w : ndarray, shape (3,)
        σ⁻² of the priors on Δtilt (°⁻²), Δroll (°⁻²) and the height scale.
    prior_mu : ndarray, shape (3,)
        Their centres: ``(0, 0, 1)`` for the nominal camera, an attitude sensor's
        ``(Δtilt, Δroll, 1)`` when there is one.
    ladder : ndarray, shape (L,)
        Damping factors tried at each step.
    converged : ndarray, shape (6,)
        Step sizes that end the iterations.

    Returns
    -------
    X : ndarray, shape (k, 6)
    evaluations : int
        Poses re-projected.
    """
    k_n, m = X0.shape[0], rays.shape[1]
    c2 = scale * scale
    off_map = 10.0 * scale
    X = X0.copy()
    r, Jt, rn = np.empty(m), np.empty((6, m)), np.empty(m)
    A, g = np.empty((6, 6)), np.empty(6)
    M, b, step, xn, xb = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    evals = 0
    for k in range(k_n):
        x = X[k]
        _residuals(rays, x, cam, dist, geo, off_map, r, Jt, True)
        f = _cost(x, r, c2, prior_w, prior_mu)
        _normal(x, r, Jt, c2, prior_w, prior_mu, A, g)
        evals += 1
        lam = 1e-3
        for _ in range(iterations):
            fb, lb = np.inf, lam
            for i in range(ladder.shape[0]):
                li = lam * ladder[i]
                for a in range(6):
                    for c in range(6):
                        M[a, c] = A[a, c]
                    M[a, a] += li * (A[a, a] + 1e-12)
                    b[a] = -g[a]
                _solve(M, b, step)
                for a in range(6):
                    xn[a] = min(max(x[a] + step[a], lo[k, a]), hi[k, a])
                # the cost decides; only the pose taken needs its Jacobian
                _residuals(rays, xn, cam, dist, geo, off_map, rn, Jt, False)
                fn = _cost(xn, rn, c2, prior_w, prior_mu)
                evals += 1
                if fn < fb:  # the first of equal costs, as argmin
                    fb, lb = fn, li
                    xb[:] = xn
            small = True
            for a in range(6):
                if abs(xb[a] - x[a]) >= converged[a]:
                    small = False
            if not fb < f:
                break
            x[:] = xb
            f = fb
            lam = min(max(lb, 1e-5), 1e3)
            if small:
                break
            _residuals(rays, x, cam, dist, geo, off_map, r, Jt, True)
            _normal(x, r, Jt, c2, prior_w, prior_mu, A, g)
    return X, evals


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
def swarm_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect):
    """One move of a particle swarm, equations (6)–(7), in place on ``x`` and ``v`` (n, d).

    ``v ← ω v + c1 r[0] (pBest − x) + c2 r[1] (guide − x)`` with the guide ``gbest`` (d,)
    or, for ``neighbours`` = k > 0, the best personal best (first of equals, in ring order
    ``i − k … i + k``) of each particle's ring; ``v`` clamped to ±``vmax`` (d,) unless that
    is empty; then ``x ← x + v``, and a particle leaving the box ``[lo, hi]`` bounces
    back (``reflect``: position mirrored, velocity reversed) or stops at the wall
    (velocity 0), and is clamped inside. The arithmetic is numpy's, operation by operation.
    """
    n, d = x.shape
    for i in range(n):
        g = (i - neighbours) % n
        for o in range(1 - neighbours, neighbours + 1):
            j = (i + o) % n
            if pval[j] > pval[g]:
                g = j
        for a in range(d):
            guide = gbest[a] if neighbours == 0 else pbest[g, a]
            va = inertia * v[i, a] + c1 * r[0, i, a] * (pbest[i, a] - x[i, a]) + c2 * r[1, i, a] * (guide - x[i, a])
            if vmax.shape[0] > 0:
                va = min(max(va, -vmax[a]), vmax[a])
            xa = x[i, a] + va
            if xa > hi[a] or xa < lo[a]:
                if reflect:
                    xa = 2 * hi[a] - xa if xa > hi[a] else 2 * lo[a] - xa
                    va = -va
                else:
                    va = 0.0
            x[i, a] = min(max(xa, lo[a]), hi[a])
            v[i, a] = va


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
def swarm_remember(x, fx, pbest, pval):
    """Keep each particle's best: where ``fx > pval``, ``pbest ← x`` and ``pval ← fx`` (in
    place); returns the index of the best ``pval`` (the first of equals, or the first NaN,
    as ``np.argmax``)."""
    n, d = x.shape
    for i in range(n):
        if fx[i] > pval[i]:
            pval[i] = fx[i]
            for a in range(d):
                pbest[i, a] = x[i, a]
    g = 0
    for i in range(n):
        if pval[i] != pval[i]:
            return i
        if pval[i] > pval[g]:
            g = i
    return g


@nb.njit(**_JIT)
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
    out = np.full(4, np.nan)
    dx, dy = seg[2] - seg[0], seg[3] - seg[1]
    length = math.hypot(dx, dy)
    dx, dy = dx / length, dy / length
    m = points.shape[0]
    near = np.empty(m, np.int64)
    k = 0
    for i in range(m):
        rx, ry = points[i, 0] - seg[0], points[i, 1] - seg[1]
        along = rx * dx + ry * dy
        if abs(ry * dx - rx * dy) < inlier_m and along > -margin_m and along < length + margin_m:
            near[k] = i
            k += 1
    if k < 10:
        return out
    n = min(k, max_points)
    u, v = np.empty(n), np.empty(n)
    step = (k - 1) / (n - 1) if n > 1 else 0.0
    for i in range(n):
        j = near[k - 1] if i == n - 1 else near[int(i * step)]
        u[i], v[i] = uv[j, 0], uv[j, 1]
    w = np.ones(n)
    cu = cv = vx = vy = 0.0
    for _ in range(2):
        sw = su = sv = 0.0
        for i in range(n):
            sw += w[i]
            su += w[i] * u[i]
            sv += w[i] * v[i]
        cu, cv = su / sw, sv / sw
        suv = suu = svv = 0.0
        for i in range(n):
            a, b = u[i] - cu, v[i] - cv
            suv += w[i] * a * b
            suu += w[i] * a * a
            svv += w[i] * b * b
        ang = 0.5 * math.atan2(2.0 * suv, suu - svv)
        vx, vy = math.cos(ang), math.sin(ang)  # the principal direction (closed form)
        srr = 0.0
        for i in range(n):
            r = (u[i] - cu) * vy - (v[i] - cv) * vx
            srr += w[i] * r * r
        # the second pass leaves out what lies far off the first line (a foot, a crossing)
        cut = max(2.5 * math.sqrt(srr / sw), 1.0)
        for i in range(n):
            w[i] = 1.0 if abs((u[i] - cu) * vy - (v[i] - cv) * vx) <= cut else 0.0
    tmin, tmax = np.inf, -np.inf
    for i in range(n):
        if w[i] > 0:
            t = (u[i] - cu) * vx + (v[i] - cv) * vy
            tmin, tmax = min(tmin, t), max(tmax, t)
    out[0], out[1], out[2], out[3] = cu + vx * tmin, cv + vy * tmin, cu + vx * tmax, cv + vy * tmax
    return out


@nb.njit(**_JIT)
def squareness_costs(corrections, rays, tilt0, roll0, height, robust, prior_weight):
    """The levelling's cost of attitude corrections ``(Δtilt, Δroll)`` (n, 2), shape (n,).

    ``rays`` (3, 2k) are the camera-frame rays of k segments' endpoints. Under each
    correction the endpoints are put on the ground (heading 0); the cost is the
    length-weighted robust mean of sin² 2(θ − θ₀) of the segments' directions θ about
    their dominant direction θ₀ (mod 90°), plus ``prior_weight`` × the squared correction.
    Segments with an endpoint above the horizon do not count.
    """
    n, k = corrections.shape[0], rays.shape[1] // 2
    out = np.empty(n)
    L, th = np.empty(k), np.empty(k)
    for c in range(n):
        R, _, _, _, _ = _rotation(0.0, tilt0 + corrections[c, 0], roll0 + corrections[c, 1])
        re = im = total = 0.0
        for s in range(k):
            L[s] = 0.0
            gx0 = gy0 = 0.0
            good = True
            for e in range(2):
                rx, ry, rz = _turned(R, rays, 2 * s + e)
                down = -rz
                if not down > 1e-6:
                    good = False
                    break
                t = height / down
                gx, gy = rx * t, ry * t
                if e == 0:
                    gx0, gy0 = gx, gy
                else:
                    L[s] = math.hypot(gx - gx0, gy - gy0)
                    th[s] = math.atan2(gy - gy0, gx - gx0)
            if not good:
                L[s] = 0.0
                continue
            re += L[s] * math.cos(4.0 * th[s])
            im += L[s] * math.sin(4.0 * th[s])
            total += L[s]
        ref = math.atan2(im, re) / 4.0  # dominant direction mod 90°
        loss = 0.0
        for s in range(k):
            if L[s] > 0.0:
                r = math.sin(2.0 * (th[s] - ref))
                loss += L[s] * r * r / (r * r + robust * robust)
        a, b = corrections[c, 0], corrections[c, 1]
        out[c] = loss / max(total, 1e-9) + prior_weight * (a * a + b * b)
    return out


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


@nb.njit(**_JIT)
def ground_points(uv, intrinsics, R, height, max_range):
    """The inverse perspective map of a pinhole camera (no lens distortion), in one pass.

    ``uv`` (n, 2) pixels; ``intrinsics`` = (fx, fy, cx, cy); ``R`` (3, 3) world-from-camera
    rotation; ``max_range`` < 0 for no range limit. Returns ground offsets (n, 2), NaN
    where the ray does not hit the ground ahead or lands beyond range, and the valid flags
    (n,): the arithmetic of :meth:`mapmatch.camera.Camera.pixels_to_ground`, in its order.
    """
    fx, fy, cx, cy = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3]
    n = uv.shape[0]
    ground = np.empty((n, 2))
    valid = np.empty(n, np.bool_)
    for i in range(n):
        a, b = (uv[i, 0] - cx) / fx, (uv[i, 1] - cy) / fy
        rx = R[0, 0] * a + R[0, 1] * b + R[0, 2]
        ry = R[1, 0] * a + R[1, 1] * b + R[1, 2]
        down = -(R[2, 0] * a + R[2, 1] * b + R[2, 2])
        ok = down > 1e-9
        gx = gy = np.nan
        if ok:
            t = height / down
            gx, gy = rx * t, ry * t
            if max_range >= 0 and gx * gx + gy * gy > max_range * max_range:
                ok = False
                gx = gy = np.nan
        ground[i, 0], ground[i, 1], valid[i] = gx, gy, ok
    return ground, valid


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
