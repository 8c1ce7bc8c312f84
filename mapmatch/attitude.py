"""Fitness of full poses that also correct the camera's attitude and height.

A humanoid's head camera does not sit exactly at the height and tilt its ``camera.json``
says: it sways as the robot walks. Far points move a lot under a degree of tilt
(``∂d/∂tilt = (h² + d²)/h`` metres per radian), so the final polish re-projects the
feature *pixels* under small tilt / roll / height corrections and scores each full pose
with the sub-cell (bilinear) equation (11).
"""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera, rotation_matrices
from .errors import NoFeaturesError
from .fitness import bilinear
from .grid import MapGrid

__all__ = ["AttitudeFitness", "padding_cells", "refine_least_squares", "tilt_sensitivity_m_per_deg"]


def padding_cells(grid: MapGrid, max_range_m: float) -> int:
    """Cells of padding an :class:`AttitudeFitness` with this reach uses on ``grid``."""
    return int(math.ceil(max_range_m / grid.cell_m)) + 2


def tilt_sensitivity_m_per_deg(points: np.ndarray, height_m: float) -> np.ndarray:
    """Ground displacement of points per degree of tilt error, metres, shape (m,)."""
    d2 = (np.asarray(points, float) ** 2).sum(axis=1)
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
        n = camera.undistort_pixels(uv)
        self._rays_c = np.column_stack([n, np.ones(len(n))])  # camera-frame ray directions
        self.grid, self.camera = grid, camera
        self.max_range_m = max_range_m
        self._pad = padding_cells(grid, max_range_m)
        self._w = grid.padded(self._pad)
        self._pw = None if point_weights is None else np.asarray(point_weights, float) / np.sum(point_weights)
        self.n_points = len(uv)
        self.evaluations = 0

    def ground(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ground points ``gx, gy`` (each (n, m), metres) of the pixels under each pose, and validity."""
        X = np.atleast_2d(np.asarray(X, float))
        c = self.camera
        R = rotation_matrices(X[:, 2], c.tilt_deg + X[:, 3], c.roll_deg + X[:, 4])
        # rays = R · rc for every pose and pixel, written out: (n, m) multiply-adds beat
        # einsum / BLAS at these sizes
        rc = self._rays_c
        rx, ry, rz = ((R[:, i, 0:1] * rc[:, 0] + R[:, i, 1:2] * rc[:, 1] + R[:, i, 2:3] * rc[:, 2]) for i in range(3))
        down = -rz
        valid = down > 1e-6
        t = c.height_m * X[:, 5:6] / np.where(valid, down, 1.0)
        gx, gy = rx * t, ry * t
        valid &= gx * gx + gy * gy <= self.max_range_m**2
        return gx + X[:, 0:1], gy + X[:, 1:2], valid

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Fitness of poses, shape (n, 6) → (n,), in [−1, 1]."""
        X = np.atleast_2d(np.asarray(X, float))
        self.evaluations += len(X)
        gx, gy, valid = self.ground(X)
        vals = np.where(valid, bilinear(self._w, self._cells(gx, gy)), self.grid.outside).astype(np.float64)
        return vals.mean(axis=1) if self._pw is None else vals @ self._pw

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
        gx, gy, valid = self.ground(np.atleast_2d(np.asarray(X, float)))
        d = bilinear(self.grid.distance_padded(self._pad), self._cells(gx, gy)).astype(np.float64)
        return np.where(valid, d, off_map_m)

    def _cells(self, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """Continuous (col, row) of world points in the padded rasters, shape (..., 2)."""
        cell, (x0, y0) = self.grid.cell_m, self.grid.origin
        return np.stack([(gx - x0) / cell - 0.5 + self._pad, (gy - y0) / cell - 0.5 + self._pad], axis=-1)


# finite-difference steps of (x m, y m, heading °, Δtilt °, Δroll °, height scale)
_EPS = np.array([0.003, 0.003, 0.05, 0.03, 0.03, 0.001])


def refine_least_squares(
    fit: AttitudeFitness,
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    iterations: int = 10,
    scale_m: float | tuple[float, ...] = 0.04,
    attitude_sigma: tuple[float, float, float] = (1.5, 1.5, 0.03),
) -> tuple[np.ndarray, int]:
    """Polish a full pose by robust Gauss–Newton on the points' distances to the map lines.

    Each feature pixel is re-projected under the pose ``(x, y, heading, Δtilt, Δroll,
    height scale)``; its residual is the distance (metres, bilinear on the map's distance
    field) from its ground point to the nearest feature cell. Levenberg–Marquardt steps
    minimise the Cauchy loss of those residuals (scale ``scale_m``: points a robot or a
    misdetection put far from any line barely pull) plus Gaussian priors on the attitude
    corrections. Where eq. (11) only says "on a line or not", the distances say by how much
    and in which direction, so a few steps reach the centre of the basin that the pattern
    search approaches in many.

    Parameters
    ----------
    fit : AttitudeFitness
        The pixels, camera and map (its grid's distance field is used).
    x0 : ndarray, shape (6,)
        Start pose.
    lo, hi : ndarray, shape (6,)
        Box the pose stays in.
    iterations : int, keyword-only
        Largest number of accepted or rejected steps.
    scale_m : float or tuple of float, keyword-only
        Scale of the Cauchy loss, metres; a decreasing sequence runs ``iterations`` steps
        at each (graduated: a wide loss first pulls in a pose a few degrees off, then the
        narrow one ignores the outliers).
    attitude_sigma : (float, float, float), keyword-only
        1-σ priors of Δtilt (°), Δroll (°) and the height scale around (0, 0, 1).

    Returns
    -------
    pose : ndarray, shape (6,)
    evaluations : int
        Poses re-projected (each costs one fitness evaluation's work).
    """
    x = np.clip(np.asarray(x0, float), lo, hi)
    evals = 0
    for scale in np.atleast_1d(np.asarray(scale_m, float)):
        x, n = _gauss_newton(fit, x, lo, hi, iterations, float(scale), attitude_sigma)
        evals += n
    return x, evals


def _gauss_newton(fit: AttitudeFitness, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, iterations: int,
                  scale_m: float, attitude_sigma: tuple[float, float, float]) -> tuple[np.ndarray, int]:
    """Levenberg–Marquardt on the Cauchy loss at one scale (see :func:`refine_least_squares`)."""
    prior_mu = np.array([0.0, 0.0, 1.0])
    prior_w = 1.0 / np.asarray(attitude_sigma, float) ** 2
    c2 = scale_m**2

    def residuals(X: np.ndarray) -> np.ndarray:
        return fit.distances(X, off_map_m=10.0 * scale_m)  # off the map: a constant, no pull

    def costs(R: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Cost of each pose (rows of ``X``) with its residuals (rows of ``R``); both terms
        dimensionless: residuals in units of the loss scale, priors in σ."""
        return 0.5 * np.log1p(R * R / c2).sum(axis=1) + 0.5 * (prior_w * (X[:, 3:] - prior_mu) ** 2).sum(axis=1)

    r = residuals(x[None, :])[0]
    f = float(costs(r[None, :], x[None, :])[0])
    lam, evals = 1e-3, 1
    for _ in range(iterations):
        X = np.repeat(x[None, :], 6, axis=0) + np.diag(_EPS)
        J = (residuals(X) - r[None, :]).T / _EPS  # (m, 6)
        evals += 6
        w = 1.0 / (1.0 + r * r / c2) / c2  # IRLS weights of the Cauchy loss, per m²
        A = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        A[3:, 3:] += np.diag(prior_w)
        g[3:] += prior_w * (x[3:] - prior_mu)
        # damping values tried at once (one batched re-projection instead of a retry loop)
        lams = lam * 10.0 ** np.arange(-1, 6)  # up to 10⁵ × λ: a near gradient step
        D = np.diag(np.diag(A) + 1e-12)
        steps = np.linalg.solve(A[None] + lams[:, None, None] * D[None], -g[None, :, None])[..., 0]
        Xn = np.clip(x[None, :] + steps, lo, hi)
        Rn = residuals(Xn)
        evals += len(Xn)
        fn = costs(Rn, Xn)
        k = int(np.argmin(fn))
        if fn[k] >= f:
            break
        # converged when the step is below a third of the difference steps in every axis
        converged = bool(np.all(np.abs(Xn[k] - x) < 0.3 * _EPS))
        x, r, f, lam = Xn[k], Rn[k], float(fn[k]), float(np.clip(lams[k], 1e-5, 1e3))
        if converged:
            break
    return x, evals
