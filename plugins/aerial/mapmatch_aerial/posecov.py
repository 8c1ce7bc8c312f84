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


def marginal_covariance(H: np.ndarray, *, n_points: int, steps: np.ndarray, kappa: float,
                        prior_sigma: np.ndarray, floor: tuple[float, float, float]) -> np.ndarray:
    """Covariance of ``(x, y, heading)`` with the camera axes of the full pose marginalised.

    ``Σ₆ = (n/κ · (−H) + diag(0, 0, 0, σ⁻²))⁻¹`` with ``H`` the fitness's Hessian over the
    full pose (:func:`pose_hessian`; its negative part projected out in units of ``steps``: a
    saddle is no information, not negative information), ``n`` the points behind it and ``σ``
    the camera prior's 1-σ; the result is ``Σ₆``'s first 3 × 3 block (the inverse of the Schur
    complement of the camera block) plus ``floor²`` on its diagonal (the map's resolution). A
    direction of the pose that neither the view nor the prior fixes keeps a huge variance
    (unknown, not singular). A camera axis with σ 0 is held (conditioned on, not
    marginalised): with every σ 0 this is ``κ/n · (−H)⁻¹`` in ``(x, y, heading)``, the core's
    curvature covariance (:func:`~mapmatch.uncertainty.peak_covariance`) without its floor on
    the curvature.

    Parameters
    ----------
    H : ndarray, shape (6, 6)
        ``(x, y, heading, Δtilt, Δroll, height scale)``: metres, degrees, degrees, degrees, 1.
    n_points : int, keyword-only
    steps : ndarray, shape (6,), keyword-only
        Each axis's unit of about a cell of motion (same units).
    kappa : float, keyword-only
        The calibration's covariance scale (:class:`~mapmatch.uncertainty.Calibration`).
    prior_sigma : ndarray, shape (3,), keyword-only
        1-σ of ``(Δtilt, Δroll, height scale)``; 0: exact.
    floor : (float, float, float), keyword-only
        Smallest standard deviations reported (m, m, deg).

    Returns
    -------
    cov : ndarray, shape (3, 3)
        Symmetric positive definite: m², m·deg, deg².
    """
    sig = np.asarray(prior_sigma, float)
    idx = np.flatnonzero(np.concatenate([[True] * 3, sig > 0]))
    h = np.asarray(steps, float)[idx]
    Hs = np.asarray(H, float)[np.ix_(idx, idx)] * np.outer(h, h)  # in step units
    w, V = np.linalg.eigh(-0.5 * (Hs + Hs.T))
    # negative curvature (a saddle) is no information, not negative information
    info = (V * np.maximum(w, 0.0)) @ V.T * (max(n_points, 1) / kappa) / np.outer(h, h)
    cam = idx[3:] - 3
    info[3:, 3:] += np.diag(1.0 / sig[cam] ** 2)
    # the pose's information with the camera marginalised: the Schur complement of its block
    A, B, C = info[:3, :3], info[:3, 3:], info[3:, 3:]
    M = A - B @ np.linalg.solve(C, B.T) if len(cam) else A
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    # a direction the view does not fix at all is unknown (a huge variance), not singular
    w = np.maximum(w, max(float(w.max()), 1.0) * 1e-12)
    cov = (V / w) @ V.T + np.diag(np.asarray(floor, float) ** 2)
    return 0.5 * (cov + cov.T)
