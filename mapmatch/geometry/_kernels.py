"""Compiled geometry of the pinhole camera: the world-from-camera rotation, a pixel's ray
turned into the world, and the inverse perspective map (``conventions.md``'s formula).

All angles are degrees. The rotation helpers are shared by the kernels of the fitness,
the polish and the levelling, which re-project pixels under many poses.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}

__all__ = ["ground_points"]

_DEG = math.pi / 180.0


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
