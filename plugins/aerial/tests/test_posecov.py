"""The covariance of a camera polish's answer with the camera's height, tilt and roll marginalised."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mapmatch.geometry import Camera

pytest.importorskip("rasterio")

from mapmatch_aerial.bench.crossepoch import _matcher  # noqa: E402
from mapmatch_aerial.fitness import OrientedFitness  # noqa: E402
from mapmatch_aerial.plugin import make_ortho  # noqa: E402
from mapmatch_aerial.posecov import camera_steps, marginal_covariance, pose_hessian  # noqa: E402
from mapmatch_aerial.sim import demo_map, render_view, sample_pose  # noqa: E402

# a survey camera 500 m up, 10° off nadir, known as an aircraft knows it (7.5 %, 1.5°)
CAM = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, 500.0, 80.0, height_sigma_m=37.5, tilt_sigma_deg=1.5,
             roll_sigma_deg=1.5)


def test_a_shift_the_view_cannot_tell_from_a_tilt_gets_the_tilts_variance():
    """A fitness that sees only ``x − a · Δtilt`` (curvature c per m², n points, κ): the marginal
    variance of x is the conditional one plus ``a² σ_tilt²``; y and heading keep their own."""
    a, c, n, kappa, s_t = 8.7, 0.02, 500, 3.8, 1.5  # 8.7 m a degree: a tilt seen from 500 m
    H = np.zeros((6, 6))
    u = np.array([1.0, 0.0, 0.0, -a, 0.0, 0.0])
    H -= c * np.outer(u, u)
    H[1, 1], H[2, 2], H[4, 4], H[5, 5] = -0.05, -0.4, -0.01, -50.0
    steps = np.array([1.0, 1.0, 0.5, 0.1, 0.1, 0.002])
    floor = (0.0, 0.0, 0.0)
    cov = marginal_covariance(H, n_points=n, steps=steps, kappa=kappa, prior_sigma=np.array([s_t, 1.0, 0.05]),
                              floor=floor)
    assert cov[0, 0] == pytest.approx(kappa / (n * c) + a * a * s_t * s_t, rel=1e-6)
    assert cov[1, 1] == pytest.approx(kappa / (n * 0.05), rel=1e-6)
    assert cov[2, 2] == pytest.approx(kappa / (n * 0.4), rel=1e-6)
    # an exact camera (σ 0): the curvature in (x, y, heading) alone, plus the floor
    exact = marginal_covariance(H, n_points=n, steps=steps, kappa=kappa, prior_sigma=np.zeros(3),
                                floor=(0.5, 0.5, 0.1))
    np.testing.assert_allclose(exact, np.linalg.inv(-H[:3, :3] * n / kappa) + np.diag([0.25, 0.25, 0.01]),
                               rtol=1e-9)


def _tracked_fix(rng: int):
    """A view of the demo map's next season by a camera tilted 1° off the told one, polished
    from a prediction 20 m off (the tracker's box search); the matcher, the fix, the truth."""
    ortho = make_ortho("demo")
    season = demo_map(season=1)
    gen = np.random.default_rng(rng)
    x, y, h = sample_pose(season, CAM, rng=gen)
    img = render_view(season, CAM.with_attitude(81.0, 0.0), x=x, y=y, heading_deg=h)
    m = _matcher(ortho, CAM, "pso", {}).for_tracking(heading_gate_deg=30.0)
    box = np.array([[x - 30.0, x + 70.0], [y - 50.0, y + 50.0]])
    return m, m.run(img, heading_deg=h, box=box), img, box, (x, y, h)


@pytest.mark.parametrize("rng", [3])
def test_the_chain_rule_hessian_gives_the_covariance_central_differences_give(rng):
    m, (r, _), img, _, _ = _tracked_fix(rng)
    _, every, _ = m._view_points(img, coarse=False)
    view = every.subsample(800)
    a = r.attitude
    pose = np.array([r.x, r.y, r.heading_deg, a.tilt_deg, a.roll_deg, a.height_scale])
    cell = m.ortho.cell_m
    steps = np.array([cell, cell, 0.5, *camera_steps(m.camera, cell, m._reach)])
    H, n = pose_hessian(m.ortho.level(1), m.polisher, view, pose, steps[3:])
    assert n > 0.95 * len(view)

    def f(p):  # the fine score of one full pose: its camera's own re-projection of the view
        return OrientedFitness(m.ortho.level(1), m.polisher.corrected_view(view, p[3:]))(p[None, :3])[0]

    ref = np.zeros((6, 6))
    E = np.diag(steps)
    for i in range(6):
        for j in range(6):
            ref[i, j] = (f(pose + E[i] + E[j]) - f(pose + E[i] - E[j]) - f(pose - E[i] + E[j])
                         + f(pose - E[i] - E[j])) / (4 * steps[i] * steps[j])
    prior = np.array([1.5, 1.5, 0.075])
    kw = dict(n_points=n, steps=steps, kappa=m.calibration.kappa, prior_sigma=prior, floor=(cell / 2, cell / 2, 0.1))
    sd, sd_ref = np.sqrt(np.diag(marginal_covariance(H, **kw))), np.sqrt(np.diag(marginal_covariance(ref, **kw)))
    np.testing.assert_allclose(sd, sd_ref, rtol=0.2)
    assert np.allclose(r.covariance, marginal_covariance(H, **kw), rtol=1e-6)  # what the matcher reports


@pytest.mark.parametrize("rng", [3, 4])
def test_a_tracked_fix_reports_the_tilt_ambiguity_along_its_heading(rng):
    m, (r, _), img, box, (x, y, h) = _tracked_fix(rng)
    assert math.hypot(r.x - x, r.y - y) < 40.0  # found (a degree of tilt moves it ~9 m)
    cov = np.asarray(r.covariance, float)
    w, V = np.linalg.eigh(cov[:2, :2])
    along = np.degrees(np.arctan2(V[1, 1], V[0, 1]))
    # the larger axis lies along the heading (a tilt moves the view along it) ...
    assert abs(((along - r.heading_deg) + 90.0) % 180.0 - 90.0) < 25.0
    # ... and is about as long as the tilt prior makes it: 1.5° from 500 m at 80° ≈ 13.5 m
    assert 0.6 * 13.5 < math.sqrt(w[1]) < 2.0 * 13.5
    # the same fix with the camera held at the polished values claims far less
    held = replace(m, settings=replace(m.settings, camera_covariance=False))
    r_held, _ = held.run(img, heading_deg=h, box=box)
    assert (r_held.x, r_held.y) == (r.x, r.y)  # the option changes the covariance only
    assert math.sqrt(np.linalg.eigvalsh(np.asarray(r_held.covariance)[:2, :2])[-1]) < 0.6 * math.sqrt(w[1])


def test_camera_covariance_is_a_declared_switch():
    from mapmatch.errors import PluginError
    from mapmatch_aerial.plugin import OPTIONS

    assert "camera_covariance" in OPTIONS
    with pytest.raises(PluginError, match="camera_covariance must be true or false"):
        _matcher(make_ortho("demo"), CAM, "pso", {"camera_covariance": "maybe"})
    assert _matcher(make_ortho("demo"), CAM, "pso", {"camera_covariance": False}).settings.camera_covariance is False
