"""Fitness of full poses that also correct the camera's attitude and height.

A humanoid's head camera does not sit exactly at the height and tilt its ``camera.json``
says: it sways as the robot walks. Far points move a lot under a degree of tilt
(``∂d/∂tilt = (h² + d²)/h`` metres per radian), so the final polish re-projects the
feature *pixels* under small tilt / roll / height corrections and scores each full pose
with the sub-cell (bilinear) equation (11).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import kernels
from .camera import Camera
from .errors import MapmatchError, NoFeaturesError
from .grid import MapGrid

__all__ = ["AttitudeFitness", "attitude_reading", "camera_rays", "padding_cells", "refine_least_squares", "tilt_sensitivity_m_per_deg"]


def camera_rays(camera: Camera, uv: np.ndarray) -> np.ndarray:
    """Camera-frame directions (x right, y down, z forward = 1) of pixels, shape (3, m)."""
    n = camera.undistort_pixels(uv)
    return np.vstack([n.T, np.ones(len(n))])


def padding_cells(grid: MapGrid, max_range_m: float) -> int:
    """Cells of padding an :class:`AttitudeFitness` with this reach uses on ``grid``."""
    return int(math.ceil(max_range_m / grid.cell_m)) + 2


def tilt_sensitivity_m_per_deg(points: np.ndarray, height_m: float) -> np.ndarray:
    """Ground displacement of points per degree of tilt error, metres, shape (m,)."""
    p = np.asarray(points, float).reshape(-1, 2)
    d2 = p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1]  # not .sum(axis=1): 10× slower on two columns
    return (height_m**2 + d2) / height_m * (math.pi / 180.0)


class AttitudeFitness:
    """Equation (11) of poses ``(x, y, heading, Δtilt, Δroll, height scale)``.

    Parameters
    ----------
    grid : MapGrid
        The map.
    camera : Camera
        The nominal camera (tilt, roll and height are corrected relative to it).
    uv : ndarray, shape (m, 2)
        Feature pixels.
    max_range_m : float, keyword-only
        Re-projected points farther than this count as off the map (they are what a wrong
        attitude throws towards the horizon).
    point_weights : ndarray, shape (m,), optional, keyword-only
        Per-point weights.
    """

    dims = 6

    def __init__(self, grid: MapGrid, camera: Camera, uv: np.ndarray, *, max_range_m: float = 6.0,
                 point_weights: np.ndarray | None = None) -> None:
        uv = np.asarray(uv, float).reshape(-1, 2)
        if len(uv) == 0:
            raise NoFeaturesError("no feature pixel to re-project")
        self._rays_ct = camera_rays(camera, uv)
        self.grid, self.camera = grid, camera
        self.max_range_m = max_range_m
        self._pad = padding_cells(grid, max_range_m)
        self._w = grid.padded(self._pad)
        self._pw = None if point_weights is None else np.asarray(point_weights, float) / np.sum(point_weights)
        self.n_points = len(uv)
        self.evaluations = 0
        # what the compiled loops (:mod:`mapmatch.kernels`) take: camera and grid as numbers
        self._cam = np.array([camera.tilt_deg, camera.roll_deg, camera.height_m, max_range_m], float)
        self._geo = np.array([*grid.origin, grid.cell_m, self._pad], float)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Fitness of poses, shape (n, 6) → (n,), in [−1, 1]."""
        X = _poses(X)
        self.evaluations += len(X)
        weights = np.empty(0) if self._pw is None else self._pw
        return kernels.attitude_scores(self._rays_ct, X, self._cam, self._w, self._geo, float(self.grid.outside),
                                       weights)

    def distances(self, X: np.ndarray, *, off_map_m: float) -> np.ndarray:
        """Distance of each pixel's ground point from the map's nearest centre-line cell.

        Parameters
        ----------
        X : ndarray, shape (n, 6)
            Poses.
        off_map_m : float, keyword-only
            Value for points whose ray misses the ground or reaches beyond range.

        Returns
        -------
        ndarray, shape (n, m)
            Metres (bilinear on :meth:`~mapmatch.grid.MapGrid.distance_padded`).
        """
        return self.distances_with_jacobian(X, off_map_m=off_map_m)[0]

    def distances_with_jacobian(self, X: np.ndarray, *, off_map_m: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`distances` and their exact derivatives with respect to the pose.

        The ray of a pixel turns about a world axis ``u`` when an angle of the pose
        changes (``∂ray = u × ray``: ``u`` is z for the heading, the camera's pitch axis for
        the tilt, its optical axis for the roll); its ground point moves by
        ``t · (∂ray_xy + ray_xy · ∂ray_z / down)``; the height scale stretches the offset.
        The distance field's gradient is that of its bilinear interpolant.

        Parameters
        ----------
        X : ndarray, shape (n, 6)
            Poses.
        off_map_m : float, keyword-only
            Value for points whose ray misses the ground or reaches beyond range (their
            derivatives are 0).

        Returns
        -------
        d : ndarray, shape (n, m)
            Metres.
        J : ndarray, shape (n, m, 6)
            ``∂d/∂pose``: per metre (x, y), per degree (heading, Δtilt, Δroll), per unit
            height scale.
        """
        d, Jt = kernels.distances_jacobian(self._rays_ct, _poses(X), self._cam, self.distance_field, self._geo,
                                           float(off_map_m))
        return d, Jt.transpose(0, 2, 1)

    @property
    def distance_field(self) -> np.ndarray:
        """The grid's padded distance field the polish reads, metres (float32, read-only)."""
        return self.grid.distance_padded(self._pad)


def attitude_reading(attitude_deg: Any, sigma_deg: Any) -> tuple[float, float, float] | None:
    """An attitude sensor's ``(tilt_deg, roll_deg)`` and its 1-σ as one checked triple.

    Parameters
    ----------
    attitude_deg : (float, float) or None
        The camera's tilt and roll (``camera.json``'s convention), degrees.
    sigma_deg : float
        The reading's 1-σ error, degrees, in [0.001, 90].

    Returns
    -------
    (tilt_deg, roll_deg, sigma_deg) or None
        None when ``attitude_deg`` is None.

    Raises
    ------
    MapmatchError
        When the reading is not two numbers of degrees within ±180 or the σ is outside
        [0.001, 90].
    """
    if attitude_deg is None:
        return None
    try:
        t, r = (float(v) for v in attitude_deg)
        sig = float(sigma_deg)
    except (TypeError, ValueError):
        raise MapmatchError(f"attitude_deg must be (tilt_deg, roll_deg) and attitude_sigma_deg a number, "
                            f"got {attitude_deg!r} and {sigma_deg!r}") from None
    if not (math.isfinite(t) and math.isfinite(r) and abs(t) <= 180.0 and abs(r) <= 180.0):
        raise MapmatchError(f"attitude_deg must be two finite numbers of degrees within ±180, got {attitude_deg!r}")
    # below a thousandth of a degree the prior's weight overflows; above 90° it says nothing
    if not (math.isfinite(sig) and _MIN_SIGMA_DEG <= sig <= 90.0):
        raise MapmatchError(f"attitude_sigma_deg must be a number of degrees in [0.001, 90], got {sigma_deg!r}")
    return t, r, sig


_MIN_SIGMA_DEG = 1e-3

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
    compiled loop (:func:`mapmatch.kernels.levenberg_marquardt`).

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


def _poses(X: np.ndarray) -> np.ndarray:
    """Poses as a C-contiguous float64 array of shape (n, 6)."""
    return np.ascontiguousarray(np.atleast_2d(np.asarray(X, float)))
