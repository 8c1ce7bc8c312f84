"""Camera calibration: a known camera is recovered from exact views of the synthetic floor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.calibration import CalibrationSettings, CalibrationView, Landmark, calibrate_camera
from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera
from mapmatch.testing import DEMO_SEGMENTS, LineMap

TRUE = Camera.from_dict({"width": 320, "height": 240, "fx": 280.0, "fy": 280.0, "cx": 159.5, "cy": 119.5,
                         "height_m": 0.48, "tilt_deg": 14.0, "roll_deg": -1.0})
GUESS = TRUE.with_(fx=265.0, fy=265.0, height_m=0.45, tilt_deg=11.0, roll_deg=0.0)
POSES = [(1.2, 1.0, 30.0), (6.5, 4.8, -140.0), (4.0, 2.8, 95.0), (2.2, 5.0, -60.0), (6.8, 1.8, 160.0),
         (3.2, 0.7, 10.0)]


def _line_pixels(camera: Camera, pose, *, step_m: float = 0.01) -> np.ndarray:
    """Pixels of the floor's tape centre lines the camera sees at ``pose`` (within 5 m)."""
    x, y, h = pose
    pts = []
    for x0, y0, x1, y1 in DEMO_SEGMENTS:
        n = max(2, int(math.hypot(x1 - x0, y1 - y0) / step_m))
        t = np.linspace(0.0, 1.0, n)
        pts.append(np.column_stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)]))
    p = np.vstack(pts)
    p = p[np.hypot(p[:, 0] - x, p[:, 1] - y) < 5.0]
    uv, front = camera.project(p, x=x, y=y, heading_deg=h)
    uv = uv[front]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1)
    return uv[inside]


@pytest.fixture(scope="module")
def fine_grid():
    return LineMap(cell_m=0.02).grid()  # the polish of the soccer plugin reads 1 cm; 2 cm fits as well here


def _views(camera, poses=POSES, head=None):
    out = []
    for i, pose in enumerate(poses):
        cam = camera if head is None else camera.with_attitude(camera.tilt_deg + head[i][0], camera.roll_deg)
        yaw = 0.0 if head is None else head[i][1]
        uv = _line_pixels(cam, (pose[0], pose[1], pose[2] + yaw))
        out.append(CalibrationView(*pose, pixels=uv, head_deg=None if head is None else head[i], source=str(i)))
    return out


def test_line_fit_recovers_height_tilt_roll_and_focal(fine_grid):
    res = calibrate_camera(GUESS, _views(TRUE), grid=fine_grid, settings=CalibrationSettings(pose_sigma_m=0.0,
                                                                                              pose_sigma_deg=0.0))
    v = res.values
    assert v["height_m"] == pytest.approx(0.48, abs=0.01)
    assert v["tilt_deg"] == pytest.approx(14.0, abs=0.3)
    assert v["roll_deg"] == pytest.approx(-1.0, abs=0.3)
    assert v["focal_px"] == pytest.approx(280.0, abs=6.0)
    assert res.line_median_m < 0.01 and res.line_inliers > 0.9
    assert res.uncertainty == "jackknife" and all(0 < s < 5 for s in res.sigma.values())
    assert res.camera.fx == pytest.approx(v["focal_px"]) and res.camera.fy == pytest.approx(v["focal_px"])
    # the camera.json written carries how well the focal length is known
    assert res.camera.focal_sigma_px == pytest.approx(res.sigma["focal_px"])
    assert res.camera.to_dict()["focal_sigma_px"] == pytest.approx(res.sigma["focal_px"])


def test_poses_off_by_a_few_centimetres_are_corrected(fine_grid):
    off = [(x + 0.04 * (-1) ** i, y - 0.03, h + 1.5 * (-1) ** i) for i, (x, y, h) in enumerate(POSES)]
    views = [CalibrationView(*o, pixels=v.pixels, source=v.source) for o, v in zip(off, _views(TRUE))]
    res = calibrate_camera(GUESS, views, grid=fine_grid)
    assert res.values["tilt_deg"] == pytest.approx(14.0, abs=0.6)
    assert res.values["height_m"] == pytest.approx(0.48, abs=0.02)
    moved = np.array([[r["dx_m"], r["dy_m"], r["dheading_deg"]] for r in res.views])
    want = -np.array([[0.04 * (-1) ** i, -0.03, 1.5 * (-1) ** i] for i in range(len(POSES))])
    assert np.median(np.abs(moved - want), axis=0).tolist() == pytest.approx([0, 0, 0], abs=0.02 * 60)
    assert np.median(np.abs(moved[:, 2] - want[:, 2])) < 0.6


def test_head_angles_give_the_mount(fine_grid):
    head = [(-30.0, 0.0), (-25.0, 4.0), (-35.0, -3.0), (-28.0, 0.0), (-31.0, 2.0), (-27.0, -5.0)]
    mount = TRUE.with_(tilt_deg=44.0)  # 14° at a head pitch of −30°
    guess = GUESS.with_(tilt_deg=41.0)
    res = calibrate_camera(guess, _views(mount, head=head), grid=fine_grid,
                           settings=CalibrationSettings(pose_sigma_m=0.0, pose_sigma_deg=0.0))
    assert res.values["tilt_deg"] == pytest.approx(44.0, abs=0.3)
    assert res.values["roll_deg"] == pytest.approx(-1.0, abs=0.3)


def test_landmarks_alone_fit_the_camera():
    pts = np.array([[2.0, 0.5, 0.0], [2.5, -0.4, 0.0], [3.4, 0.2, 0.0], [1.6, -0.2, 0.0], [4.0, 0.9, 0.8],
                    [3.0, -1.0, 0.8], [2.8, 0.0, 0.0], [5.0, -0.5, 0.0]])
    views = []
    for x, y, h in [(0.0, 0.0, 0.0), (0.3, -0.2, 8.0), (-0.2, 0.3, -6.0)]:
        c, s = math.cos(math.radians(h)), math.sin(math.radians(h))
        world = np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1], pts[:, 2]])
        uv, _ = TRUE.project(world, x=x, y=y, heading_deg=h)
        views.append(CalibrationView(x, y, h, landmarks=tuple(Landmark(u, v, *w) for (u, v), w in zip(uv, world))))
    res = calibrate_camera(GUESS, views, settings=CalibrationSettings(pose_sigma_m=0.0, pose_sigma_deg=0.0))
    assert res.values["height_m"] == pytest.approx(0.48, abs=1e-3)
    assert res.values["tilt_deg"] == pytest.approx(14.0, abs=0.02)
    assert res.values["focal_px"] == pytest.approx(280.0, abs=0.5)
    assert res.landmark_rms_px < 0.05 and math.isnan(res.line_median_m)


def test_distortion_is_fitted_from_landmarks():
    true = TRUE.with_(dist=(-0.25, 0.06, 0.0, 0.0, 0.0))
    gx, gy = np.meshgrid(np.linspace(1.0, 4.0, 7), np.linspace(-1.5, 1.5, 7))
    ground = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    views = []
    for h in (0.0, 15.0, -15.0):
        uv, front = true.project(ground, heading_deg=h)
        ok = front & (uv[:, 0] > 0) & (uv[:, 0] < 319) & (uv[:, 1] > 0) & (uv[:, 1] < 239)
        views.append(CalibrationView(0.0, 0.0, h, landmarks=tuple(Landmark(u, v, *w) for (u, v), w
                                                                   in zip(uv[ok], ground[ok]))))
    s = CalibrationSettings(free=("height_m", "tilt_deg", "roll_deg", "focal_px", "k1", "k2"), pose_sigma_m=0.0,
                            pose_sigma_deg=0.0)
    res = calibrate_camera(GUESS, views, settings=s)
    assert res.values["k1"] == pytest.approx(-0.25, abs=0.02)
    assert res.values["focal_px"] == pytest.approx(280.0, abs=2.0)
    assert res.camera.dist[0] == pytest.approx(res.values["k1"])


@pytest.mark.parametrize("settings, match", [
    ({"free": ("height_m", "zoom")}, "calibration parameters"),
    ({"free": ()}, "calibration parameters"),
    ({"pose_sigma_m": -1.0}, "pose_sigma_m"),
    ({"scales_m": ()}, "scales_m"),
])
def test_bad_settings_are_refused(settings, match):
    with pytest.raises(MapmatchError, match=match):
        CalibrationSettings(**settings)


def test_bad_views_are_refused(fine_grid):
    with pytest.raises(MapmatchError, match="at least one view"):
        calibrate_camera(GUESS, [], grid=fine_grid)
    with pytest.raises(MapmatchError, match="neither feature pixels nor landmarks"):
        CalibrationView(0.0, 0.0, 0.0)
    with pytest.raises(MapmatchError, match="finite"):
        CalibrationView(float("nan"), 0.0, 0.0, pixels=np.zeros((3, 2)))
    with pytest.raises(MapmatchError, match="need the map's grid"):
        calibrate_camera(GUESS, _views(TRUE)[:1])
    with pytest.raises(MapmatchError, match="too few"):
        calibrate_camera(GUESS, [CalibrationView(0.0, 0.0, 0.0, landmarks=(Landmark(1.0, 2.0, 1.0, 0.0),))])
