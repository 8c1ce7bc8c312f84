"""The covariance of a polished pose with the camera's height, tilt and roll marginalised.

The camera polish (:class:`~mapmatch_aerial.camerafit.CameraPolish`) estimates the full pose
``(x, y, heading, Δtilt, Δroll, height scale)``. The curvature of the fitness in ``(x, y,
heading)`` alone, with the camera held at the polished values, says how well the view pins
the position *given* that camera: against a map of another year a tilt error of a degree
moves the view by ``height · tan(1°)`` (12 m from 700 m) and fits about as well, so that
curvature claims a few metres where the answer is good to tens. The principled covariance
takes the curvature over the full pose, adds the camera prior's information (its stated
1-σ, :class:`~mapmatch_aerial.camerafit.CameraPrior`), inverts, and keeps the ``(x, y,
heading)`` block: the camera's freedom is marginalised out, so a shift the view cannot tell
from a tilt shows in the covariance instead of being hidden by the polish's choice of tilt.
With an exact camera (every σ 0) it is the curvature in ``(x, y, heading)`` alone.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mapmatch.geometry import Camera
from mapmatch.uncertainty import marginal_covariance

from .fitness import LevelMap, ViewPoints, map_fields

__all__ = ["pose_hessian", "camera_steps", "marginal_covariance"]

_RAD = math.pi / 180.0


def pose_hessian(level: LevelMap, polisher: Any, view: ViewPoints, pose: np.ndarray,
                 camera_step: np.ndarray) -> tuple[np.ndarray, int]:
    """Hessian of equation (11) with direction over the full pose ``(x, y, heading, Δtilt,
    Δroll, height scale)`` at ``pose``, by the chain rule through each point.

    A point's place on the map ``Q = (x, y) + R(heading) · p(camera)`` and its map direction
    ``φ = 2 (θ(camera) + heading)`` move with the pose; the fitness is ``Σ ω g(Q, φ)`` with
    ``g = w0 + cos φ · w1 + sin φ · w2``. The derivatives of ``p`` and ``θ`` with respect to
    the camera come from forward differences of the re-projection
    (:meth:`~mapmatch_aerial.camerafit.CameraPolish.ground_map`, steps ``camera_step``; the
    directions' own turn is left out),
    those of the weight maps from central differences one cell wide (the curvature the
    core's :func:`~mapmatch.uncertainty.peak_covariance` reads in ``(x, y, heading)``), and
    ``H = Σ ω (Lᵀ ∇²g L + ∇g · ∂²Q)`` with ``L = ∂(Q, φ)/∂pose`` (the second derivatives of
    ``Q`` through the heading kept, those through the camera alone dropped: a fraction of a
    cell over a step).

    Parameters
    ----------
    level : LevelMap
        The map's fine level.
    polisher : CameraPolish
        The told camera (the view's re-projection).
    view : ViewPoints
        The view's points in the told camera's ground frame.
    pose : ndarray, shape (6,)
        Metres, degrees, degrees, degrees, 1.
    camera_step : ndarray, shape (3,)
        Difference steps of ``(Δtilt, Δroll, height scale)``.

    Returns
    -------
    H : ndarray, shape (6, 6)
        Per metre, degree and unit scale (its pairs' products).
    n_points : int
        The points that stay on the ground under every camera of the differences.
    """
    pose = np.asarray(pose, float)
    c0 = pose[3:]
    seen = polisher.corrected_view(view, c0, keep_all=True)
    keep = np.isfinite(seen.theta)
    ph = np.column_stack([view.xy, np.ones(len(view))])
    moved = []
    for j in range(3):  # forward differences: the re-projection is smooth over a step (~1 % off)
        c = c0.copy()
        c[j] += camera_step[j]
        G = polisher.ground_map(c)
        if G is None:
            return np.zeros((6, 6)), 0
        t = ph @ G.T
        with np.errstate(divide="ignore", invalid="ignore"):
            moved.append(t[:, :2] / t[:, 2:3])
        keep &= t[:, 2] > 1e-9
    m = int(keep.sum())
    if m == 0:
        return np.zeros((6, 6)), 0
    p = seen.xy[keep]
    theta = seen.theta[keep]
    wt = view.weight[keep] / view.weight[keep].sum()
    # each point per unit of each camera axis (its direction barely turns over a step: a
    # degree of tilt turns the ground's directions by hundredths of one)
    dp = np.stack([(q[keep] - p) / camera_step[j] for j, q in enumerate(moved)], -1)
    a = pose[2] * _RAD
    ca, sa = math.cos(a), math.sin(a)
    R = np.array([[ca, -sa], [sa, ca]])
    Rp = p @ R.T  # (m, 2)
    dRp = np.column_stack([-Rp[:, 1], Rp[:, 0]])  # ∂(R p)/∂heading per radian
    Q = pose[:2] + Rp
    phi = 2.0 * (theta + a)
    g, gq, gqq = map_fields(level, Q)  # (3, m), (3, m, 2), (3, m, 2, 2): per metre
    cp, sp = np.cos(phi), np.sin(phi)
    gQ = gq[0] + cp[:, None] * gq[1] + sp[:, None] * gq[2]
    gQQ = gqq[0] + cp[:, None, None] * gqq[1] + sp[:, None, None] * gqq[2]
    gphiphi = -cp * g[1] - sp * g[2]
    gQphi = -sp[:, None] * gq[1] + cp[:, None] * gq[2]
    C = np.zeros((m, 3, 3))  # each point's curvature in (Qx, Qy, φ)
    C[:, :2, :2] = gQQ
    C[:, :2, 2] = C[:, 2, :2] = gQphi
    C[:, 2, 2] = gphiphi
    # L = ∂(Qx, Qy, φ)/∂(x, y, heading°, Δtilt°, Δroll°, scale)
    L = np.zeros((m, 3, 6))
    L[:, 0, 0] = L[:, 1, 1] = 1.0
    L[:, :2, 2] = dRp * _RAD
    L[:, 2, 2] = 2.0 * _RAD
    L[:, :2, 3:] = np.matmul(R, dp)
    CL = np.matmul(C, L)
    H = (L * wt[:, None, None]).reshape(-1, 6).T @ CL.reshape(-1, 6)
    # the first-order terms through Q's own curvature: heading² and heading × camera (φ is
    # linear in the pose: its first-order term has no curvature of its own)
    wg = wt[:, None] * gQ
    H[2, 2] -= float(np.sum(wg * Rp)) * _RAD ** 2
    dRdp = np.matmul(np.array([[-sa, -ca], [ca, -sa]]), dp) * _RAD  # ∂²Q/∂heading∂camera
    cross = np.sum(wg[:, :, None] * dRdp, axis=(0, 1))
    H[2, 3:] += cross
    H[3:, 2] += cross
    return 0.5 * (H + H.T), m


def camera_steps(camera: Camera, cell_m: float, reach_m: float) -> tuple[float, float, float]:
    """Steps of ``(Δtilt, Δroll, height scale)`` that move the view's centre (or, for the
    scale, its far edge) by about one cell: degrees, degrees, 1.

    The centre of the view lies at slant range ``r = height / sin(tilt)``; a tilt of ``δ``
    radians moves it along the ground by ``δ · r² / height``, a roll by ``δ · r``, a scale
    error of ``δ`` moves a point at the reach by ``δ · reach``.
    """
    h = float(camera.height_m)
    s = max(math.sin(math.radians(camera.attitude_deg[0])), 0.2)
    r = h / s
    return (math.degrees(cell_m * h / (r * r)), math.degrees(cell_m / r), cell_m / max(float(reach_m), cell_m))
