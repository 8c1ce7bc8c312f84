"""Fitness of full poses that also correct the camera's attitude and height.

A humanoid's head camera does not sit exactly at the height and tilt its ``camera.json``
says: it sways as the robot walks. Far points move a lot under a degree of tilt
(``∂d/∂tilt = (h² + d²)/h`` metres per radian), so the final polish re-projects the
feature *pixels* under small tilt / roll / height corrections and scores each full pose
with the sub-cell (bilinear) equation (11).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from ..errors import MapError, NoFeaturesError
from ..geometry import Camera
from ..grid import MapGrid
from . import _kernels as kernels

__all__ = ["AttitudeFitness", "camera_rays", "padding_cells", "tilt_sensitivity_m_per_deg"]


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
    pad : int or None, keyword-only
        Cells of padding of the rasters read (None: :func:`padding_cells`, enough for every
        point within range). Points beyond a smaller padding read its border: the
        ``outside`` weight, and the distance there.
    distance : ndarray, shape (rows + 2·pad, cols + 2·pad), optional, keyword-only
        The distance field (metres, padded by ``pad``) the polish reads instead of the
        grid's centre-line distances (:meth:`~mapmatch.grid.MapGrid.distance_padded`): e.g.
        the distance to thin edges that need no skeleton.
    """

    dims = 6

    def __init__(self, grid: MapGrid, camera: Camera, uv: np.ndarray, *, max_range_m: float = 6.0,
                 point_weights: np.ndarray | None = None, pad: int | None = None,
                 distance: np.ndarray | None = None) -> None:
        uv = np.asarray(uv, float).reshape(-1, 2)
        if len(uv) == 0:
            raise NoFeaturesError("no feature pixel to re-project")
        self._rays_ct = camera_rays(camera, uv)
        self.grid, self.camera = grid, camera
        self.max_range_m = max_range_m
        self._pad = padding_cells(grid, max_range_m) if pad is None else int(pad)
        if distance is not None:
            want = (grid.weights.shape[0] + 2 * self._pad, grid.weights.shape[1] + 2 * self._pad)
            if np.shape(distance) != want:
                raise MapError(f"distance field of shape {np.shape(distance)}, expected {want} (pad {self._pad})")
        self._distance = distance
        self._w = grid.padded(self._pad)
        self._pw = None if point_weights is None else np.asarray(point_weights, float) / np.sum(point_weights)
        self.n_points = len(uv)
        self.evaluations = 0
        # what the C kernels take: camera and grid as numbers
        self._cam = np.array([*camera.attitude_deg, camera.height_m, max_range_m], float)
        self._geo = np.array([*grid.origin, grid.cell_m, self._pad], float)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Fitness of poses, shape (n, 6) → (n,), in [−1, 1]."""
        X = _poses(X)
        self.evaluations += len(X)
        weights = np.empty(0) if self._pw is None else self._pw
        return kernels.attitude_scores(self._rays_ct, X, self._cam, self._w, self._geo, float(self.grid.outside),
                                       weights)

    def focal_scaled(self, scale: float) -> "AttitudeFitness":
        """The same pixels seen by a camera whose ``fx`` and ``fy`` are ``scale`` times the
        nominal camera's (its rays' slopes divided by ``scale``); its own evaluation count."""
        if not (math.isfinite(scale) and scale > 0):
            raise MapError(f"focal scale must be a positive number, got {scale!r}")
        other = copy.copy(self)
        rays = self._rays_ct.copy()
        rays[:2] /= scale
        other._rays_ct = np.ascontiguousarray(rays)
        other.evaluations = 0
        return other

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
        """The padded distance field the polish reads, metres (float32, read-only): the one
        given, else the grid's."""
        if self._distance is not None:
            return self._distance
        return self.grid.distance_padded(self._pad)


def _poses(X: np.ndarray) -> np.ndarray:
    """Poses as a C-contiguous float64 array of shape (n, 6)."""
    return np.ascontiguousarray(np.atleast_2d(np.asarray(X, float)))
