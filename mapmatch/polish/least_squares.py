"""Robust Gauss–Newton (Levenberg–Marquardt) polish of full poses on the pixels' distances to
the map's centre lines."""

from __future__ import annotations

import numpy as np

from . import _kernels as kernels
from .attitude import AttitudeFitness

__all__ = ["refine_least_squares"]

# damping factors tried at once, × the current λ (up to 10³ × λ: near a gradient step)
_LADDER = 10.0 ** np.array([-1.0, 1.0, 3.0])


# a step smaller than this in every axis (m, m, °, °, °, scale) ends the iterations
_CONVERGED = np.array([0.001, 0.001, 0.015, 0.01, 0.01, 0.0003])


def refine_least_squares(
    fit: AttitudeFitness,
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    iterations: int = 10,
    scale_m: float | tuple[float, ...] = 0.04,
    attitude_sigma: tuple[float, float, float] = (1.5, 1.5, 0.03),
    attitude_mean: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, int]:
    """Polish full poses by robust Gauss–Newton on the points' distances to the map lines.

    Each feature pixel is re-projected under the pose ``(x, y, heading, Δtilt, Δroll,
    height scale)``; its residual is the distance (metres, bilinear on the map's distance
    field) from its ground point to the nearest feature cell, and its exact Jacobian
    comes with it (:meth:`AttitudeFitness.distances_with_jacobian`). Levenberg–Marquardt
    steps minimise the Cauchy loss of those residuals (scale ``scale_m``: points a robot
    or a misdetection put far from any line barely pull) plus Gaussian priors on the
    attitude corrections. Where eq. (11) only says "on a line or not", the distances say
    by how much and in which direction, so a few steps reach the centre of the basin that
    a pattern search approaches in many. Each start pose is polished on its own, in a
    compiled loop (the C kernel).

    Parameters
    ----------
    fit : AttitudeFitness
        The pixels, camera and map (its grid's distance field is used).
    x0 : ndarray, shape (6,) or (k, 6)
        Start pose(s).
    lo, hi : ndarray, shape (6,) or (k, 6)
        Box each pose stays in.
    iterations : int, keyword-only
        Largest number of steps per scale.
    scale_m : float or tuple of float, keyword-only
        Scale of the Cauchy loss, metres; a decreasing sequence runs ``iterations`` steps
        at each (graduated: a wide loss first pulls in a pose a few degrees off, then the
        narrow one ignores the outliers).
    attitude_sigma : (float, float, float), keyword-only
        1-σ priors of Δtilt (°), Δroll (°) and the height scale around
        ``(*attitude_mean, 1)``.
    attitude_mean : (float, float), keyword-only
        Centre ``(Δtilt, Δroll)`` of the attitude priors, degrees: ``(0, 0)`` for the
        nominal camera, an attitude sensor's reading when there is one.

    Returns
    -------
    pose : ndarray, shape of ``x0``
    evaluations : int
        Poses re-projected (each costs one fitness evaluation's work).
    """
    x0 = np.asarray(x0, float)
    x = np.atleast_2d(x0)
    lo, hi = np.broadcast_to(lo, x.shape), np.broadcast_to(hi, x.shape)
    x = np.clip(x, lo, hi)
    evals = 0
    for scale in np.atleast_1d(np.asarray(scale_m, float)):
        x, n = _levenberg_marquardt(fit, x, lo, hi, iterations, float(scale), attitude_sigma, attitude_mean)
        evals += n
    return x.reshape(x0.shape), evals


def _levenberg_marquardt(fit: AttitudeFitness, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, iterations: int,
                         scale_m: float, attitude_sigma: tuple[float, float, float],
                         attitude_mean: tuple[float, float]) -> tuple[np.ndarray, int]:
    """Levenberg–Marquardt on the Cauchy loss at one scale, for k poses (k, 6) (compiled)."""
    prior_w = 1.0 / np.asarray(attitude_sigma, float) ** 2
    mu = np.array([float(attitude_mean[0]), float(attitude_mean[1]), 1.0])
    return kernels.levenberg_marquardt(fit._rays_ct, np.ascontiguousarray(x, float), np.ascontiguousarray(lo, float),
                                       np.ascontiguousarray(hi, float), fit._cam, fit.distance_field, fit._geo,
                                       int(iterations), float(scale_m), prior_w, mu, _LADDER, _CONVERGED)
