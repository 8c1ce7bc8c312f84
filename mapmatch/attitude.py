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
from .fitness import bilinear, bilinear_with_gradient
from .grid import MapGrid

__all__ = ["AttitudeFitness", "camera_rays", "padding_cells", "refine_least_squares", "tilt_sensitivity_m_per_deg"]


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

    def ground(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ground points ``gx, gy`` (each (n, m), metres) of the pixels under each pose, and validity."""
        X = np.atleast_2d(np.asarray(X, float))
        rays = self._rays(X)
        ox, oy, valid, _ = self._offsets(X, rays)
        return ox + X[:, 0:1], oy + X[:, 1:2], valid

    def _rays(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World-frame ray directions ``(rx, ry, rz)`` of the pixels under each pose, each (n, m)."""
        c = self.camera
        R = rotation_matrices(X[:, 2], c.tilt_deg + X[:, 3], c.roll_deg + X[:, 4])
        rays = R @ self._rays_ct  # (n, 3, m): one batched matmul (10× the written-out sums)
        return rays[:, 0], rays[:, 1], rays[:, 2]

    def _offsets(self, X: np.ndarray, rays) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Ground offsets from the camera ``(ox, oy)``, validity, and the ray length to the ground."""
        rx, ry, rz = rays
        down = -rz
        valid = down > 1e-6
        t = self.camera.height_m * X[:, 5:6] / np.where(valid, down, 1.0)
        ox, oy = rx * t, ry * t
        valid &= ox * ox + oy * oy <= self.max_range_m**2
        return ox, oy, valid, t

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
        d, Jt = self._distances_with_jacobian_t(X, off_map_m=off_map_m)
        return d, Jt.transpose(0, 2, 1)

    def _distances_with_jacobian_t(self, X: np.ndarray, *, off_map_m: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`distances_with_jacobian` with the Jacobian laid out (n, 6, m): each
        derivative is one contiguous row, as the normal equations read it."""
        X = np.atleast_2d(np.asarray(X, float))
        rays = self._rays(X)
        rx, ry, rz = rays
        ox, oy, valid, t = self._offsets(X, rays)
        d, dc, dr = bilinear_with_gradient(self.grid.distance_padded(self._pad),
                                           self._cells(ox + X[:, 0:1], oy + X[:, 1:2]))
        inv_cell = np.where(valid, 1.0 / self.grid.cell_m, 0.0)
        gx, gy = dc * inv_cell, dr * inv_cell  # ∂d/∂(world x, y), per metre
        deg = math.pi / 180.0
        h = np.radians(X[:, 2:3])
        a = np.radians(self.camera.tilt_deg + X[:, 3:4])
        ch, sh, ca, sa = np.cos(h), np.sin(h), np.cos(a), np.sin(a)
        # a ray turning by (dx, dy, dz) moves its ground point by t · (dx, dy) + t · ray_xy · dz / down:
        # ∂d = tx · dx + ty · dy + tz · dz with these three shared factors
        tg = t * deg
        tx, ty = gx * tg, gy * tg
        tz = (tx * rx + ty * ry) / np.where(valid, -rz, 1.0)
        Jt = np.empty((len(X), 6, d.shape[1]))
        Jt[:, 0], Jt[:, 1] = gx, gy
        Jt[:, 2] = (gy * ox - gx * oy) * deg  # u = z: the offset turns in the ground plane
        # tilt: u = (−sin h, cos h, 0), the camera's pitch axis; ∂ray = u × ray
        Jt[:, 3] = tx * (ch * rz) + ty * (sh * rz) - tz * (sh * ry + ch * rx)
        # roll: u = (cos h cos a, sin h cos a, −sin a), the optical axis
        cc, sc = ch * ca, sh * ca
        Jt[:, 4] = tx * (sc * rz + sa * ry) - ty * (sa * rx + cc * rz) + tz * (cc * ry - sc * rx)
        Jt[:, 5] = (gx * ox + gy * oy) / X[:, 5:6]
        return np.where(valid, d, off_map_m), Jt

    def _cells(self, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """Continuous (col, row) of world points in the padded rasters, shape (..., 2)."""
        cell, (x0, y0) = self.grid.cell_m, self.grid.origin
        return np.stack([(gx - x0) / cell - 0.5 + self._pad, (gy - y0) / cell - 0.5 + self._pad], axis=-1)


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
    a pattern search approaches in many. Several start poses are polished together, in
    one batched re-projection per step.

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
        1-σ priors of Δtilt (°), Δroll (°) and the height scale around (0, 0, 1).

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
        x, n = _levenberg_marquardt(fit, x, lo, hi, iterations, float(scale), attitude_sigma)
        evals += n
    return x.reshape(x0.shape), evals


class _CauchyProblem:
    """Cost, residuals and normal equations of the polish at one loss scale."""

    def __init__(self, fit: AttitudeFitness, scale_m: float, attitude_sigma: tuple[float, float, float]) -> None:
        self.fit, self.scale_m, self.c2 = fit, scale_m, scale_m**2
        self.prior_mu = np.array([0.0, 0.0, 1.0])
        self.prior_w = 1.0 / np.asarray(attitude_sigma, float) ** 2

    def residuals(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # off the map: a constant, no pull
        return self.fit._distances_with_jacobian_t(X, off_map_m=10.0 * self.scale_m)

    def costs(self, R: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Cost of each pose (rows of ``X``) with its residuals (rows of ``R``); both terms
        dimensionless: residuals in units of the loss scale, priors in σ."""
        prior = 0.5 * (self.prior_w * (X[..., 3:] - self.prior_mu) ** 2).sum(axis=-1)
        return 0.5 * np.log1p(R * R / self.c2).sum(axis=-1) + prior

    def normal_equations(self, x: np.ndarray, r: np.ndarray, Jt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """IRLS normal matrix (k, 6, 6) and gradient (k, 6) of the Cauchy loss plus priors,
        from residuals (k, m) and the Jacobian laid out (k, 6, m)."""
        w = 1.0 / (1.0 + r * r / self.c2) / self.c2  # IRLS weights, per m²
        Jw = Jt * w[:, None, :]
        A = Jw @ Jt.transpose(0, 2, 1)
        g = (Jw @ r[..., None])[..., 0]
        A[:, 3:, 3:] += np.diag(self.prior_w)
        g[:, 3:] += self.prior_w * (x[:, 3:] - self.prior_mu)
        return A, g


def _levenberg_marquardt(fit: AttitudeFitness, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, iterations: int,
                         scale_m: float, attitude_sigma: tuple[float, float, float]) -> tuple[np.ndarray, int]:
    """Levenberg–Marquardt on the Cauchy loss at one scale, for k poses (k, 6) at once."""
    prob = _CauchyProblem(fit, scale_m, attitude_sigma)
    x = x.copy()
    r, J = prob.residuals(x)
    f = prob.costs(r, x)
    lam = np.full(len(x), 1e-3)
    active = np.ones(len(x), bool)
    evals = len(x)
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        A, g = prob.normal_equations(x[idx], r[idx], J[idx])
        # the damping values are tried at once: one batched re-projection, not a retry loop
        lams = lam[idx, None] * _LADDER[None, :]  # (k, L)
        D = np.einsum("kii->ki", A) + 1e-12
        M = A[:, None] + lams[..., None, None] * (D[:, None, :, None] * np.eye(6))
        steps = np.linalg.solve(M, -np.broadcast_to(g[:, None, :, None], (*lams.shape, 6, 1)))[..., 0]
        Xn = np.clip(x[idx, None] + steps, lo[idx, None], hi[idx, None])  # (k, L, 6)
        Rn, Jn = prob.residuals(Xn.reshape(-1, 6))
        evals += Rn.shape[0]
        Rn, Jn = Rn.reshape(*Xn.shape[:2], -1), Jn.reshape(*Xn.shape[:2], 6, -1)
        fn = prob.costs(Rn, Xn)
        k = np.argmin(fn, axis=1)
        rows = np.arange(len(idx))
        better = fn[rows, k] < f[idx]
        converged = np.all(np.abs(Xn[rows, k] - x[idx]) < _CONVERGED, axis=1)
        up = idx[better]
        x[up], r[up], J[up], f[up] = Xn[rows, k][better], Rn[rows, k][better], Jn[rows, k][better], fn[rows, k][better]
        lam[up] = np.clip(lams[rows, k][better], 1e-5, 1e3)
        active[idx[~better | converged]] = False
    return x, evals
