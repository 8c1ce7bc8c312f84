"""The soccer-field renderer draws the field where ``conventions.md`` says it is.

Line and carpet positions are checked through ``Camera.project`` (the conventions'
formula), the worked values of the conventions' table, and the renderer's own
ground-truth oracle ``visible_line_points``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera
from mapmatch_soccer_field.field import field_model
from mapmatch_soccer_field.sim import Scene, render_frame, visible_line_points

SPL = field_model("spl")
WORKED = dict(width=640, height=480, fx=320.0, fy=320.0, cx=319.5, cy=239.5, height_m=0.6, tilt_deg=30.0)
CAM = Camera(**WORKED)
CLEAN = Scene(robots=0, ball=False, noise_sigma=1.0)  # nothing stands in front of the lines


def white(px: np.ndarray) -> np.ndarray:
    """Bright and unsaturated (BGR rows, any leading shape)."""
    px = px.astype(int)
    return (px.min(axis=-1) > 160) & (px.max(axis=-1) - px.min(axis=-1) < 45)


def green(px: np.ndarray) -> np.ndarray:
    px = px.astype(int)
    return (px[..., 1] > px[..., 2] + 25) & (px[..., 1] > px[..., 0] + 25)


def pixels(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Colours at the pixels nearest to ``uv`` (n, 2)."""
    ij = np.rint(uv).astype(int)
    return img[ij[:, 1], ij[:, 0]]


def to_field(local: np.ndarray, x: float, y: float, heading_deg: float) -> np.ndarray:
    """Camera ground frame (+x forward, +y left) to the field frame."""
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    return np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]])


def test_frame_shape_dtype_and_determinism():
    kw = dict(x=1.0, y=-0.5, heading_deg=40.0)
    a = render_frame(SPL, CAM, **kw, rng=7)
    b = render_frame(SPL, CAM, **kw, rng=7)
    c = render_frame(SPL, CAM, **kw, rng=8)
    assert a.shape == (480, 640, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert np.abs(a.astype(int) - c).mean() > 0.5  # another seed: other noise and robots


# Worked values of conventions.md, each moved to a pose that puts the ground point on a
# painted line centre: camera (dx, dy) is added to both camera and point.
WORKED_ROWS = [
    # camera x, y, heading, roll, ground point (field frame), pixel
    ((-1.03923, 1.0), 0.0, 0.0, (0.0, 1.0), (319.50, 239.50)),     # halfway line x = 0
    ((1.0, 2.5), 0.0, 0.0, (3.0, 3.0), (240.76, 163.85)),          # touch line y = 3
    ((4.0, 1.5), -60.0, 0.0, (4.5, -1.5), (442.92, 134.89)),       # goal line x = 4.5
    ((4.0, 1.5), -60.0, 5.0, (4.5, -1.5), (433.33, 124.53)),       # same, rolled 5°
]


@pytest.mark.parametrize("cam_xy, heading, roll, point, pixel", WORKED_ROWS)
def test_worked_values_land_on_white_paint(cam_xy, heading, roll, point, pixel):
    cam = CAM.with_(roll_deg=roll)
    assert SPL.distance_to_centrelines(np.array(point)) < 1e-9
    uv, _ = cam.project(np.array([point]), x=cam_xy[0], y=cam_xy[1], heading_deg=heading)
    np.testing.assert_allclose(uv[0], pixel, atol=0.01)  # the table itself
    img = render_frame(SPL, cam, x=cam_xy[0], y=cam_xy[1], heading_deg=heading, scene=CLEAN, rng=0)
    assert white(pixels(img, uv))[0], pixels(img, uv)


def test_halfway_line_band_is_centred_on_the_principal_row():
    # Ground point (1.03923, 0) ahead projects to the principal point: the halfway line,
    # 5 cm wide, is a white band about 6.7 px high centred on row 239.5.
    img = render_frame(SPL, CAM, x=-1.03923, y=1.0, heading_deg=0.0, scene=CLEAN, rng=0)
    col = img[200:280, 300:340].astype(float).mean(axis=1)  # rows 200..279, averaged
    w = white(col.astype(np.uint8))
    rows = np.flatnonzero(w) + 200
    assert 5 <= len(rows) <= 8, rows
    assert abs(rows.mean() - 239.5) <= 0.6
    assert green(col[:30].astype(np.uint8)).all() and green(col[-30:].astype(np.uint8)).all()


@pytest.mark.parametrize("pose", [(0.5, 0.5, 200.0), (-2.0, -1.0, 30.0), (3.0, 1.5, -20.0), (-3.5, 2.0, 160.0)])
def test_visible_line_points_render_white(pose):
    x, y, h = pose
    pts = visible_line_points(SPL, CAM, x=x, y=y, heading_deg=h, max_range_m=2.0)
    assert len(pts) > 20
    uv, front = CAM.project(to_field(pts, x, y, h), x=x, y=y, heading_deg=h)
    assert front.all()
    img = render_frame(SPL, CAM, x=x, y=y, heading_deg=h, scene=CLEAN, rng=1)
    px = pixels(img, uv)
    assert white(px).mean() >= 0.97
    assert not green(px).any()


def open_carpet_points(rng, x, y, h, cam, n=400):
    """Random field points well away from paint, 0.5–3 m ahead, projecting inside the image."""
    (x0, x1), (y0, y1) = SPL.carpet
    p = np.column_stack([rng.uniform(x0 + 0.2, x1 - 0.2, 20000), rng.uniform(y0 + 0.2, y1 - 0.2, 20000)])
    d = np.hypot(p[:, 0] - x, p[:, 1] - y)
    p = p[(d > 0.5) & (d < 3.0) & (SPL.distance_to_paint(p) > 0.15)]
    uv, front = cam.project(p, x=x, y=y, heading_deg=h)
    with np.errstate(invalid="ignore"):
        inside = front & (uv[:, 0] > 2) & (uv[:, 0] < cam.width - 3) & (uv[:, 1] > 2) & (uv[:, 1] < cam.height - 3)
    return uv[inside][:n]


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (-1.0, 1.5, 135.0), (1.0, -2.0, -100.0)])
def test_open_carpet_renders_green(pose):
    x, y, h = pose  # goals are over 3 m away, so none stands between camera and points
    uv = open_carpet_points(np.random.default_rng(2), x, y, h, CAM)
    assert len(uv) > 100
    img = render_frame(SPL, CAM, x=x, y=y, heading_deg=h, scene=CLEAN, rng=2)
    px = pixels(img, uv)
    assert green(px).mean() >= 0.99
    assert not white(px).any()


def test_floor_beyond_the_carpet_and_sky_are_not_green():
    x, y, h = 0.0, 3.2, 90.0  # at the touch line, looking out over the border
    img = render_frame(SPL, CAM, x=x, y=y, heading_deg=h, scene=CLEAN, rng=3)
    floor = np.column_stack([np.linspace(-1.0, 1.0, 50), np.full(50, 4.4)])  # carpet ends at 3.7
    uv, front = CAM.project(floor, x=x, y=y, heading_deg=h)
    assert front.all()
    assert not green(pixels(img, uv)).any()
    level = CAM.with_(tilt_deg=0.0)  # horizon on row 239.5: the top rows see the room
    top = render_frame(SPL, level, x=0.0, y=0.0, heading_deg=0.0, scene=CLEAN, rng=3)[:150]
    assert green(top).mean() < 0.01


def test_goal_posts_and_crossbar_are_white_where_projected():
    x, y, h = 2.5, 0.0, 0.0  # 2 m in front of the +x goal
    scene = Scene(robots=0, ball=False, background=False, noise_sigma=1.0)  # grey behind
    img = render_frame(SPL, CAM, x=x, y=y, heading_deg=h, scene=scene, rng=4)
    L, g, gh = SPL.length / 2, SPL.goal_width / 2, SPL.goal_height
    on = np.array([[L, -g, 0.2], [L, -g, 0.5], [L, g, 0.2], [L, g, 0.5], [L, 0.0, gh - 0.05], [L, 0.4, gh - 0.05]])
    uv, front = CAM.project(on, x=x, y=y, heading_deg=h)
    assert front.all() and (uv[:, 1] > 0).all()
    assert white(pixels(img, uv)).all(), pixels(img, uv)
    # 0.25 m beside the posts (inside the goal mouth, above the grass): not white
    off = np.array([[L, -g + 0.25, 0.5], [L, g - 0.25, 0.5]])
    uv_off, _ = CAM.project(off, x=x, y=y, heading_deg=h)
    assert not white(pixels(img, uv_off)).any()


def test_robot_occludes_the_line_behind_it_but_not_in_front():
    x, y, h = -2.0, 1.0, 0.0
    line = np.array([[0.0, 1.0]])  # halfway line, 2 m ahead
    uv, _ = CAM.project(line, x=x, y=y, heading_deg=h)
    torso = CAM.project(np.array([[-1.0, 1.0, 0.42]]), x=x, y=y, heading_deg=h)[0]
    scene = Scene(ball=False, noise_sigma=1.0)
    free = render_frame(SPL, CAM, x=x, y=y, heading_deg=h, scene=scene, rng=5, obstacles=[])
    near = render_frame(SPL, CAM, x=x, y=y, heading_deg=h, scene=scene, rng=5, obstacles=[(-1.0, 1.0, 0.0)])
    far = render_frame(SPL, CAM, x=x, y=y, heading_deg=h, scene=scene, rng=5, obstacles=[(1.0, 1.0, 0.0)])
    assert white(pixels(free, uv))[0]
    assert white(pixels(near, torso))[0]                 # the robot's white torso
    assert not np.array_equal(pixels(near, uv), pixels(free, uv))
    assert not white(pixels(near, uv))[0]                # its grey hips hide the line
    assert white(pixels(far, uv))[0]                     # a robot behind the line hides nothing
    assert np.abs(near.astype(int) - free).max(axis=2).astype(bool).mean() > 0.01


def test_ball_appears_as_a_small_white_and_black_blob():
    for seed in range(60):  # the ball lies at random on the field; find a seed that shows it
        kw = dict(x=0.0, y=0.0, heading_deg=0.0, rng=seed)
        a = render_frame(SPL, CAM, **kw, scene=Scene(robots=0, ball=True, noise_sigma=0.0))
        b = render_frame(SPL, CAM, **kw, scene=Scene(robots=0, ball=False, noise_sigma=0.0))
        diff = np.abs(a.astype(int) - b).max(axis=2) > 20
        if diff.sum() > 30:
            break
    else:
        pytest.fail("no seed in 60 put the ball in view")
    assert diff.mean() < 0.02  # only the ball (and its shadow) changed
    vv, uu = np.nonzero(diff)
    assert np.ptp(vv) < 60 and np.ptp(uu) < 60  # compact
    ball = a[diff]
    assert white(ball).any()
    assert (ball.max(axis=1) < 60).any()  # black patches


@pytest.mark.parametrize("cam", [CAM, CAM.with_(dist=(-0.28, 0.08, 0.001, -0.001, 0.0))], ids=["pinhole", "distorted"])
def test_visible_line_points_are_on_lines_and_in_the_image(cam):
    rng = np.random.default_rng(6)
    total = 0
    for _ in range(12):
        x, y, h = rng.uniform(-5, 5), rng.uniform(-3.5, 3.5), rng.uniform(-180, 180)
        pts = visible_line_points(SPL, cam, x=x, y=y, heading_deg=h, spacing_m=0.05, max_range_m=4.0)
        assert pts.ndim == 2 and pts.shape[1] == 2
        total += len(pts)
        if not len(pts):
            continue
        assert (np.hypot(pts[:, 0], pts[:, 1]) <= 4.0 + 1e-9).all() and (pts[:, 0] > 0).all()
        world = to_field(pts, x, y, h)
        assert SPL.distance_to_paint(world).max() < 1e-9
        assert SPL.distance_to_centrelines(world).max() < 1e-9
        uv, front = cam.project(world, x=x, y=y, heading_deg=h)
        assert front.all()
        assert (uv >= 0).all() and (uv[:, 0] <= cam.width - 1).all() and (uv[:, 1] <= cam.height - 1).all()
    assert total > 200


def test_visible_line_points_frame_orientation():
    # From (−1.03923, 1), heading 0: the halfway line runs across at forward 1.03923 and
    # the centre circle (centre (0, 0), r 0.75) lies to the right, i.e. at negative y.
    pts = visible_line_points(SPL, CAM, x=-1.03923, y=1.0, heading_deg=0.0, spacing_m=0.02, max_range_m=2.5)
    ahead = pts[np.abs(pts[:, 1]) < 0.2]
    assert len(ahead) >= 15
    np.testing.assert_allclose(ahead[:, 0], 1.03923, atol=1e-9)
    on_circle = np.abs(np.hypot(pts[:, 0] - 1.03923, pts[:, 1] + 1.0) - 0.75) < 1e-9
    mirrored = np.abs(np.hypot(pts[:, 0] - 1.03923, pts[:, 1] - 1.0) - 0.75) < 1e-9
    assert on_circle.sum() > 20 and (pts[on_circle, 1] < 0).all()
    assert mirrored.sum() < on_circle.sum() / 4  # only where the mirror meets the halfway line
    spacing = np.diff(np.sort(ahead[:, 1]))
    assert np.all(spacing < 0.021)


def test_distorted_camera_renders_lines_where_its_projection_says():
    cam = CAM.with_(dist=(-0.28, 0.08, 0.001, -0.001, 0.0))
    x, y, h = -1.5, -0.8, 25.0
    img = render_frame(SPL, cam, x=x, y=y, heading_deg=h, scene=CLEAN, rng=7)
    assert img.shape == (480, 640, 3)
    pts = visible_line_points(SPL, cam, x=x, y=y, heading_deg=h, max_range_m=2.0)
    assert len(pts) > 20
    uv, _ = cam.project(to_field(pts, x, y, h), x=x, y=y, heading_deg=h)
    assert white(pixels(img, uv)).mean() >= 0.95
    # the same points through the undistorted model land elsewhere often enough to matter
    uv0, _ = CAM.project(to_field(pts, x, y, h), x=x, y=y, heading_deg=h)
    assert np.hypot(*(uv - uv0).T).max() > 5


@pytest.mark.parametrize("cam, pose", [
    (CAM, (6.0, 4.5, 45.0)),                       # off the carpet, on the floor
    (CAM, (30.0, 0.0, 180.0)),                     # outside the room, looking back
    (CAM.with_(tilt_deg=-25.0), (0.0, 0.0, 0.0)),  # nearly all sky: a thin strip of ground
    (CAM.with_(tilt_deg=90.0), (4.5, 0.8, 90.0)),  # straight down onto a goal post
    (CAM.with_(width=97, height=61, cx=48.0, cy=30.0, fx=60.0, fy=60.0, roll_deg=20.0), (1.0, 1.0, 10.0)),
])
def test_extreme_views_do_not_crash(cam, pose):
    x, y, h = pose
    ss = 3 if cam.width < 100 else 1  # odd and large factors on the small camera only
    img = render_frame(SPL, cam, x=x, y=y, heading_deg=h, scene=Scene(supersample=ss, robots=5), rng=8)
    assert img.shape == (cam.height, cam.width, 3) and img.dtype == np.uint8
    assert img.std() > 1.0  # something was drawn (noise at least)


def test_scene_knobs_do_what_they_say():
    kw = dict(x=-1.0, y=0.5, heading_deg=-30.0, rng=9)
    base = Scene(robots=0, ball=False, noise_sigma=0.0, blur_px=0.0)
    ref = render_frame(SPL, CAM, **kw, scene=base).astype(float)
    noisy = render_frame(SPL, CAM, **kw, scene=Scene(robots=0, ball=False, noise_sigma=8.0)).astype(float)
    assert abs((noisy - ref).std() - 8.0) < 0.8
    dim = render_frame(SPL, CAM, **kw, scene=Scene(robots=0, ball=False, noise_sigma=0.0, brightness=0.5))
    assert abs(dim.mean() / ref.mean() - 0.5) < 0.03
    blurred = render_frame(SPL, CAM, **kw, scene=Scene(robots=0, ball=False, noise_sigma=0.0, blur_px=12.0))
    grad = lambda im: np.abs(np.diff(im.astype(float), axis=1)).mean() + np.abs(np.diff(im.astype(float), axis=0)).mean()
    assert grad(blurred) < 0.7 * grad(ref)
    flat = render_frame(SPL, CAM, **kw, scene=Scene(robots=0, ball=False, noise_sigma=0.0, carpet_texture=0.0,
                                                    illumination_gradient=0.0, vignetting=0.0))
    uv = open_carpet_points(np.random.default_rng(9), -1.0, 0.5, -30.0, CAM)
    assert pixels(flat, uv)[:, 1].astype(float).std() < 0.3 * pixels(ref, uv)[:, 1].astype(float).std()
    pts = visible_line_points(SPL, CAM, x=-1.0, y=0.5, heading_deg=-30.0, max_range_m=2.0)
    uvl, _ = CAM.project(to_field(pts, -1.0, 0.5, -30.0), x=-1.0, y=0.5, heading_deg=-30.0)
    worn = render_frame(SPL, CAM, **kw, scene=Scene(robots=0, ball=False, noise_sigma=0.0, line_wear=0.6))
    assert white(pixels(ref.astype(np.uint8), uvl)).mean() > 0.95
    assert white(pixels(worn, uvl)).mean() < 0.7
    with pytest.raises(MapmatchError):
        Scene(line_wear=1.5)
    with pytest.raises(MapmatchError):
        Scene(supersample=0)


def test_kidsize_field_renders_its_own_lines():
    kid = field_model("kidsize")
    x, y, h = 2.0, 0.5, 10.0
    pts = visible_line_points(kid, CAM, x=x, y=y, heading_deg=h, max_range_m=2.0)
    assert len(pts) > 20
    uv, _ = CAM.project(to_field(pts, x, y, h), x=x, y=y, heading_deg=h)
    img = render_frame(kid, CAM, x=x, y=y, heading_deg=h, scene=CLEAN, rng=10)
    assert white(pixels(img, uv)).mean() >= 0.97
