"""Covariance from the peak's curvature, and the confidence of a pose."""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch.uncertainty import ConfidenceModel, peak_covariance


def test_covariance_of_a_quadratic_peak():
    A = np.array([[40.0, 10.0, 0.0], [10.0, 30.0, 2.0], [0.0, 2.0, 0.5]])  # −H / 2

    def f(X):
        d = X[:, :3] - [1.0, -2.0, 30.0]
        return 0.9 - np.einsum("ni,ij,nj->n", d, A, d)

    cov = peak_covariance(f, np.array([1.0, -2.0, 30.0]), n_points=10, kappa=5.0, floor=(0, 0, 0))
    np.testing.assert_allclose(cov, 5.0 / 10 * np.linalg.inv(2 * A), rtol=1e-6)


def test_flat_direction_gets_a_large_variance():
    def f(X):  # a ridge along x: one straight line seen
        return 1.0 - 50.0 * (X[:, 1] - 0.5) ** 2 - 0.1 * (X[:, 2] - 10.0) ** 2

    cov = peak_covariance(f, np.array([3.0, 0.5, 10.0]), n_points=100, kappa=1.0)
    assert cov[0, 0] > 100 * cov[1, 1]
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_extra_columns_are_held_fixed():
    seen = []

    def f(X):
        seen.append(X.copy())
        return -((X[:, :3]) ** 2).sum(axis=1)

    peak_covariance(f, np.array([0.0, 0.0, 0.0, 0.7, -0.2, 1.01]), n_points=1)
    X = np.concatenate(seen)
    assert X.shape == (19, 6)  # one batch: centre, 6 axial, 12 corner points
    np.testing.assert_array_equal(X[:, 3:], np.tile([0.7, -0.2, 1.01], (19, 1)))


@pytest.mark.parametrize(
    "score, second, low",
    [(0.95, 0.94, True), (1.0, 1.0, True), (0.3, None, True), (0.9, 0.6, False), (0.8, None, False),
     # a pose ranked far below eq. 11's range (a wild attitude's prior) is not sure, and no overflow
     (-60.0, -80.0, True), (0.9, -1e6, False)],
)
def test_confidence(score, second, low):
    c = ConfidenceModel()(score, second)
    assert 0.0 <= c <= 1.0
    assert (c < 0.5) == low


def test_located_result_carries_uncertainty():
    from mapmatch import Locator
    from mapmatch_soccer_field.plugin import sample

    s = sample(rng=0)
    loc = Locator("soccer_field")
    r = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    C = r.covariance
    assert C.shape == (3, 3) and np.allclose(C, C.T) and np.all(np.linalg.eigvalsh(C) > 0)
    # confident from the integrity model's threshold (the plugin's calibration), not a fixed 0.5
    at = loc.matcher.calibration.confident_at
    assert 0.0 <= r.confidence <= 1.0 and r.confident == (r.confidence >= at)
    d = r.to_dict()
    assert len(d["covariance"]) == 3 and isinstance(d["confident"], bool)


def test_aerial_result_carries_uncertainty():
    from mapmatch import Locator
    from mapmatch_aerial.plugin import sample

    s = sample(rng=1)
    r = Locator("aerial", camera=s.camera, **s.options).locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert np.hypot(r.x - s.x, r.y - s.y) < 25
    assert r.confident and 0.5 <= r.confidence <= 1.0
    C = r.covariance
    assert C.shape == (3, 3) and np.all(np.linalg.eigvalsh(C) > 0)
    assert np.sqrt(C[0, 0]) < 30  # metres: a few cells, not the map


def test_a_camera_known_to_its_sigma_widens_the_polished_covariance():
    from dataclasses import replace

    from mapmatch import Locator
    from mapmatch_soccer_field.plugin import sample

    s = sample(rng=0)
    loc = Locator("soccer_field")
    m = loc.matcher
    loc.matcher = replace(m, calibration=replace(m.calibration, held_scale=1.0, held_gain=0.0))
    held = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)  # the curvature at the polished camera
    loc.matcher = replace(m, calibration=replace(m.calibration, camera_sigma_scale=1.0))
    free = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert (free.x, free.y, free.heading_deg) == (held.x, held.y, held.heading_deg)  # the answer is the same
    # the marginal over the camera's corrections holds the fixed-camera covariance (Schur complement)
    d = np.asarray(free.covariance)[:2, :2] - np.asarray(held.covariance)[:2, :2]
    assert np.linalg.eigvalsh(d).min() > -1e-6
    # on this view a degree of tilt moves the far lines: the position's σ grows severalfold
    assert np.sqrt(np.trace(np.asarray(free.covariance)[:2, :2])) > 2.5 * np.sqrt(np.trace(np.asarray(held.covariance)[:2, :2]))


def test_a_global_answer_whose_camera_the_polish_moved_is_less_sure_of_its_place():
    from dataclasses import replace

    from mapmatch import Locator
    from mapmatch.uncertainty import Calibration
    from mapmatch_soccer_field.plugin import default_camera, render

    cal = Calibration(held_scale=0.5, held_gain=1.5, held_cap_sigmas=1.0)
    assert [cal.held_factor(c) for c in (0.0, 0.4, 1.0, 3.0, float("nan"))] == pytest.approx([0.5, 1.1, 2.0, 2.0, 0.5])
    cam = default_camera()
    loc = Locator("soccer_field")
    m = loc.matcher
    plain = replace(m, calibration=replace(m.calibration, held_scale=1.0, held_gain=0.0))
    ratios = []
    for tilt in (0.0, 2.0):  # the camera as told, then 2° more tilted than told: the polish moves it
        img = render(cam.with_attitude(cam.tilt_deg + tilt, 0.0), x=1.2, y=-0.8, heading_deg=35.0, rng=3)
        r = m.locate(img, heading_deg=35.0, rng=0)
        r0 = plain.locate(img, heading_deg=35.0, rng=0)
        assert (r.x, r.y, r.confidence) == (r0.x, r0.y, r0.confidence)  # only the covariance differs
        k = np.asarray(r.covariance) / np.asarray(r0.covariance)
        assert np.allclose(k, k[0, 0])  # a scale, not a new shape
        ratios.append(float(k[0, 0]))
        assert r.extra.get("held_factor", 1.0) == pytest.approx(k[0, 0])  # said, for a tracker to divide out
        c = m.calibration
        assert c.held_scale - 1e-9 <= k[0, 0] <= c.held_scale + c.held_gain * c.held_cap_sigmas + 1e-9
    assert ratios[1] > ratios[0] + 0.3


_CHECK_POSES = [(2.5, 0.5, 10.0), (-2.0, -1.0, 170.0), (3.0, -1.5, 30.0), (-3.2, 1.2, -150.0)]


@pytest.mark.parametrize("height_m", [0.6, 0.45, 0.75])
def test_the_camera_check_finds_a_camera_mounted_otherwise_and_withdraws_confidence(height_m):
    import math

    from mapmatch import Locator
    from mapmatch_soccer_field.field import field_model
    from mapmatch_soccer_field.plugin import default_camera
    from mapmatch_soccer_field.sim.scene import Scene, render_frame

    told = default_camera()  # 0.6 m high: what the locator is told
    actual = told.with_(height_m=height_m)
    loc = Locator("soccer_field")
    flagged = 0
    for x, y, h in _CHECK_POSES:
        img = render_frame(field_model("spl"), actual, x=x, y=y, heading_deg=h, scene=Scene(noise_sigma=2.0, robots=0),
                           rng=7)
        r = loc.locate(img, heading_deg=h + 5.0, rng=0)
        check = r.extra.get("camera_check")
        if height_m == told.height_m:
            # the told camera: the freed polish gains nothing and keeps the height
            assert r.confident and math.hypot(r.x - x, r.y - y) < 0.05
            assert check["gain"] < 0.01 and abs(check["height_scale"] - 1.0) < 0.03
        else:
            # mounted 25 % lower or higher: never confident; an answer confident from its fit
            # alone is checked, and the check measures the height
            assert not r.confident
            if check is not None:
                flagged += 1
                assert r.confidence <= 0.5 and check["gain"] > 0.02
                # (a view of far lines trades some of the height for tilt)
                assert check["height_scale"] == pytest.approx(height_m / told.height_m, abs=0.1)
    assert height_m == told.height_m or flagged >= 3


def test_an_answer_the_camera_check_moves_without_fitting_worse_is_not_confident():
    """A camera mounted 11 % higher than told (the first height_off frame of the integrity
    bench's seed 3): the answer lies 15 cm off, and the check's polish, freed to find the
    height (×1.10), moves it 12 cm for a gain under ``camera_check_gain``. The gain alone
    left it confident (0.97); the move withdraws that. Told the camera's true height, the
    answer is 4 cm off, confident, and the check does not move it."""
    import math

    from mapmatch import Locator
    from mapmatch_soccer_field.bench.integrity import frames
    from mapmatch_soccer_field.plugin import default_camera

    frame = next(frames("height_off", 1, rng=(3, 2)))
    x, y, _ = frame.truth
    told = Locator("soccer_field")
    assert told.matcher.settings.camera_check_shift_m == 0.08
    r = told.locate(frame.image, heading_deg=frame.prior_deg, rng=(3, 2, 0))
    check = r.extra["camera_check"]
    assert 0.1 < math.hypot(r.x - x, r.y - y) < 0.3
    assert 0 <= check["gain"] <= told.matcher.settings.camera_check_gain
    assert check["shift_m"] > 0.1 and check["height_scale"] == pytest.approx(1.1, abs=0.03)
    assert not r.confident and r.confidence <= 0.5
    true = Locator("soccer_field", camera=default_camera().with_(height_m=0.67))
    r = true.locate(frame.image, heading_deg=frame.prior_deg, rng=(3, 2, 0))
    assert r.confident and math.hypot(r.x - x, r.y - y) < 0.06
    assert r.extra["camera_check"]["shift_m"] < 0.02


def test_a_view_spanning_too_little_ground_is_never_confident():
    from dataclasses import replace

    from mapmatch import Locator
    from mapmatch_soccer_field.plugin import sample

    s = sample(rng=0)
    loc = Locator("soccer_field")
    wide = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    span = wide.extra["view_extent_m"]
    assert wide.confident and span > loc.matcher.calibration.min_view_extent_m
    m = loc.matcher
    # the same view judged by a calibration that wants more ground than it spans
    loc.matcher = replace(m, calibration=replace(m.calibration, min_view_extent_m=span + 0.1))
    small = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert (small.x, small.y) == (wide.x, wide.y)
    assert not small.confident and small.confidence == pytest.approx(min(wide.confidence, 0.5))
    assert small.protection_radius_m > 10 * wide.protection_radius_m  # unbounded: the map's diagonal


def test_bench_rows_are_the_default_bench_frames_with_their_evidence():
    from mapmatch.bench.fit import evidence_of
    from mapmatch_soccer_field.bench.integrity import bench_rows

    rows = bench_rows(3, seed=0)
    assert [r["group"] for r in rows] == ["bench"] * 3
    for r in rows:
        assert r["right"] == (r["pos_err_m"] <= 0.3 and r["head_err_deg"] <= 15.0)
        assert r["dx"] ** 2 + r["dy"] ** 2 == pytest.approx(r["pos_err_m"] ** 2)
        e = evidence_of(r)
        assert e is not None and 0.0 <= e.explained <= 1.0 and e.points > 0
    assert sum(r["right"] for r in rows) >= 2  # the bench's first frames are easy views
