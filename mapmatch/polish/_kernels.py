"""Compiled loops of the polish: eq. (11) of full poses, the pixels' distances to the map's
centre lines with their exact Jacobian, and Levenberg–Marquardt per pose.

Poses are rows ``(x, y, heading, Δtilt, Δroll, height scale)``; angles in degrees.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}

from ..fitness._kernels import _bilinear
from ..geometry._kernels import _DEG, _rotation, _turned

__all__ = ["attitude_scores", "distances_jacobian", "levenberg_marquardt"]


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
