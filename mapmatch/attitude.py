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

__all__ = ["AttitudeFitness", "tilt_sensitivity_m_per_deg"]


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
        self._pad = int(math.ceil(max_range_m / grid.cell_m)) + 2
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
        cell, (x0, y0) = self.grid.cell_m, self.grid.origin
        q = np.stack([(gx - x0) / cell - 0.5 + self._pad, (gy - y0) / cell - 0.5 + self._pad], axis=-1)
        vals = np.where(valid, bilinear(self._w, q), self.grid.outside).astype(np.float64)
        return vals.mean(axis=1) if self._pw is None else vals @ self._pw
