"""Compiled loops of the levelling: a Hough segment refined in the image, and the
squareness cost of candidate tilt and roll corrections."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}

from ..geometry._kernels import _DEG, _rotation, _turned

__all__ = ["segment_fit", "squareness_costs"]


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
