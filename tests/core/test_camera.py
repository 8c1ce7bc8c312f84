"""Projection and IPM against the worked values of conventions.md."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mapmatch.geometry import Camera, load_camera, paper_ipm
from mapmatch.errors import CameraError

from mapmatch.testing import WORKED_CAMERA

WORKED = [  # camera (x, y), heading, roll, ground point, pixel
    ((0.0, 0.0), 0.0, 0.0, (1.03923, 0.0), (319.50, 239.50)),
    ((0.0, 0.0), 0.0, 0.0, (2.0, 0.5), (240.76, 163.85)),
    ((1.0, 2.0), -60.0, 0.0, (1.5, -1.0), (442.92, 134.89)),
    ((1.0, 2.0), -60.0, 5.0, (1.5, -1.0), (433.33, 124.53)),
]


@pytest.mark.parametrize("c, heading, roll, ground, pixel", WORKED)
def test_worked_values(camera, c, heading, roll, ground, pixel):
    cam = camera.with_(roll_deg=roll)
    uv, ok = cam.project(np.array([ground]), x=c[0], y=c[1], heading_deg=heading)
    assert ok.all()
    np.testing.assert_allclose(uv[0], pixel, atol=0.006)


@pytest.mark.parametrize("c, heading, roll, ground, pixel", WORKED)
def test_ipm_of_worked_pixel_is_the_ground_point(camera, c, heading, roll, ground, pixel):
    cam = camera.with_(roll_deg=roll)
    g, ok = cam.pixels_to_ground(np.array([pixel]), heading_deg=heading)
    assert ok.all()
    np.testing.assert_allclose(g[0] + c, ground, atol=2e-4)


@pytest.mark.parametrize("dist", [None, (0.12, -0.05, 0.001, -0.002, 0.01)])
@pytest.mark.parametrize("tilt, roll", [(30.0, 0.0), (55.0, -7.0), (-5.0, 3.0), (90.0, 0.0)])
def test_ipm_inverts_projection(camera, dist, tilt, roll):
    cam = camera.with_(tilt_deg=tilt, roll_deg=roll, dist=dist)
    rng = np.random.default_rng(3)
    # ground points in view: shoot rays through random pixels, then project back
    uv = rng.uniform([20, 20], [620, 460], size=(400, 2))
    g, ok = cam.pixels_to_ground(uv, heading_deg=25.0)
    assert ok.sum() > 50
    world = g[ok] + [1.5, -0.5]
    uv2, front = cam.project(world, x=1.5, y=-0.5, heading_deg=25.0)
    assert front.all()
    np.testing.assert_allclose(uv2, uv[ok], atol=1e-6 if dist is None else 1e-3)


def test_homography_matches_projection(camera):
    H = camera.ground_homography(heading_deg=10.0)
    pts = np.array([[2.0, 0.5], [1.2, -0.7], [3.0, 1.0]])
    h = np.column_stack([pts, np.ones(3)]) @ H.T
    uv, _ = camera.project(pts, heading_deg=10.0)
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], uv, atol=1e-9)


def test_paper_equations_are_a_special_case(camera):
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 250], [639, 479], size=(200, 2))
    g, ok = camera.pixels_to_ground(uv)
    fwd, lat = paper_ipm(uv[:, 0] - camera.cx, camera.cy - uv[:, 1],
                         f=camera.fx, height_m=camera.height_m, tilt_deg=camera.tilt_deg)
    assert ok.all()
    np.testing.assert_allclose(fwd, g[:, 0], rtol=1e-9)
    np.testing.assert_allclose(-lat, g[:, 1], rtol=1e-9, atol=1e-12)


def test_points_behind_camera_are_flagged(camera):
    uv, ok = camera.project(np.array([[-1.0, 0.0], [1.0, 0.0]]))
    assert ok.tolist() == [False, True]
    assert np.isnan(uv[0]).all()


def test_pixels_above_horizon_are_invalid(camera):
    g, ok = camera.pixels_to_ground(np.array([[320.0, 0.0], [320.0, 479.0]]))
    assert ok.tolist() == [False, True]


def test_max_range(camera):
    g, ok = camera.pixels_to_ground(np.array([[320.0, 240.0], [320.0, 180.0]]), max_range_m=1.5)
    assert ok.tolist() == [True, False]


def test_camera_file_round_trip(tmp_path, camera):
    p = tmp_path / "camera.json"
    p.write_text(json.dumps({**WORKED_CAMERA, "dist": [0, 0, 0, 0, 0], "roll_deg": 2.0}))
    cam = load_camera(p)
    assert cam.roll_deg == 2.0 and cam.width == 640 and not cam.has_distortion
    assert Camera.from_dict(cam.to_dict()) == cam


@pytest.mark.parametrize(
    "change, message",
    [
        ({"fx": None}, "missing required key(s): fx"),
        ({"zoom": 2}, "unknown key(s): zoom"),
        ({"fx": float("nan")}, "'fx' must be finite"),
        ({"height_m": float("inf")}, "'height_m' must be finite"),
        ({"fx": "320"}, "'fx' must be a number"),
        ({"width": 640.5}, "'width' must be a whole number"),
        ({"height_m": -0.6}, "height_m must be positive"),
        ({"fy": 0}, "fx and fy must be positive"),
        ({"tilt_deg": -60.0}, "sees no ground"),
        ({"dist": [1, 2]}, "'dist' must be a list"),
    ],
)
def test_bad_camera(change, message):
    d = dict(WORKED_CAMERA)
    for k, v in change.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    with pytest.raises(CameraError) as exc:
        Camera.from_dict(d)
    assert message in str(exc.value)


def test_slightly_upward_camera_is_valid():
    cam = Camera.from_dict({**WORKED_CAMERA, "tilt_deg": -10.0})
    g, ok = cam.pixels_to_ground(np.array([[320.0, 479.0]]))
    assert ok.all() and g[0, 0] > 0


def test_camera_file_errors(tmp_path):
    with pytest.raises(CameraError, match="not found"):
        load_camera(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CameraError, match="not valid JSON"):
        load_camera(bad)
    arr = tmp_path / "arr.json"
    arr.write_text("[1, 2]")
    with pytest.raises(CameraError, match="JSON object"):
        load_camera(arr)


def test_the_quick_ground_check_agrees_with_the_corner_rays():
    """Cameras with the principal point anywhere, any tilt and roll: built exactly when
    some corner's ray points below the horizon (the quick check for tilt > 0 with the
    principal point inside the image never lets a camera that sees no ground through)."""
    rng = np.random.default_rng(0)
    built = 0
    for _ in range(400):
        kw = dict(width=640, height=480, fx=320.0, fy=320.0, cx=float(rng.uniform(-300, 900)),
                  cy=float(rng.uniform(-1500, 2000)), height_m=0.6, tilt_deg=float(rng.uniform(-89.0, 90.0)),
                  roll_deg=float(rng.uniform(-180.0, 180.0)))
        raw = object.__new__(Camera)  # unvalidated, to trace the corners' rays directly
        for k, v in {**kw, "dist": None}.items():
            object.__setattr__(raw, k, v)
        if raw.horizon_row_fraction() > 0:
            Camera(**kw)
            built += 1
        else:
            with pytest.raises(CameraError, match="sees no ground"):
                Camera(**kw)
    assert 100 < built < 380  # both kinds were tried


def test_absurd_camera_files_are_refused_in_one_line(tmp_path):
    from mapmatch.errors import CameraError

    base = dict(WORKED_CAMERA)
    for bad, needle in ((dict(base, fx=10**5000), "out of range"), (dict(base, width=20000, height=20000), "larger"),
                        (dict(base, fx=[[[1]]]), "must be a number")):
        with pytest.raises(CameraError, match=needle):
            Camera.from_dict(bad)
    deep = tmp_path / "deep.json"
    deep.write_text('{"a":' * 50_000 + "1" + "}" * 50_000)
    with pytest.raises(CameraError, match="characters long"):
        Camera.from_file(deep)
    nested = tmp_path / "nested.json"
    nested.write_text('{"fx":' + "[" * 20_000 + "]" * 20_000 + "}")
    with pytest.raises(CameraError):
        Camera.from_file(nested)


def test_focal_sigma_reads_writes_scales_and_is_bounded():
    from mapmatch.errors import CameraError

    cam = Camera.from_dict({**WORKED_CAMERA, "focal_sigma_px": 12.0})
    assert cam.focal_sigma_px == 12.0 and cam.to_dict()["focal_sigma_px"] == 12.0
    assert "focal_sigma_px" not in Camera.from_dict(WORKED_CAMERA).to_dict()
    if cam.width % 2 == 0 and cam.height % 2 == 0:
        assert cam.scaled(2).focal_sigma_px == 6.0  # pixels of the smaller image
    for bad in (-1.0, float("nan"), 0.51 * min(cam.fx, cam.fy), True):
        with pytest.raises(CameraError, match="focal_sigma_px"):
            Camera.from_dict({**WORKED_CAMERA, "focal_sigma_px": bad})
