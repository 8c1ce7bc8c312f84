"""The least-squares attitude polish and the tracking position prior."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.polish import AttitudeFitness, refine_least_squares
from mapmatch.geometry import Camera
from mapmatch.grid import MapGrid
from mapmatch.fitness import PositionPrior
from mapmatch_soccer_field.field import field_model
from mapmatch_soccer_field.mapsource import FieldMap
from mapmatch_soccer_field.plugin import DEFAULT_CAMERA
from mapmatch_soccer_field.sim import visible_line_points

CAM = Camera.from_dict(DEFAULT_CAMERA)
FIELD = field_model("spl")


@pytest.fixture(scope="module")
def fine_grid() -> MapGrid:
    return FieldMap(FIELD, search_margin_m=0.3).at_resolution(0.01).grid()


def _pixels(pose, *, tilt=0.0, roll=0.0, height_scale=1.0):
    """Pixels of the line points a camera at ``pose`` with this attitude error sees."""
    x, y, h = pose
    actual = CAM.with_(tilt_deg=CAM.tilt_deg + tilt, roll_deg=CAM.roll_deg + roll,
                       height_m=CAM.height_m * height_scale)
    local = visible_line_points(FIELD, actual, x=x, y=y, heading_deg=h, spacing_m=0.03, max_range_m=4.0)
    uv, _ = actual.project(local)  # ground points in the camera's ground frame: pose (0, 0, 0)
    return uv


@pytest.mark.parametrize("pose, tilt, roll, scale", [
    ((1.2, -0.8, 35.0), 0.6, -0.4, 1.005),
    ((-2.9, 1.4, -120.0), -0.7, 0.3, 0.995),
    ((3.4, 2.1, 170.0), 0.4, 0.6, 1.0),
])
def test_least_squares_recovers_pose_and_attitude(fine_grid, pose, tilt, roll, scale):
    uv = _pixels(pose, tilt=tilt, roll=roll, height_scale=scale)
    assert len(uv) > 50
    fit = AttitudeFitness(fine_grid, CAM, uv, max_range_m=6.0)
    truth = np.array([*pose, tilt, roll, scale])
    start = truth + np.array([0.04, -0.03, 1.0, -tilt, -roll, 1.0 - scale])  # nominal attitude, 5 cm / 1° off
    span = np.array([0.6, 0.6, 8.0, 3.0, 3.0, 0.06])
    x, evals = refine_least_squares(fit, start, start - span, start + span, iterations=10, scale_m=(0.15, 0.04))
    assert math.hypot(x[0] - pose[0], x[1] - pose[1]) < 0.015
    assert abs(x[2] - pose[2]) < 0.3
    assert evals < 300
    # it lands where eq. (11) is at least as good as at the truth (within a hair)
    assert fit(x[None])[0] >= fit(truth[None])[0] - 0.01


def test_distance_jacobian_matches_central_differences(fine_grid):
    uv = _pixels((1.2, -0.8, 35.0), tilt=0.6, roll=-0.4, height_scale=1.005)
    fit = AttitudeFitness(fine_grid, CAM, uv, max_range_m=6.0)
    X = np.array([[1.23, -0.82, 36.0, 0.3, -0.2, 1.01], [-1.0, 0.5, 100.0, -0.5, 0.4, 0.99]])
    d, J = fit.distances_with_jacobian(X, off_map_m=1.0)
    np.testing.assert_allclose(d, fit.distances(X, off_map_m=1.0), rtol=1e-6)
    assert J.shape == (*d.shape, 6)
    for k, eps in enumerate([1e-4, 1e-4, 1e-3, 1e-3, 1e-3, 1e-4]):
        step = eps * np.eye(6)[k]
        fd = (fit.distances(X + step, off_map_m=1.0) - fit.distances(X - step, off_map_m=1.0)) / (2 * eps)
        close = np.abs(fd - J[..., k]) <= 1e-2 * np.maximum(1.0, np.abs(fd))
        # the bilinear interpolant's gradient jumps at cell edges: a few differences straddle one
        assert close.mean() > 0.98, k
    # a point off the map has a constant residual: no pull
    far = fit.distances_with_jacobian(np.array([[1.2, -0.8, 35.0, -25.0, 0.0, 1.0]]), off_map_m=1.0)
    off = far[0] == 1.0
    assert off.any() and np.all(far[1][off] == 0.0)


def test_least_squares_polishes_several_poses_as_if_one_by_one(fine_grid):
    pose = (1.2, -0.8, 35.0)
    fit = AttitudeFitness(fine_grid, CAM, _pixels(pose, tilt=0.5), max_range_m=6.0)
    starts = np.array([[1.25, -0.78, 36.0, 0.0, 0.0, 1.0], [1.15, -0.85, 34.0, 0.0, 0.0, 1.0],
                       [-2.0, 1.0, 35.0, 0.0, 0.0, 1.0]])
    span = np.array([0.6, 0.6, 8.0, 3.0, 3.0, 0.06])
    together, _ = refine_least_squares(fit, starts, starts - span, starts + span, scale_m=(0.15, 0.04))
    for x0, x in zip(starts, together):
        alone, _ = refine_least_squares(fit, x0, x0 - span, x0 + span, scale_m=(0.15, 0.04))
        np.testing.assert_allclose(x, alone, atol=1e-9)
    assert np.hypot(*(together[0, :2] - pose[:2])) < 0.015


def test_least_squares_stays_in_its_box(fine_grid):
    uv = _pixels((0.5, 0.5, 10.0))
    fit = AttitudeFitness(fine_grid, CAM, uv, max_range_m=6.0)
    start = np.array([0.9, 0.1, 20.0, 0.0, 0.0, 1.0])
    lo, hi = start - [0.05, 0.05, 1.0, 0.5, 0.5, 0.01], start + [0.05, 0.05, 1.0, 0.5, 0.5, 0.01]
    x, _ = refine_least_squares(fit, start, lo, hi)
    assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)


def test_distance_field_is_metric_padded_and_measured_to_the_centre_line():
    feats = np.zeros((20, 30), bool)
    feats[9:12, 5:25] = True  # a line three cells thick along the rows; its centre is row 10
    g = MapGrid.from_features(feats, cell_m=0.05, origin=(0.0, 0.0))
    d = g.distance_padded(4)
    assert d.shape == (28, 38)
    assert d[14, 19] == 0.0
    assert d[13, 19] == pytest.approx(0.05, abs=1e-6)   # the paint's edge is not its centre
    assert d[14 + 3, 19] == pytest.approx(0.15, abs=1e-6)
    assert d[0, 19] == pytest.approx(0.70, abs=1e-6)    # in the padding too
    assert g.distance_padded(4) is d  # cached


class _Flat:
    """An objective of value 1 everywhere, with a dense form, on a grid."""

    def __init__(self, grid):
        self.grid = grid

    def __call__(self, X):
        return np.ones(len(np.atleast_2d(X)))

    def dense(self):
        return np.ones(self.grid.shape)


def test_position_prior_penalty_values_and_dense():
    g = MapGrid.from_features(np.eye(20, dtype=bool), cell_m=0.1, origin=(0.0, 0.0))
    p = PositionPrior(_Flat(g), (1.0, 0.5), 0.2, 0.04)
    X = np.array([[1.0, 0.5], [1.2, 0.5], [1.0, 0.9, 30.0]], dtype=object)
    vals = [float(p(np.array(x, float)[None])[0]) for x in X]
    # 1 − w/2 · (d/σ)²: 0, 1 σ, 2 σ
    assert vals == pytest.approx([1.0, 1.0 - 0.02, 1.0 - 0.08])
    dense = p.dense()
    r, c = 4, 9  # cell centre (0.95, 0.45)
    assert dense[r, c] == pytest.approx(1.0 - 0.5 * 0.04 * (0.05**2 + 0.05**2) / 0.04)
    assert p.grid is g  # the wrapped objective's attributes show through


def test_position_prior_with_a_heading_penalises_turning_away():
    g = MapGrid.from_features(np.eye(20, dtype=bool), cell_m=0.1, origin=(0.0, 0.0))
    p = PositionPrior(_Flat(g), (1.0, 0.5), 0.2, 0.04, heading_deg=170.0, sigma_deg=4.0)
    X = np.array([[1.0, 0.5, 170.0], [1.0, 0.5, 178.0], [1.0, 0.5, -178.0], [1.2, 0.5, 166.0]])
    # ½ · w · ((d/σ)² + (Δh/σh)²); −178° is 12° from 170° across ±180°
    np.testing.assert_allclose(p(X), [1.0, 1.0 - 0.02 * 4, 1.0 - 0.02 * 9, 1.0 - 0.02 * (1 + 1)])
    assert p(np.array([[1.0, 0.5]]))[0] == pytest.approx(1.0)  # no heading column: position only


def test_attitude_prior_pays_for_corrections_in_sigmas():
    from mapmatch.fitness import AttitudePrior

    g = MapGrid.from_features(np.eye(20, dtype=bool), cell_m=0.1, origin=(0.0, 0.0))
    p = AttitudePrior(_Flat(g), (1.5, 1.0, 0.02), 0.04)
    X = np.array([[1.0, 0.5, 30.0, 0.0, 0.0, 1.0],   # the nominal camera: free
                  [1.0, 0.5, 30.0, 1.5, 0.0, 1.0],   # 1 σ of tilt
                  [1.0, 0.5, 30.0, -3.0, 1.0, 0.98]])  # 2 σ, 1 σ and 1 σ
    # 1 − w/2 · Σ (c/σ)²
    np.testing.assert_allclose(p(X), [1.0, 1.0 - 0.02, 1.0 - 0.02 * (4 + 1 + 1)])
    assert p.grid is g
    with pytest.raises(NotImplementedError):
        p.dense()


@pytest.mark.parametrize("kw, needle", [
    ({"refine_method": "newton"}, "refine_method"),
    ({"refine_scales_m": ()}, "refine_scales_m"),
    ({"refine_scales_m": (0.1, -0.04)}, "refine_scales_m"),
    ({"prior_weight": float("nan")}, "prior_weight"),
    ({"refine_drop": -0.1}, "refine_drop"),
    ({"hypothesis_separation_m": 0.0}, "hypothesis_separation_m"),
    ({"refine_drop": float("nan")}, "refine_drop"),
    ({"pixel_stride": 0}, "pixel_stride"),
    ({"pixel_stride": 1.5}, "pixel_stride"),
    ({"max_cells": 0}, "max_cells"),
    ({"retry_below": float("nan")}, "retry_below"),
    ({"retry_attitude_deg": (1.5,)}, "attitude"),
    ({"retry_swarm": (25, 0)}, "retry_swarm"),
    ({"retry_swarm": (25.5, 12)}, "retry_swarm"),
    ({"retry_hypotheses": -1}, "retry_hypotheses"),
    ({"attitude_sigma": (1.0, 1.0)}, "attitude_sigma"),
    ({"attitude_sigma": (1.0, 0.0, 0.02)}, "attitude_sigma"),
    ({"attitude_weight": -0.1}, "attitude_weight"),
    ({"attitude_weight": float("inf")}, "attitude_weight"),
])
def test_match_settings_reject_bad_polish_options(kw, needle):
    from mapmatch.errors import MapmatchError
    from mapmatch.matcher import MatchSettings

    with pytest.raises(MapmatchError, match=needle):
        MatchSettings(**kw)


def test_separated_peaks_are_best_first_and_apart():
    from mapmatch.search import separated_peaks

    best = np.array([0.0, 0.0, 10.0, 0.9])
    rows = np.array([[0.1, 0.0, 10.0, 0.89],   # too close to the best at any separation here
                     [0.6, 0.0, 10.0, 0.80],   # 0.6 m from the best
                     [0.8, 0.0, 10.0, 0.85],   # 0.8 m
                     [2.0, 0.0, 10.0, 0.70],
                     [2.3, 0.0, 10.0, 0.60]])
    wide = separated_peaks(rows, best, 3, 1.0)
    assert [r[0] for r in wide] == [2.0]        # 2.3 is within 1 m of 2.0
    narrow = separated_peaks(rows, best, 3, 0.5)
    assert [r[0] for r in narrow] == [0.8, 2.0]  # 0.6 is within 0.5 m of 0.8; 2.3 of 2.0
    assert separated_peaks(rows, best, 1, 0.5)[0][0] == 0.8
    assert separated_peaks(rows, best, 0, 0.5) == []


def test_attitude_prior_centred_on_a_reading():
    from mapmatch.fitness import AttitudePrior

    g = MapGrid.from_features(np.eye(20, dtype=bool), cell_m=0.1, origin=(0.0, 0.0))
    p = AttitudePrior(_Flat(g), (0.5, 0.5, 0.02), 0.04, centre=(1.2, -0.4))
    X = np.array([[1.0, 0.5, 30.0, 1.2, -0.4, 1.0],    # at the reading: free
                  [1.0, 0.5, 30.0, 0.0, 0.0, 1.0],     # the nominal camera: 2.4 σ and 0.8 σ off
                  [1.0, 0.5, 30.0, 1.7, -0.4, 1.02]])  # 1 σ of tilt, 1 σ of height
    np.testing.assert_allclose(p(X), [1.0, 1.0 - 0.02 * (2.4**2 + 0.8**2), 1.0 - 0.02 * 2])


def test_least_squares_attitude_prior_follows_its_centre(fine_grid):
    # a strong prior (σ 0.005°) holds the attitude at its centre, wherever that is
    pose, tilt, roll = (1.2, -0.8, 35.0), 0.6, -0.4
    fit = AttitudeFitness(fine_grid, CAM, _pixels(pose, tilt=tilt, roll=roll), max_range_m=6.0)
    start = np.array([*pose, 0.0, 0.0, 1.0])
    span = np.array([0.6, 0.6, 8.0, 3.0, 3.0, 0.06])
    for mean in ((tilt, roll), (tilt + 1.0, roll - 0.5), (0.0, 0.0)):
        x, _ = refine_least_squares(fit, start, start - span, start + span, scale_m=(0.15, 0.04),
                                    attitude_sigma=(0.005, 0.005, 0.03), attitude_mean=mean)
        np.testing.assert_allclose(x[3:5], mean, atol=0.03)
    # centred on the truth, the pose comes back to within a centimetre
    x, _ = refine_least_squares(fit, start, start - span, start + span, scale_m=(0.15, 0.04),
                                attitude_sigma=(0.3, 0.3, 0.03), attitude_mean=(tilt, roll))
    assert math.hypot(x[0] - pose[0], x[1] - pose[1]) < 0.01
