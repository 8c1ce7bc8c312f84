"""Compiled loops of the polish: eq. (11) of full poses, the pixels' distances to the map's
centre lines with their exact Jacobian, and Levenberg–Marquardt per pose (``_ckernels.c``,
built at install time). Poses are rows ``(x, y, heading, Δtilt, Δroll, height scale)``;
angles in degrees."""

from __future__ import annotations

import numpy as np

from .._native import f8 as _f8
from .._native import real as _real
from .._native import rows as _rows
from . import _ckernels as _c

_empty = np.empty

__all__ = ["attitude_scores", "distances_jacobian", "levenberg_marquardt"]


# ----------------------------------------------------------------- the polish
def attitude_scores(rays, X, cam, w, geo, outside, weights):
    """Equation (11) of full poses: the mean (or ``weights``-weighted sum) of the bilinear
    ``w`` at each pixel's ground point, ``outside`` for points off the ground or beyond
    range. ``weights`` of shape (0,) means the plain mean. Returns shape (n,)."""
    try:
        out = _empty(len(X))
        _c.attitude_scores(rays, X, cam, w, geo, outside, weights, out)
    except TypeError:
        rays, X, cam, w, geo, weights = _f8(rays), _f8(X), _f8(cam), _real(w), _f8(geo), _f8(weights)
        out = _empty(_rows(X))
        _c.attitude_scores(rays, X, cam, w, geo, outside, weights, out)
    return out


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
    try:
        n, m = len(X), rays.shape[1]
        d, Jt = _empty((n, m)), _empty((n, 6, m))
        _c.distances_jacobian(rays, X, cam, dist, geo, off_map, d, Jt)
    except (TypeError, AttributeError, IndexError):
        rays, X, cam, dist, geo = _f8(rays), _f8(X), _f8(cam), _real(dist), _f8(geo)
        n, m = _rows(X), rays.shape[1] if rays.ndim == 2 else 0
        d, Jt = _empty((n, m)), _empty((n, 6, m))
        _c.distances_jacobian(rays, X, cam, dist, geo, off_map, d, Jt)
    return d, Jt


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
    X = np.array(X0, dtype=np.float64, order="C")  # a copy, polished in place
    try:
        evals = _c.levenberg_marquardt(rays, X, lo, hi, cam, dist, geo, iterations, scale, prior_w, prior_mu,
                                       ladder, converged)
    except TypeError:
        evals = _c.levenberg_marquardt(_f8(rays), X, _f8(lo), _f8(hi), _f8(cam), _real(dist), _f8(geo),
                                       iterations, scale, _f8(prior_w), _f8(prior_mu), _f8(ladder),
                                       _f8(converged))
    return X, evals


def _cost(x, r, c2, prior_w, mu):
    """Cauchy cost of one pose's residuals ``r`` (m,) plus Gaussian priors (σ⁻² ``prior_w``)
    on Δtilt, Δroll and the height scale around ``mu`` (3,); dimensionless."""
    try:
        return _c._cost(x, r, c2, prior_w, mu)
    except TypeError:
        return _c._cost(_f8(x), _f8(r), c2, _f8(prior_w), _f8(mu))
