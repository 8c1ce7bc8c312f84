"""Equations (9)–(11) against brute-force sums."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.errors import MapmatchError, NoFeaturesError
from mapmatch.fitness import Fitness, search_matrix
from mapmatch.grid import MapGrid


def _grid(rng, rows=40, cols=60, cell=0.05):
    feats = rng.random((rows, cols)) < 0.03
    return MapGrid.from_features(feats, cell_m=cell, origin=(-1.0, -0.5))


def _brute(grid, p, R, r, c):
    """Σ p(i, j) w(r + i, c + j) / Σ p with −1 outside the grid: plain loops, no tricks."""
    rows, cols = grid.shape
    n = 0.0
    for i in range(-R, R + 1):
        for j in range(-R, R + 1):
            if p[i + R, j + R]:
                rr, cc = r + i, c + j
                inside = 0 <= rr < rows and 0 <= cc < cols
                n += grid.weights[rr, cc] if inside else grid.outside
    return n / p.sum()


def test_nearest_fitness_equals_brute_force_including_border():
    rng = np.random.default_rng(5)
    grid = _grid(rng)
    pts = rng.uniform(-0.6, 0.6, size=(150, 2))
    fit = Fitness(grid, pts, heading_deg=37.0, mode="nearest", radius_m=0.6)
    R = fit.matrix.radius_cells
    cells = [(0, 0), (39, 59), (20, 30), (5, 57), (38, 2)] + [tuple(rng.integers([0, 0], [40, 60])) for _ in range(15)]
    X = grid.cell_to_world(np.array([[c, r] for r, c in cells], float))
    f = fit(X)
    for k, (r, c) in enumerate(cells):
        assert f[k] == pytest.approx(_brute(grid, fit.matrix.p, R, r, c), abs=1e-6)


def test_max_cells_thins_p_evenly_and_scores_what_it_keeps():
    rng = np.random.default_rng(8)
    grid = _grid(rng)
    pts = rng.uniform(-0.6, 0.6, size=(150, 2))
    full = Fitness(grid, pts, heading_deg=37.0, radius_m=0.6)
    thin = Fitness(grid, pts, heading_deg=37.0, radius_m=0.6, max_cells=40)
    assert full.matrix.count > 40 and thin.matrix.count == 40
    kept = np.flatnonzero(thin.matrix.p)
    assert set(kept) <= set(np.flatnonzero(full.matrix.p))
    # evenly spread in row-major order: the first and last cells of p are kept
    assert kept[0] == np.flatnonzero(full.matrix.p)[0] and kept[-1] == np.flatnonzero(full.matrix.p)[-1]
    R = thin.matrix.radius_cells
    cells = [(0, 0), (39, 59), (20, 30), (7, 44)]
    X = grid.cell_to_world(np.array([[c, r] for r, c in cells], float))
    f = thin(X)
    for k, (r, c) in enumerate(cells):
        assert f[k] == pytest.approx(_brute(grid, thin.matrix.p, R, r, c), abs=1e-6)
    rows, cols = grid.shape
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    np.testing.assert_allclose(thin.dense().ravel(),
                               thin(grid.cell_to_world(np.column_stack([cc.ravel(), rr.ravel()]).astype(float))),
                               atol=1e-5)
    assert Fitness(grid, pts, heading_deg=37.0, radius_m=0.6, max_cells=10**6).matrix.count == full.matrix.count
    with pytest.raises(MapmatchError, match="max_cells"):
        Fitness(grid, pts, heading_deg=37.0, radius_m=0.6, max_cells=0)


def test_search_matrix_rotation_and_count():
    sm = search_matrix(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.5]]), cell_m=0.05, heading_deg=90.0,
                       radius_m=4.5)
    assert sm.p.shape == (181, 181) and sm.count == 2  # duplicates collapse into one cell
    # heading 90°: forward (1, 0) becomes +y → 20 cells up; left (0, 0.5) becomes −x → 10 cells left
    assert sm.p[90 + 20, 90] == 1 and sm.p[90, 90 - 10] == 1


def test_dense_equals_pointwise():
    rng = np.random.default_rng(2)
    grid = _grid(rng)
    fit = Fitness(grid, rng.uniform(-0.5, 0.5, size=(80, 2)), heading_deg=-20.0, radius_m=0.5)
    dense = fit.dense()
    rows, cols = grid.shape
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    X = grid.cell_to_world(np.column_stack([cc.ravel(), rr.ravel()]).astype(float))
    np.testing.assert_allclose(dense.ravel(), fit(X), atol=1e-5)


def test_linear_mode_at_cell_centres_equals_nearest_for_cell_aligned_points():
    rng = np.random.default_rng(9)
    grid = _grid(rng)
    pts = rng.integers(-8, 9, size=(60, 2)) * grid.cell_m  # on the cell lattice
    pts = np.unique(pts, axis=0)
    near = Fitness(grid, pts, heading_deg=0.0, mode="nearest", radius_m=1.0)
    lin = Fitness(grid, pts, heading_deg=0.0, mode="linear", radius_m=1.0)
    X = grid.cell_to_world(np.array([[10.0, 12.0], [30.0, 20.0], [55.0, 35.0]]))
    np.testing.assert_allclose(lin(X), near(X), atol=1e-5)


def test_linear_mode_interpolates_between_cells():
    feats = np.zeros((20, 20), bool)
    feats[:, 10] = True
    grid = MapGrid.from_features(feats, cell_m=1.0, origin=(0.0, 0.0))
    fit = Fitness(grid, np.array([[0.0, 0.0]]), heading_deg=0.0, mode="linear", radius_m=1.0)
    # halfway between the line column (w = 1) and the next (w = 0.9**4)
    assert fit(np.array([[11.0, 5.5]]))[0] == pytest.approx((1 + 0.9**4) / 2, abs=1e-6)


def test_free_heading_equals_fixed_heading():
    rng = np.random.default_rng(4)
    grid = _grid(rng)
    pts = rng.uniform(-0.5, 0.5, size=(40, 2))
    X = np.array([[0.2, 0.3], [1.1, 0.9], [-0.5, 0.4]])
    for h in (0.0, 33.0, -150.0):
        fixed = Fitness(grid, pts, heading_deg=h, mode="linear")(X)
        free = Fitness(grid, pts, heading_deg=None, mode="linear")(np.column_stack([X, np.full(3, h)]))
        np.testing.assert_allclose(free, fixed, atol=1e-6)


def test_scale_dimension_scales_offsets():
    rng = np.random.default_rng(4)
    grid = _grid(rng)
    pts = rng.uniform(-0.4, 0.4, size=(40, 2))
    X = np.array([[0.2, 0.3, 10.0, 1.25]])
    a = Fitness(grid, pts, heading_deg=None, mode="linear", scale=True)(X)
    b = Fitness(grid, pts * 1.25, heading_deg=10.0, mode="linear")(X[:, :2])
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_points_off_the_map_see_minus_one():
    feats = np.zeros((10, 10), bool)
    feats[5, 5] = True
    grid = MapGrid.from_features(feats, cell_m=1.0, origin=(0.0, 0.0))
    fit = Fitness(grid, np.array([[3.0, 0.0]]), heading_deg=0.0, mode="nearest", radius_m=4.0)
    assert fit(np.array([[8.5, 5.5]]))[0] == -1.0  # the point lands at x = 11.5, off the map


def test_no_points_in_range():
    grid = _grid(np.random.default_rng(0))
    with pytest.raises(NoFeaturesError, match="no feature point within"):
        Fitness(grid, np.array([[9.0, 9.0]]), heading_deg=0.0, radius_m=1.0)


def test_counts_evaluations():
    grid = _grid(np.random.default_rng(0))
    fit = Fitness(grid, np.array([[0.1, 0.0]]), heading_deg=0.0)
    fit(np.zeros((7, 2)))
    fit(np.zeros((3, 2)))
    assert fit.evaluations == 10
    assert math.isfinite(fit(np.zeros((1, 2)))[0])
