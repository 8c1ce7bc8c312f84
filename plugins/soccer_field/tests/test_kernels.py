"""The compiled polish loops against the same arithmetic written with the camera model and numpy."""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch.polish import AttitudeFitness
from mapmatch.geometry import Camera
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


def test_the_swarms_fused_path_equals_fitness_minus_penalty():
    from mapmatch.fitness import Coverage, Footprint, Penalised
    from mapmatch.fitness import Fitness
    from mapmatch_soccer_field.sim import visible_line_points

    grid = FieldMap(field_model("spl"), search_margin_m=0.3).grid()
    pose = (1.85, -1.10, 35.0)
    pts = visible_line_points(field_model("spl"), CAM, x=pose[0], y=pose[1], heading_deg=pose[2], spacing_m=0.02,
                              max_range_m=4.5)
    foot = Footprint.of(CAM, range_m=3.5, spacing_m=0.15)
    rng = np.random.default_rng(0)
    XY = np.vstack([[pose[:2]], rng.uniform(-7, 7, (60, 2)), [[1e6, -1e6], [-1e6, 1e6]]])
    for weights in (None, rng.uniform(0.2, 1.0, len(pts))):
        fit = Fitness(grid, pts, heading_deg=pose[2], point_weights=weights)
        visible = rng.random(len(foot.samples)) < 0.8
        cov = Coverage(grid, foot, pts, pad=fit.pad, visible=visible)
        assert cov.padded_shape == fit.padded_shape  # the fused path's condition
        fit.coarse = fit.on(grid.reweighted(max_d=30.0))
        pen = Penalised(fit, cov, 0.5, pose[2])
        fused = pen(XY)
        base = fit.flat_cells(XY)
        missed = cov.missed_cells(base, pose[2])
        np.testing.assert_array_equal(fused, fit.score_cells(base) - 0.5 * missed)
        # the smoother objective's penalised twin reads its own w, not the cached one
        np.testing.assert_array_equal(pen.coarse(XY), fit.coarse.score_cells(base) - 0.5 * missed)
        assert not np.array_equal(pen.coarse(XY), fused)
        # and the gathers against numpy
        off, val = fit.matrix.cells()
        w = grid.padded(fit.pad).ravel()
        flat_off = off[:, 1] * fit.padded_shape[1] + off[:, 0]
        ref = (w[base[:, None] + flat_off[None, :]].astype(float) @ (val / val.sum()))
        np.testing.assert_allclose(fit.score_cells(base), ref, atol=1e-6)



@pytest.mark.parametrize("options", [{}, {"boundary": "reflect", "coarse_iterations": 11, "iterations": 29,
                                          "neighbours": 5, "init": "latin"},
                                     {"coarse_iterations": 40, "iterations": 12, "velocity_clamp": 0.2},
                                     {"coarse_iterations": 1, "particles": 7, "iterations": 5},
                                     {"boundary": "reflect", "coarse_iterations": 11, "iterations": 60,
                                      "neighbours": 5, "init": "latin", "patience": 3},
                                     {"iterations": 80, "particles": 9, "patience": 2}])
def test_the_swarms_compiled_rounds_equal_its_loop(options):
    """The swarm's rounds in one compiled call (a penalised objective on map cells) give the
    bits of its round-by-round loop: same best, value, evaluations, personal bests, and
    counts on the objective."""
    from mapmatch.fitness import Coverage, Fitness, Footprint, Penalised
    from mapmatch.search import CellObjective, ParticleSwarm
    from mapmatch_soccer_field.sim import visible_line_points

    grid = FieldMap(field_model("spl"), search_margin_m=0.3).grid()
    pose = (-2.35, 0.9, -60.0)
    pts = visible_line_points(field_model("spl"), CAM, x=pose[0], y=pose[1], heading_deg=pose[2], spacing_m=0.02,
                              max_range_m=4.5)
    foot = Footprint.of(CAM, range_m=3.5, spacing_m=0.15)

    def objective() -> Penalised:
        fit = Fitness(grid, pts, heading_deg=pose[2], point_weights=np.linspace(0.3, 1.0, len(pts)))
        fit.coarse = fit.on(grid.reweighted(max_d=30.0))
        return Penalised(fit, Coverage(grid, foot, pts, pad=fit.pad), 0.5, pose[2])

    swarm = ParticleSwarm(**options)
    fast_f, loop_f = objective(), objective()
    assert isinstance(fast_f, CellObjective) and fast_f.cell_terms() is not None
    fast = swarm.maximise(fast_f, grid.search_bounds, rng=7)
    loop = swarm.maximise(loop_f, grid.search_bounds, rng=7, record=True)  # recording runs round by round
    assert np.array_equal(fast.x, loop.x) and fast.value == loop.value and fast.evaluations == loop.evaluations
    assert all(np.array_equal(a, b) for a, b in zip(fast.samples, loop.samples))
    for f, g in ((fast_f, loop_f), (fast_f.coarse, loop_f.coarse)):
        assert f.objective.evaluations == g.objective.evaluations and f.coverage.evaluations == g.coverage.evaluations
    assert fast_f.objective.evaluations + fast_f.coarse.objective.evaluations == fast.evaluations
    if swarm.patience:  # it stopped early: fewer rounds than asked, each of every particle
        assert fast.evaluations < swarm.particles * (swarm.iterations + (swarm.coarse_iterations > 0))
    if swarm.iterations > swarm.coarse_iterations >= 0 and swarm.particles >= 50:  # a search that can find it did
        assert np.hypot(fast.x[0] - pose[0], fast.x[1] - pose[1]) < 0.3

def _numpy_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, k, reflect):
    """The swarm's move written with whole-array numpy (the reference)."""
    n = len(x)
    if k:
        ring = (np.arange(n)[:, None] + np.arange(-k, k + 1)[None, :]) % n
        guide = pbest[ring[np.arange(n), np.argmax(pval[ring], axis=1)]]
    else:
        guide = gbest
    v = inertia * v + c1 * r[0] * (pbest - x) + c2 * r[1] * (guide - x)
    if len(vmax):
        v = np.clip(v, -vmax, vmax)
    x = x + v
    over, under = x > hi, x < lo
    if reflect:
        x = np.where(over, 2 * hi - x, np.where(under, 2 * lo - x, x))
        v = np.where(over | under, -v, v)
    else:
        v = np.where(over | under, 0.0, v)
    return np.minimum(np.maximum(x, lo), hi), v


@pytest.mark.parametrize("k, reflect, clamp", [(0, False, False), (0, True, False), (3, True, True), (5, False, True)])
def test_swarm_move_is_numpys_arithmetic(k, reflect, clamp):
    from mapmatch.search import _kernels as kernels

    rng = np.random.default_rng(k)
    lo, hi = np.array([-1.0, 0.0, -10.0]), np.array([1.0, 2.0, 10.0])
    x = lo + rng.random((40, 3)) * (hi - lo)
    v = rng.normal(0, 3.0, (40, 3))
    pbest, pval = x + rng.normal(0, 0.1, x.shape), rng.random(40)
    pval[7] = pval[8] = 2.0  # ties: the first in ring order wins
    gbest, r = pbest[3].copy(), rng.random((2, 40, 3))
    vmax = 0.2 * (hi - lo) if clamp else np.empty(0)
    want = _numpy_move(x, v, pbest, pval, gbest, r, 0.8, 2.0, 2.0, lo, hi, vmax, k, reflect)
    kernels.swarm_move(x, v, pbest, pval, gbest, r, 0.8, 2.0, 2.0, lo, hi, vmax, k, reflect)
    np.testing.assert_array_equal(x, want[0])
    np.testing.assert_array_equal(v, want[1])
    assert np.all((x >= lo) & (x <= hi))


def test_unseen_samples_equal_brute_force_distances():
    from mapmatch.fitness import _kernels as kernels

    rng = np.random.default_rng(1)
    cell = 0.05
    points = np.vstack([rng.uniform(-4.5, 4.5, (800, 2)), [[np.nan, 1.0], [1e9, 0.0]]])
    samples = rng.uniform(-3.5, 3.5, (300, 2))
    tol = 0.12 + 0.04 * np.hypot(samples[:, 0], samples[:, 1])
    got = kernels.unseen_samples(points, cell, samples, tol)
    pc = np.rint(points[:800] / cell)
    sc = np.rint(samples / cell)
    d = np.sqrt(((sc[:, None, :] - pc[None, :, :]) ** 2).sum(-1)).min(axis=1) * cell
    np.testing.assert_array_equal(got, d > tol + 1e-12)
    assert 0 < got.sum() < len(got)
    assert kernels.unseen_samples(points, cell, samples[:0], tol[:0]).shape == (0,)
    odd = np.array([[np.nan, 0.0], [np.inf, 1.0], [0.5, 0.5]])
    assert kernels.unseen_samples(points, cell, odd, np.array([0.1, 0.1, -1.0])).all()  # no crash, unseen


def test_swarm_remember_keeps_personal_bests_like_numpy():
    from mapmatch.search import _kernels as kernels

    rng = np.random.default_rng(2)
    x, pbest = rng.random((30, 3)), rng.random((30, 3))
    fx, pval = rng.random(30), rng.random(30)
    fx[4] = np.nan  # a NaN score never replaces a best
    better = fx > pval
    want_pbest, want_pval = pbest.copy(), pval.copy()
    want_pbest[better], want_pval[better] = x[better], fx[better]
    g = kernels.swarm_remember(x, fx, pbest, pval)
    np.testing.assert_array_equal(pbest, want_pbest)
    np.testing.assert_array_equal(pval, want_pval)
    assert g == int(np.argmax(want_pval))
    pval[7] = np.nan
    assert kernels.swarm_remember(x, fx, pbest, pval) == 7 == int(np.argmax(pval))


def _numpy_fit(q):
    """The levelling's trimmed line fit written with numpy (the reference)."""
    import math

    u, v = q[:, 0], q[:, 1]
    w = np.ones(len(q))
    for _ in range(2):
        n = float(w.sum())
        cu, cv = float(w @ u) / n, float(w @ v) / n
        du, dv = u - cu, v - cv
        a = 0.5 * math.atan2(2.0 * float((w * du) @ dv), float((w * du) @ du - (w * dv) @ dv))
        vx, vy = math.cos(a), math.sin(a)
        r = du * vy - dv * vx
        w = (np.abs(r) <= max(2.5 * math.sqrt(float((w * r) @ r) / n), 1.0)).astype(float)
    t = (du * vx + dv * vy)[w > 0]
    return [cu + vx * t.min(), cv + vy * t.min(), cu + vx * t.max(), cv + vy * t.max()]


def test_segment_fit_selects_and_fits_like_numpy():
    from mapmatch.levelling import _kernels as kernels

    rng = np.random.default_rng(4)
    # a line on the ground y = 0.5 x + 0.2 for x in [0.5, 2.5] m, with outliers and clutter
    x = rng.uniform(0.5, 2.5, 900)
    pts = np.column_stack([x, 0.5 * x + 0.2 + rng.normal(0, 0.01, 900)])
    pts = np.vstack([pts, rng.uniform(-3, 3, (300, 2))])
    uv = np.column_stack([100 + 80 * pts[:, 0], 300 - 60 * pts[:, 1]]) + rng.normal(0, 0.3, (1200, 2))
    uv[5] += 25.0  # a foot off the line, trimmed
    seg = np.array([0.5, 0.45, 2.5, 1.45])
    got = kernels.segment_fit(pts, uv, seg, 0.05, 0.05, 300)
    d = (seg[2:] - seg[:2]) / np.hypot(*(seg[2:] - seg[:2]))
    rx, ry = pts[:, 0] - seg[0], pts[:, 1] - seg[1]
    along = rx * d[0] + ry * d[1]
    near = (np.abs(ry * d[0] - rx * d[1]) < 0.05) & (along > -0.05) & (along < np.hypot(2.0, 1.0) + 0.05)
    q = uv[near]
    q = q[np.linspace(0, len(q) - 1, 300).astype(np.int64)]
    np.testing.assert_allclose(got, _numpy_fit(q), atol=1e-9)
    assert np.isnan(kernels.segment_fit(pts[:5], uv[:5], seg, 0.05, 0.05, 300)).all()  # < 10 near


def test_squareness_costs_match_the_camera_model():
    from mapmatch.levelling import _kernels as kernels
    from mapmatch.polish import camera_rays

    # four ground segments at right angles, seen by the camera 1° more tilted than nominal
    actual = CAM.with_(tilt_deg=CAM.tilt_deg + 1.0, roll_deg=0.5)
    ground = np.array([[1.0, -0.5, 3.0, -0.5], [1.0, 0.6, 3.0, 0.6], [1.5, -1.0, 1.5, 1.0], [2.5, -1.0, 2.5, 1.0]])
    uv, _ = actual.project(ground.reshape(-1, 2))
    rays = camera_rays(CAM, uv)
    corr = np.array([[0.0, 0.0], [1.0, 0.5], [-1.0, 0.0], [0.5, -0.5]])
    got = kernels.squareness_costs(corr, rays, CAM.tilt_deg, CAM.roll_deg, CAM.height_m, 0.15, 0.005)
    for c, value in zip(corr, got):
        cam = CAM.with_(tilt_deg=CAM.tilt_deg + c[0], roll_deg=CAM.roll_deg + c[1])
        g, _ = cam.pixels_to_ground(uv)
        d = g[1::2] - g[0::2]
        L, th = np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])
        ref = np.angle((L * np.exp(4j * th)).sum()) / 4.0
        r = np.sin(2.0 * (th - ref))
        want = (L * r * r / (r * r + 0.15**2)).sum() / L.sum() + 0.005 * (c @ c)
        assert value == pytest.approx(want, abs=1e-9)
    assert np.argmin(got) == 1 and got[1] == pytest.approx(0.005 * 1.25, abs=1e-6)  # the true correction: square


def test_missed_at_free_poses_matches_numpy():
    from mapmatch.fitness import Coverage, Footprint
    from mapmatch_soccer_field.sim import visible_line_points

    grid = FieldMap(field_model("spl"), search_margin_m=0.3).grid()
    pts = visible_line_points(field_model("spl"), CAM, x=1.85, y=-1.1, heading_deg=35.0, spacing_m=0.02,
                              max_range_m=4.5)
    foot = Footprint.of(CAM, range_m=3.5, spacing_m=0.15)
    visible = np.random.default_rng(5).random(len(foot.samples)) < 0.8
    cov = Coverage(grid, foot, pts, visible=visible)
    X = np.array([[1.85, -1.1, 35.0, 0.3], [0.0, 0.0, -170.0, 0.0], [-9.0, 7.0, 90.0, 0.0], [1.0, 1.0, np.nan, 0.0]])
    got = cov.missed(X)
    L = grid.features_padded(cov._pad, dilate=1)
    unseen = cov.unseen & visible
    for x, value in zip(X[:3], got):
        a = np.radians(x[2])
        F = foot.samples / grid.cell_m
        centre = grid.world_to_cell(x[None, :2])[0] + cov._pad
        col = np.clip(np.rint(centre[0] + np.cos(a) * F[:, 0] - np.sin(a) * F[:, 1]), 0, L.shape[1] - 1).astype(int)
        row = np.clip(np.rint(centre[1] + np.sin(a) * F[:, 0] + np.cos(a) * F[:, 1]), 0, L.shape[0] - 1).astype(int)
        e = L[row, col].astype(float)
        assert value == pytest.approx((e * unseen).sum() / ((e * visible).sum() + cov.epsilon), abs=1e-12)
    assert got[0] < 0.1 < got[1] and np.isfinite(got[3])


@pytest.mark.parametrize("h, t, r", [(0.0, 30.0, 0.0), (35.0, 31.5, -2.0), (-170.0, 12.0, 7.5)])
def test_compiled_rotation_is_the_conventions_rotation(h, t, r):
    from mapmatch.geometry import _kernels as kernels
    from mapmatch.geometry import rotation_matrix

    R = kernels._rotation(h, t, r)[0]
    np.testing.assert_allclose(np.array(R).reshape(3, 3), rotation_matrix(h, t, r), atol=1e-15)


def test_compiled_inverse_perspective_map_is_the_numpy_one_bit_for_bit():
    from mapmatch.geometry import rays_to_ground

    cam = CAM.with_(tilt_deg=31.3, roll_deg=-1.2)
    uv = np.vstack([np.random.default_rng(2).uniform(-50, 700, (3000, 2)), [[np.nan, 3.0], [320.0, 0.0]]])
    for heading, reach in ((0.0, 4.5), (-123.0, None)):
        got, ok = cam.pixels_to_ground(uv, heading_deg=heading, max_range_m=reach)
        # the numpy path a camera with lens distortion takes: rays, their ground hit, the range cut
        ground, valid = rays_to_ground(cam.pixel_rays(uv, heading_deg=heading), cam.height_m, reach)
        assert np.array_equal(ok, valid) and 0 < ok.sum() < len(uv)
        np.testing.assert_array_equal(got, ground)  # NaN where NaN, the same bits elsewhere


def test_polish_cost_is_cauchy_plus_attitude_priors_around_their_centre():
    from mapmatch.polish._kernels import _cost

    r = np.array([0.0, 0.1, -0.2])
    c2 = 0.04 ** 2
    cauchy = 0.5 * np.log1p(r * r / c2).sum()
    w = np.array([4.0, 1.0, 1e3])
    mu = np.array([0.5, -0.3, 1.0])
    x = np.array([0.0, 0.0, 0.0, 0.5, -0.3, 1.0])
    assert _cost(x, r, c2, w, mu) == pytest.approx(cauchy)
    x2 = np.array([0.0, 0.0, 0.0, 1.5, 0.7, 1.01])  # 1° and 1° off the centre, 0.01 of height
    assert _cost(x2, r, c2, w, mu) == pytest.approx(cauchy + 0.5 * (4.0 + 1.0 + 1e3 * 1e-4))
