"""Covariance of a located pose from the curvature of the fitness at its peak.

The fitness near its peak behaves like a log-likelihood: its curvature (the Hessian ``H``
of ``f`` in x, y, heading, by central finite differences in one batched call) gives
``Σ = κ · (−H)⁻¹ / n``, with ``n`` the number of points and ``κ`` calibrated on a bench so
that the 1-σ ellipse holds the truth in ≈ 68 % of frames.

A camera known only to a few degrees or per cent (its tilt, roll, height) can be taken into
the curvature as *nuisance* columns of the pose: the information of the fit over the pose and
those columns, plus their prior's ``1/σ²``, is inverted and the pose's block kept, so a view
whose distance trades against tilt reports that freedom instead of the curvature at one tilt.
Where the view's own information on the camera cannot be trusted (a fit of thin lines tells a
camera a degree off from a place some centimetres off only by score differences far below
the model's errors), the camera is taken as known to its prior alone: the pose's covariance
at the fitted camera plus ``J Σ_c Jᵀ``, the prior's spread carried through the fit's
trade-off ``J = ∂pose/∂camera`` (``camera_from_view=False``).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..errors import MapmatchError

__all__ = ["marginal_covariance", "peak_covariance"]

# the scale of the covariance first fitted on the soccer bench: a plugin declares its own
# (:class:`~mapmatch.uncertainty.Calibration`)
KAPPA = 1.4


def peak_covariance(
    f: Callable[[np.ndarray], np.ndarray],
    pose: np.ndarray,
    *,
    n_points: int,
    steps: tuple[float, float, float] = (0.02, 0.02, 0.5),
    kappa: float = KAPPA,
    floor: tuple[float, float, float] = (0.005, 0.005, 0.1),
    nuisance: Sequence[tuple[int, float, float]] = (),
    camera_from_view: bool = True,
) -> np.ndarray:
    """Covariance of ``(x, y, heading)`` from the curvature of ``f`` at ``pose``.

    Parameters
    ----------
    f : callable
        Objective of candidates ``(n, d)`` with ``d ≥ 3`` (x, y, heading, then any fixed
        extra columns taken from ``pose``).
    pose : ndarray, shape (d,)
        The peak.
    n_points : int, keyword-only
        Number of feature points behind ``f`` (more points, sharper likelihood).
    steps : tuple of float, keyword-only
        Finite-difference steps in metres, metres and degrees.
    kappa : float, keyword-only
        Calibration scale.
    floor : tuple of float, keyword-only
        Smallest standard deviations reported (m, m, deg): the map's own resolution.
    nuisance : sequence of (int, float, float), keyword-only
        Extra columns of ``pose`` marginalised out: ``(column, step, sigma)`` with the
        finite-difference step and the 1-σ of the column's prior, in the column's own unit
        (e.g. ``(3, 0.25, 1.5)`` for a tilt correction in degrees known to 1.5°). Empty (the
        default): the curvature in x, y, heading alone, the other columns held.
    camera_from_view : bool, keyword-only
        With ``nuisance``: whether the view's own information on those columns narrows
        their prior (:func:`marginal_covariance`).

    Returns
    -------
    cov : ndarray, shape (3, 3)
        Symmetric positive definite.
    """
    pose = np.asarray(pose, float)
    cols = [0, 1, 2] + [int(c) for c, _, _ in nuisance]
    if len(set(cols)) != len(cols) or max(cols) >= len(pose):
        raise MapmatchError(f"nuisance columns must be distinct columns of the pose after the first three, got {cols[3:]}")
    h = np.array([*steps, *(float(st) for _, st, _ in nuisance)], float)
    X, pairs = _stencil(pose, h, cols)
    v = np.asarray(f(X), float)
    H = _hessian(v, pairs, h)
    if nuisance:
        return marginal_covariance(H, n_points=n_points, steps=h, kappa=kappa,
                                   prior_sigma=np.array([float(sg) for _, _, sg in nuisance]), floor=floor,
                                   camera_from_view=camera_from_view)
    w, V = np.linalg.eigh(-0.5 * (H + H.T))
    # a flat or saddle direction (a line seen end on) gets a large variance, not a negative one
    w = np.maximum(w, 1e-3)
    scale = kappa / max(n_points, 1)
    cov = (V / w) @ V.T * scale
    cov = cov + np.diag(np.asarray(floor, float) ** 2)
    return 0.5 * (cov + cov.T)


def marginal_covariance(H: np.ndarray, *, n_points: int, steps: np.ndarray, kappa: float,
                        prior_sigma: np.ndarray, floor: tuple[float, float, float],
                        camera_from_view: bool = True) -> np.ndarray:
    """Covariance of ``(x, y, heading)`` with the pose's other columns (a camera's
    corrections) marginalised.

    ``Σ = (n/κ · (−H) + diag(0, 0, 0, σ⁻²))⁻¹`` with ``H`` the fitness's Hessian over the
    full pose (e.g. :func:`mapmatch_aerial.posecov.pose_hessian`, or the finite differences of
    :func:`peak_covariance`; its negative part projected out in units of ``steps``: a
    saddle is no information, not negative information), ``n`` the points behind it and ``σ``
    the camera prior's 1-σ; the result is ``Σ₆``'s first 3 × 3 block (the inverse of the Schur
    complement of the camera block) plus ``floor²`` on its diagonal (the map's resolution). A
    direction of the pose that neither the view nor the prior fixes keeps a huge variance
    (unknown, not singular). A camera axis with σ 0 is held (conditioned on, not
    marginalised): with every σ 0 this is ``κ/n · (−H)⁻¹`` in ``(x, y, heading)``, the core's
    curvature covariance (:func:`~mapmatch.uncertainty.peak_covariance`) without its floor on
    the curvature.

    With ``camera_from_view`` False the view's information on the camera is not used to
    narrow its prior: ``Σ = A⁻¹ + J · diag(σ²) · Jᵀ`` with ``A`` the pose's block of
    ``n/κ · (−H)``, ``B`` its cross block with the camera and ``J = −A⁻¹ B`` how the fitted pose
    follows a change of the camera. A view whose place trades against its tilt then reports
    that trade at the prior's width, however sharply its lines seem to pin the tilt.

    Parameters
    ----------
    H : ndarray, shape (3 + k, 3 + k)
        ``(x, y, heading, ...)``: metres, degrees, then the k other columns' units (for a
        camera ``Δtilt, Δroll, height scale``: degrees, degrees, 1).
    n_points : int, keyword-only
    steps : ndarray, shape (3 + k,), keyword-only
        Each axis's unit of about a cell of motion (same units).
    kappa : float, keyword-only
        The calibration's covariance scale (:class:`~mapmatch.uncertainty.Calibration`).
    prior_sigma : ndarray, shape (k,), keyword-only
        1-σ of the other columns' priors; 0: exact (held, not marginalised).
    floor : (float, float, float), keyword-only
        Smallest standard deviations reported (m, m, deg).
    camera_from_view : bool, keyword-only
        Whether the view's own information on the camera narrows its prior (True: the
        Schur complement above; False: the camera known to its prior alone).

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
    if not camera_from_view and len(cam):
        A, B = info[:3, :3], info[:3, 3:]
        A_inv = _unknown_safe_inverse(A)
        J = -A_inv @ B
        cov = A_inv + (J * sig[cam] ** 2) @ J.T + np.diag(np.asarray(floor, float) ** 2)
        return 0.5 * (cov + cov.T)
    info[3:, 3:] += np.diag(1.0 / sig[cam] ** 2)
    # the pose's information with the camera marginalised: the Schur complement of its block
    A, B, C = info[:3, :3], info[:3, 3:], info[3:, 3:]
    M = A - B @ np.linalg.solve(C, B.T) if len(cam) else A
    cov = _unknown_safe_inverse(M) + np.diag(np.asarray(floor, float) ** 2)
    return 0.5 * (cov + cov.T)


def _unknown_safe_inverse(M: np.ndarray) -> np.ndarray:
    """The inverse of the symmetric information ``M``: a direction the view does not fix
    at all is unknown (a huge variance), not singular."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    w = np.maximum(w, max(float(w.max()), 1.0) * 1e-12)
    return (V / w) @ V.T


def _stencil(pose: np.ndarray, h: np.ndarray, cols: list[int]) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """Centre, ±h_i, and the four corners of every (i, j) pair, as one batch of candidates."""
    rows = [pose.copy()]
    pairs: list[tuple[int, int, int]] = []
    d = len(cols)
    for i in range(d):
        for s in (1, -1):
            p = pose.copy()
            p[cols[i]] += s * h[i]
            rows.append(p)
    for i in range(d):
        for j in range(i + 1, d):
            start = len(rows)
            for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                p = pose.copy()
                p[cols[i]] += si * h[i]
                p[cols[j]] += sj * h[j]
                rows.append(p)
            pairs.append((i, j, start))
    return np.array(rows), pairs


def _hessian(v: np.ndarray, pairs: list[tuple[int, int, int]], h: np.ndarray) -> np.ndarray:
    d = len(h)
    H = np.zeros((d, d))
    for i in range(d):
        H[i, i] = (v[1 + 2 * i] - 2 * v[0] + v[2 + 2 * i]) / h[i] ** 2
    for i, j, k in pairs:
        H[i, j] = H[j, i] = (v[k] - v[k + 1] - v[k + 2] + v[k + 3]) / (4 * h[i] * h[j])
    return H
