"""The compiled polish loops against the same arithmetic written with the camera model and numpy."""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch.attitude import AttitudeFitness
from mapmatch.camera import Camera
from mapmatch.fitness import bilinear
from mapmatch.grid import MapGrid
from mapmatch_soccer_field.field import field_model
from mapmatch_soccer_field.mapsource import FieldMap
from mapmatch_soccer_field.plugin import DEFAULT_CAMERA

CAM = Camera.from_dict(DEFAULT_CAMERA)


@pytest.fixture(scope="module")
def grid() -> MapGrid:
    return FieldMap(field_model("spl"), search_margin_m=0.3).at_resolution(0.02).grid()


@pytest.fixture(scope="module")
def pixels() -> np.ndarray:
    rng = np.random.default_rng(3)
    return np.column_stack([rng.uniform(0, 639, 300), rng.uniform(150, 479, 300)])  # most below the horizon


POSES = np.array([[1.2, -0.8, 35.0, 0.6, -0.4, 1.01],
                  [-2.9, 1.4, -120.0, -1.5, 2.0, 0.97],
                  [4.8, 3.6, 170.0, 0.0, 0.0, 1.0],
                  [9.0, -6.0, 10.0, -25.0, 0.0, 1.0]])  # off the field, tilted above the horizon


def _reference(grid: MapGrid, raster: np.ndarray, pad: int, uv: np.ndarray, pose: np.ndarray, max_range: float):
    """Bilinear ``raster`` at the ground points of ``uv`` under ``pose``, via Camera, and validity."""
    x, y, h, dt, dr, s = pose
    cam = CAM.with_(tilt_deg=CAM.tilt_deg + dt, roll_deg=CAM.roll_deg + dr, height_m=CAM.height_m * s)
    g, valid = cam.pixels_to_ground(uv, heading_deg=h, max_range_m=max_range)
    g = np.nan_to_num(g) + [x, y]
    q = np.column_stack([(g[:, 0] - grid.origin[0]) / grid.cell_m - 0.5 + pad,
                         (g[:, 1] - grid.origin[1]) / grid.cell_m - 0.5 + pad])
    return bilinear(raster, q).astype(float), valid


def test_eq11_of_full_poses_matches_the_camera_model(grid, pixels):
    fit = AttitudeFitness(grid, CAM, pixels, max_range_m=5.0)
    got = fit(POSES)
    for pose, value in zip(POSES, got):
        v, valid = _reference(grid, grid.padded(fit._pad), fit._pad, pixels, pose, 5.0)
        assert value == pytest.approx(np.where(valid, v, grid.outside).mean(), abs=1e-5)
    assert got[-1] == pytest.approx(grid.outside)  # every ray above the horizon: all outside
    weights = np.linspace(1.0, 2.0, len(pixels))
    weighted = AttitudeFitness(grid, CAM, pixels, max_range_m=5.0, point_weights=weights)(POSES[:1])[0]
    v, valid = _reference(grid, grid.padded(fit._pad), fit._pad, pixels, POSES[0], 5.0)
    assert weighted == pytest.approx(np.sum(np.where(valid, v, grid.outside) * weights) / weights.sum(), abs=1e-5)


def test_distances_match_the_camera_model(grid, pixels):
    fit = AttitudeFitness(grid, CAM, pixels, max_range_m=5.0)
    d = fit.distances(POSES, off_map_m=0.7)
    assert d.shape == (len(POSES), len(pixels))
    for pose, row in zip(POSES, d):
        v, valid = _reference(grid, fit.distance_field, fit._pad, pixels, pose, 5.0)
        assert valid.any() or pose[3] < -20
        np.testing.assert_allclose(row, np.where(valid, v, 0.7), atol=1e-5)


def test_wild_poses_read_inside_the_rasters(grid, pixels):
    fit = AttitudeFitness(grid, CAM, pixels, max_range_m=5.0)
    wild = np.array([[1e9, -1e9, 0.0, 0.0, 0.0, 1.0], [np.nan, 0.0, 0.0, 0.0, 0.0, 1.0],
                     [0.0, 0.0, np.inf, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0, 0.0, 1e6]])
    assert fit(wild).shape == (4,)
    d, J = fit.distances_with_jacobian(wild, off_map_m=0.7)
    assert d.shape == (4, len(pixels)) and J.shape == (4, len(pixels), 6)
