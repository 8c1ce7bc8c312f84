"""Negative evidence (mapmatch.coverage): values, the fixed-heading gather and the dense form agree."""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch.geometry import Camera
from mapmatch.fitness import Coverage, Footprint, Penalised
from mapmatch.errors import MapmatchError
from mapmatch.fitness import Fitness
from mapmatch_soccer_field.field import field_model
from mapmatch_soccer_field.mapsource import FieldMap
from mapmatch_soccer_field.plugin import DEFAULT_CAMERA
from mapmatch_soccer_field.sim import visible_line_points

CAM = Camera.from_dict(DEFAULT_CAMERA)
FIELD = field_model("spl")
POSE = (1.85, -1.10, 35.0)


@pytest.fixture(scope="module")
def setup():
    grid = FieldMap(FIELD, search_margin_m=0.3).grid()
    foot = Footprint.of(CAM, range_m=3.5, spacing_m=0.15)
    pts = visible_line_points(FIELD, CAM, x=POSE[0], y=POSE[1], heading_deg=POSE[2], spacing_m=0.02,
                              max_range_m=4.5)
    return grid, foot, pts


def test_footprint_samples_are_in_range_and_in_the_image(setup):
    _, foot, _ = setup
    F = foot.samples
    assert len(F) > 100
    assert np.hypot(F[:, 0], F[:, 1]).max() <= 3.5 + 1e-9
    uv, front = CAM.project(F)
    assert front.all()
    assert (uv[:, 0] >= 4).all() and (uv[:, 0] <= CAM.width - 5).all()
    assert (F[:, 0] > 0).all()  # a camera looking forward sees nothing behind it


def test_missed_is_zero_at_the_truth_and_high_elsewhere(setup):
    grid, foot, pts = setup
    cov = Coverage(grid, foot, pts)
    at_truth = cov.missed(np.array([POSE]))[0]
    assert at_truth < 0.05
    # nothing observed: every expected sample is unseen, so missed = E / (E + ε)
    blind = Coverage(grid, foot, np.array([[50.0, 50.0]]))
    assert blind.unseen.all()
    X = np.array([POSE])
    centre = grid.world_to_cell(X[:, :2]) + blind._pad
    a = np.radians(POSE[2])
    F = foot.samples / grid.cell_m
    col = np.rint(centre[0, 0] + np.cos(a) * F[:, 0] - np.sin(a) * F[:, 1]).astype(int)
    row = np.rint(centre[0, 1] + np.sin(a) * F[:, 0] + np.cos(a) * F[:, 1]).astype(int)
    expected = blind._L[row, col].sum()
    assert expected > 20
    assert blind.missed(X)[0] == pytest.approx(expected / (expected + blind.epsilon), rel=1e-6)


def test_fixed_heading_gather_equals_the_general_one_at_cell_centres(setup):
    grid, foot, pts = setup
    cov = Coverage(grid, foot, pts)
    rng = np.random.default_rng(3)
    cells = np.column_stack([rng.integers(20, grid.shape[1] - 20, 40), rng.integers(20, grid.shape[0] - 20, 40)])
    XY = grid.cell_to_world(cells.astype(float))
    for heading in (POSE[2], -97.0, 180.0):
        general = cov.missed(np.column_stack([XY, np.full(len(XY), heading)]))
        fast = cov.missed_at(XY, heading)
        np.testing.assert_allclose(fast, general, rtol=1e-6, atol=1e-7)


def test_dense_missed_equals_the_gather_on_every_cell(setup):
    grid, foot, pts = setup
    cov = Coverage(grid, foot, pts)
    dense = cov.dense_missed(POSE[2])
    assert dense.shape == grid.shape
    rng = np.random.default_rng(4)
    rows, cols = rng.integers(0, grid.shape[0], 60), rng.integers(0, grid.shape[1], 60)
    XY = grid.cell_to_world(np.column_stack([cols, rows]).astype(float))
    np.testing.assert_allclose(dense[rows, cols], cov.missed_at(XY, POSE[2]), rtol=1e-4, atol=1e-5)


def test_penalised_subtracts_lambda_times_missed(setup):
    grid, foot, pts = setup
    cov = Coverage(grid, foot, pts)
    fit = Fitness(grid, pts, heading_deg=POSE[2])
    pen = Penalised(fit, cov, 0.5, POSE[2])
    XY = np.array([[POSE[0], POSE[1]], [0.0, 0.0], [-2.0, 1.5]])
    np.testing.assert_allclose(pen(XY), fit(XY) - 0.5 * cov.missed_at(XY, POSE[2]))
    assert pen.grid is grid and pen.n_points == fit.n_points
    dense = pen.dense()
    np.testing.assert_allclose(dense, fit.dense() - 0.5 * cov.dense_missed(POSE[2]))


def test_hidden_samples_are_neither_expected_nor_missed(setup):
    grid, foot, pts = setup
    blind_all = Coverage(grid, foot, np.array([[50.0, 50.0]]), visible=np.zeros(len(foot.samples), bool))
    assert blind_all.missed(np.array([POSE]))[0] == 0.0  # nothing visible: no evidence either way
    # hide the right half of the image: only the left half's samples count
    mask = np.ones((CAM.height, CAM.width), bool)
    mask[:, CAM.width // 2:] = False
    vis = foot.visible(mask)
    assert 0 < vis.sum() < len(vis)
    assert np.array_equal(vis, foot.uv[:, 0] < CAM.width // 2)
    # a mask at half size (a shrunk look) hides the same samples as that mask grown back
    rng = np.random.default_rng(3)
    small = rng.random((CAM.height // 2, CAM.width // 2)) < 0.5
    grown = np.repeat(np.repeat(small, 2, axis=0), 2, axis=1)
    assert np.array_equal(foot.visible(small, scale=2), foot.visible(grown))
    assert not np.array_equal(foot.visible(small, scale=2), foot.visible(small))
    half = Coverage(grid, foot, np.array([[50.0, 50.0]]), visible=vis)
    full = Coverage(grid, foot, np.array([[50.0, 50.0]]))
    X = np.array([POSE])
    e_half = half.missed(X)[0] * half.epsilon / (1 - half.missed(X)[0])  # missed = E/(E+ε) when all unseen
    e_full = full.missed(X)[0] * full.epsilon / (1 - full.missed(X)[0])
    assert 0 < e_half < e_full
    c, r = np.rint(grid.world_to_cell(X[:, :2])[0]).astype(int)
    XY = grid.cell_to_world(np.array([[c, r]], float))  # the pose's cell centre
    np.testing.assert_allclose(half.missed_at(XY, POSE[2]), half.missed(np.column_stack([XY, [POSE[2]]])),
                               rtol=1e-6)
    np.testing.assert_allclose(half.dense_missed(POSE[2])[r, c], half.missed_at(XY, POSE[2]), rtol=1e-4)
    with pytest.raises(MapmatchError, match="visible"):
        Coverage(grid, foot, pts, visible=np.ones(3, bool))


def _seen_by(camera, pts):
    """Ground points ``pts`` of the camera's ground frame as the nominal camera's top view
    shows them: imaged by ``camera``, re-projected with the nominal ``CAM``."""
    uv, front = camera.project(pts)
    ground, ok = CAM.pixels_to_ground(uv[front])
    return ground[ok]


def test_footprint_seen_by_the_nominal_camera_is_itself_and_moves_with_tilt(setup):
    _, foot, _ = setup
    np.testing.assert_allclose(foot.seen_by(CAM).samples, foot.samples, atol=1e-9)
    down = foot.seen_by(CAM.with_(tilt_deg=CAM.tilt_deg + 2.0))
    assert np.array_equal(down.uv, foot.uv)
    r0, r1 = np.hypot(*foot.samples.T), np.hypot(*down.samples.T)
    assert (r1 < r0).all()  # the same pixels, tilted down, see nearer ground
    # the tilted camera images its new ground points at the footprint's pixels
    uv, front = CAM.with_(tilt_deg=CAM.tilt_deg + 2.0).project(down.samples)
    assert front.all()
    np.testing.assert_allclose(uv, foot.pixels, atol=1e-6)
    assert (r0 - r1).max() > 0.4  # far samples move by tens of centimetres
    # a camera turned towards the horizon keeps only the samples that still land near
    up = foot.seen_by(CAM.with_(tilt_deg=CAM.tilt_deg - 25.0, roll_deg=70.0))
    assert 0 < len(up.samples) < len(foot.samples) and len(up.uv) == len(up.pixels) == len(up.samples)
    assert np.hypot(*up.samples.T).max() <= 2 * r0.max()


def test_full_poses_read_the_footprint_through_their_own_attitude(setup):
    grid, foot, _ = setup
    tilted = CAM.with_(tilt_deg=CAM.tilt_deg + 2.0, roll_deg=-1.5)
    truth = visible_line_points(FIELD, tilted, x=POSE[0], y=POSE[1], heading_deg=POSE[2], spacing_m=0.02,
                                max_range_m=4.5)
    pts = _seen_by(tilted, truth)  # the frame's top view, rectified with the nominal camera
    cov = Coverage(grid, foot, pts, camera=CAM)
    X = np.array([[*POSE, 2.0, -1.5, 1.0], [*POSE, 0.0, 0.0, 1.0], [0.0, 0.0, -170.0, 1.0, 1.0, 1.02]])
    got = cov.missed(X)
    # numpy reference: the footprint's pixels through each pose's camera, rounded to cells
    L = grid.features_padded(cov._pad, dilate=1)
    unseen = cov.unseen
    for x, value in zip(X, got):
        cam = CAM.with_(tilt_deg=CAM.tilt_deg + x[3], roll_deg=CAM.roll_deg + x[4], height_m=CAM.height_m * x[5])
        g, ok = cam.pixels_to_ground(foot.pixels)
        a = np.radians(x[2])
        wx = x[0] + np.cos(a) * g[:, 0] - np.sin(a) * g[:, 1]
        wy = x[1] + np.sin(a) * g[:, 0] + np.cos(a) * g[:, 1]
        cell = grid.world_to_cell(np.column_stack([wx, wy])) + cov._pad
        col = np.clip(np.rint(cell[:, 0]), 0, L.shape[1] - 1).astype(int)
        row = np.clip(np.rint(cell[:, 1]), 0, L.shape[0] - 1).astype(int)
        e = np.where(ok, L[row, col], 0).astype(float)
        assert value == pytest.approx((e * unseen).sum() / (e.sum() + cov.epsilon), abs=1e-9)
    # at the true attitude the frame shows what the map predicts; read level, it seems to miss lines
    assert got[0] < 0.05 and got[1] > got[0] + 0.05
    # without a camera, six columns read the footprint as three do
    plain = Coverage(grid, foot, pts)
    np.testing.assert_allclose(plain.missed(X), plain.missed(X[:, :3]))
