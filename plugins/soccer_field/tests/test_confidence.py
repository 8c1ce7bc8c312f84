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
    held = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    m = loc.matcher
    loc.matcher = replace(m, calibration=replace(m.calibration, camera_sigma_scale=1.0))
    free = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    assert (free.x, free.y, free.heading_deg) == (held.x, held.y, held.heading_deg)  # the answer is the same
    # the marginal over the camera's corrections holds the fixed-camera covariance (Schur complement)
    d = np.asarray(free.covariance)[:2, :2] - np.asarray(held.covariance)[:2, :2]
    assert np.linalg.eigvalsh(d).min() > -1e-6
    # on this view a degree of tilt moves the far lines: the position's σ grows severalfold
    assert np.sqrt(np.trace(np.asarray(free.covariance)[:2, :2])) > 2.5 * np.sqrt(np.trace(np.asarray(held.covariance)[:2, :2]))
