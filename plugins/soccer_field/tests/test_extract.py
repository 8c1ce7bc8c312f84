"""Line extraction: the colour tests, the "white between green" run test and its limits."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from mapmatch.geometry import Camera
from mapmatch.errors import MapmatchError, NoFeaturesError
from mapmatch.features import line_runs
from mapmatch_soccer_field.extract import LineExtractor, line_run_limits
from mapmatch_soccer_field.plugin import DEFAULT_CAMERA

CAM = Camera.from_dict(DEFAULT_CAMERA)
GREEN = (40, 140, 40)   # BGR carpet
PAINT = (235, 235, 235)


def _brute_run_test(white, green, limit):
    """Along rows: run length ≤ the row's limit, and both cells ending the run green (border green)."""
    short = np.zeros_like(white)
    ends = np.zeros_like(white)
    for i in range(white.shape[0]):
        for j in range(white.shape[1]):
            if not white[i, j]:
                continue
            a = j
            while a - 1 >= 0 and white[i, a - 1]:
                a -= 1
            b = j
            while b + 1 < white.shape[1] and white[i, b + 1]:
                b += 1
            short[i, j] = b - a + 1 <= limit[i]
            ends[i, j] = (a == 0 or green[i, a - 1]) and (b == white.shape[1] - 1 or green[i, b + 1])
    return short, ends


@pytest.mark.parametrize("seed", range(4))
def test_line_runs_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    white = rng.random((9, 13)) < 0.55
    green = (rng.random((9, 13)) < 0.6) & ~white
    lim = rng.integers(1, 4, 9).astype(np.int16)  # a limit per row
    short, ends = line_runs(white, green, lim, 1)
    bs, be = _brute_run_test(white, green, lim)
    assert (short[white] == bs[white]).all() and (ends[white] == be[white]).all()
    assert not short[~white].any() and not ends[~white].any()
    # down the columns: each cell keeps its own row's limit
    short, ends = line_runs(white, green, lim, 0)
    bs, be = _brute_run_test(white.T, green.T, np.full(13, 99))
    assert (ends[white] == be.T[white]).all()
    length = np.zeros(white.shape, int)  # each white cell's vertical run length, the slow way
    for c in range(13):
        for r in range(9):
            if white[r, c]:
                a = b = r
                while a > 0 and white[a - 1, c]:
                    a -= 1
                while b < 8 and white[b + 1, c]:
                    b += 1
                length[r, c] = b - a + 1
    assert (short[white] == (length <= lim[:, None])[white]).all()
    assert 0 < short[white].mean() < 1  # the case is not trivial


def test_run_limits_follow_the_ground_scale():
    """Pinned: at the principal row (ground 0.6 / tan 30° = 1.039 m ahead) a horizontal
    pixel spans (1.039² + 0.36)^½ / 320 = 3.75 mm, so a 5 cm line is 13.3 px wide; with
    factor 2 and 3 px slack the limit is 29.7 px, 15 at step 2."""
    lim = line_run_limits(CAM, line_width_m=0.05, factor=2.0, slack_px=3.0, step=2)
    row = int(round(CAM.cy))
    k = (row - lim.row0) // lim.step
    d = np.hypot(0.6 / np.tan(np.radians(30.0)), 0.6)
    m_h = d / CAM.fx
    # the limit uses the nearest of three columns of the row: the centre one
    assert lim.horizontal[k] == int(np.ceil((2 * 0.05 / m_h + 3.0) / 2))
    assert lim.horizontal[k] == 15
    # farther rows (smaller v) allow shorter runs, far rows foreshorten vertically
    assert lim.horizontal[0] < lim.horizontal[-1]
    assert lim.vertical[0] < lim.horizontal[0]  # far lines are foreshortened vertically
    # rows seeing nothing nearer than max_range are not tested
    far = CAM.pixels_to_ground(np.array([[CAM.cx, lim.row0 - 1.0]]))[0][0]
    assert not np.hypot(*far) <= 5.0


def _frame() -> np.ndarray:
    img = np.zeros((480, 640, 3), np.uint8)
    img[:] = GREEN
    img[:60] = (90, 90, 90)                                   # a grey wall above the carpet
    cv2.rectangle(img, (200, 10), (300, 50), PAINT, -1)       # a white ad on the wall
    cv2.line(img, (0, 300), (639, 300), PAINT, 8)              # a painted line across the view
    cv2.rectangle(img, (450, 150), (520, 290), PAINT, -1)      # a white robot body on the carpet
    cv2.rectangle(img, (560, 170), (574, 199), (70, 70, 70), -1)  # a grey knee ...
    cv2.rectangle(img, (560, 200), (574, 289), PAINT, -1)        # ... on a thin white shin
    cv2.line(img, (100, 479), (200, 320), PAINT, 6)              # a line running away from the camera
    return img


def test_between_green_keeps_lines_and_drops_blobs_and_walls():
    img = _frame()
    plain = LineExtractor().extract(img).mask
    runs = LineExtractor.for_camera(CAM).extract(img).mask
    line = np.zeros_like(plain)
    line[296:305] = True
    robot = np.zeros_like(plain)
    robot[150:291, 450:521] = True
    leg = np.zeros_like(plain)
    leg[200:290, 560:575] = True
    # the colour test alone takes the robot (and, through the field hull, nothing of the wall here)
    assert plain[robot].mean() > 0.9
    assert runs[robot & ~line].mean() < 0.05
    assert runs[leg].mean() < 0.1  # a block row at its foot may pass
    assert runs[line].mean() > 0.9
    along = np.zeros_like(plain)
    cv2.line(along.view(np.uint8), (100, 479), (200, 320), 1, 2)
    assert runs[along.astype(bool)].mean() > 0.9
    assert not runs[:60].any()


def test_min_channel_test_finds_a_thin_far_line_the_hsv_test_misses():
    """A sub-pixel line blended 40 % into the carpet: saturation too high for the HSV test,
    min(B, G, R) still well above the carpet's."""
    img = np.zeros((480, 640, 3), np.uint8)
    img[:] = GREEN
    mix = (0.4 * np.array(PAINT) + 0.6 * np.array(GREEN)).astype(np.uint8)
    img[150] = mix
    hsv = LineExtractor(open_px=0)
    with pytest.raises(NoFeaturesError):
        hsv.extract(img)
    found = LineExtractor.for_camera(CAM).extract(img).mask
    assert found[150].mean() > 0.95
    assert found.sum() == found[150].sum()


def test_unknown_white_test_is_rejected():
    with pytest.raises(MapmatchError, match="white_test"):
        LineExtractor(white_test="bright")


def test_halo_drops_the_short_corners_of_a_robot_and_keeps_lines_away_from_it():
    img = np.zeros((480, 640, 3), np.uint8)
    img[:] = GREEN
    cv2.line(img, (0, 300), (639, 300), PAINT, 8)  # a line, far from the robot
    foot = np.array([[380, 380], [520, 350], [580, 450], [420, 475]], np.int32)
    cv2.fillConvexPoly(img, foot, PAINT)  # a robot's foot, seen from above at an angle
    body = np.zeros(img.shape[:2], bool)
    cv2.fillConvexPoly(body.view(np.uint8), foot, 1)
    near_body = cv2.dilate(body.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    line = np.zeros_like(body)
    line[296:305] = True
    bare = LineExtractor.for_camera(CAM, halo_blocks=0).extract(img).mask
    halo = LineExtractor.for_camera(CAM, halo_blocks=3).extract(img).mask
    # the foot's pointed corners pass as short white runs; the halo takes off the rims that
    # touch the rejected body (a corner wider than the halo keeps its tip)
    assert bare[near_body].sum() > 1000
    assert halo[near_body].sum() < 0.5 * bare[near_body].sum()
    assert not (halo & ~bare).any()
    assert halo[line].mean() > 0.9 and halo[line].sum() == bare[line].sum()


def test_visible_ground_is_carpet_and_paint_not_robots():
    img = _frame()
    feats = LineExtractor.for_camera(CAM).extract(img)
    vis = feats.visible
    assert vis is not None and vis.shape == img.shape[:2]
    assert vis[400:470, 300:400].all()          # bare carpet
    assert vis[296:305, 0:440].all()            # paint
    assert not vis[170:270, 465:505].any()      # inside the robot's body
    assert not vis[5:55].any()                  # the wall
    assert LineExtractor().extract(img).visible is None  # the paper's extractor reports none


def _patched_carpet(seed=0):
    """Carpet of min-channel 40 with a brighter patch (min-channel 95, every 7th pixel 100:
    the texture's brightest pixels) and a paint line across both, 640 × 480."""
    img = np.empty((480, 640, 3), np.uint8)
    img[:] = GREEN
    patch = (slice(120, 360), slice(240, 480))
    img[patch] = (95, 200, 95)
    speck = np.zeros((480, 640), bool)
    speck[patch] = np.random.default_rng(seed).random((240, 240)) < 1 / 7
    img[speck] = (100, 205, 100)
    img[236:244, :] = PAINT
    return img, speck


def test_carpet_blocks_judge_a_brighter_patch_against_its_own_carpet():
    img, speck = _patched_carpet()
    plain = LineExtractor(white_test="min_channel", open_px=0).extract(img).mask
    local = LineExtractor(white_test="min_channel", open_px=0, carpet_blocks=16).extract(img).mask
    line = np.zeros_like(plain)
    line[236:244, 8:-8] = True  # (the field's hull, found on a 4× smaller mask, ends short of the image's edge)
    # one level for the image: the patch (95 > 40 + 43) passes as paint; its own carpet's
    # level (95 + 32) drops it and its specks, and the line stays whole in both
    assert plain[speck].all() and plain[160:200, 280:440].all()
    assert not local[speck & ~line].any() and not local[160:200, 280:440].any()
    assert plain[line].all() and local[line].all()


def test_carpet_blocks_change_nothing_on_an_even_carpet():
    img, _ = _patched_carpet()
    img[120:360, 240:480] = GREEN
    img[236:244, :] = PAINT
    noisy = np.clip(img.astype(int) + np.random.default_rng(1).integers(-6, 7, img.shape), 0, 255).astype(np.uint8)
    a = LineExtractor(white_test="min_channel", open_px=0).extract(noisy)
    b = LineExtractor(white_test="min_channel", open_px=0, carpet_blocks=16).extract(noisy)
    assert np.array_equal(a.mask, b.mask) and np.array_equal(a.uv, b.uv)


@pytest.mark.parametrize("bad", [0, -3, 2.5, "16", True])
def test_carpet_blocks_must_be_a_positive_integer(bad):
    with pytest.raises(MapmatchError, match="carpet_blocks"):
        LineExtractor(white_test="min_channel", carpet_blocks=bad)


@pytest.mark.parametrize("bad", [-1.0, 255.0, float("nan"), "35", None])
def test_carpet_rise_must_be_a_level(bad):
    with pytest.raises(MapmatchError, match="carpet_rise"):
        LineExtractor(white_test="min_channel", carpet_blocks=16, carpet_rise=bad)


def test_default_preset_judges_carpet_per_block_in_the_global_look_only():
    from mapmatch.locator import Locator

    m = Locator("soccer_field", camera=CAM, preset="default").matcher
    assert m.extractor.carpet_blocks == 16 and m.extractor.carpet_rise == 10.0 and m.extractor.carpet_fall == 10.0
    assert m.tracking_extractor.inner.carpet_blocks is None  # the tracked frames' look
    assert Locator("soccer_field", camera=CAM, preset="paper").matcher.extractor.carpet_blocks is None


def test_line_runs_take_any_integer_limit_and_truthy_masks():
    rng = np.random.default_rng(1)
    white = rng.random((9, 13)) < 0.55
    green = (rng.random((9, 13)) < 0.6) & ~white
    lim = rng.integers(1, 4, 9)
    want = line_runs(white, green, lim.astype(np.int64), 1)
    for other in (lim.astype(np.int16), lim.astype(np.uint8), lim + 0.5, lim.astype(np.uint64)):
        got = line_runs(white, green, other, 1)
        assert all(np.array_equal(a, b) for a, b in zip(got, want))
    for w, g in ((white.astype(np.uint8), green.astype(float)), (np.asfortranarray(white), green)):
        assert all(np.array_equal(a, b) for a, b in zip(line_runs(w, g, lim, 1), want))
    with pytest.raises(ValueError, match="limit has shape"):
        line_runs(np.zeros((3, 4), bool), np.zeros((3, 4), bool), np.ones(2, np.int16), 0)


def test_yuv422_frames_are_read_as_the_nao_delivers_them():
    from mapmatch.imageio import check_image, yuv422_to_bgr

    img = _frame()
    b, g, r = (img[:, :, i].astype(float) for i in range(3))
    # BT.601 studio range, as a camera's YUYV 4:2:2 holds it: Y per pixel, U and V per pair
    y = 16 + 0.257 * r + 0.504 * g + 0.098 * b
    u = 128 - 0.148 * r - 0.291 * g + 0.439 * b
    v = 128 + 0.439 * r - 0.368 * g - 0.071 * b
    packed = np.empty((480, 640, 2), np.uint8)
    packed[:, :, 0] = np.rint(y)
    packed[:, 0::2, 1] = np.rint(u.reshape(480, 320, 2).mean(axis=2))
    packed[:, 1::2, 1] = np.rint(v.reshape(480, 320, 2).mean(axis=2))
    bgr = check_image(packed)
    assert bgr.shape == img.shape and np.array_equal(bgr, yuv422_to_bgr(packed))
    assert np.abs(bgr.astype(int) - img.astype(int)).mean() < 4  # the chroma halved, little else
    a = LineExtractor.for_camera(CAM).extract(img).mask
    b = LineExtractor.for_camera(CAM).extract(bgr).mask
    assert (a & b).sum() > 0.95 * a.sum()


def test_every_threshold_is_a_declared_option_reachable_from_the_locator(tmp_path):
    from mapmatch.locator import Locator
    from mapmatch_soccer_field.extract import describe_options

    opts = {d["name"]: d for d in describe_options()}
    assert {"min_channel_margin", "carpet_blocks", "boundary", "upright", "run_factor", "paint_max_sat"} <= set(opts)
    assert opts["run_slack_px"]["unit"] == "px" and opts["line_width_m"]["unit"] == "m"
    loc = Locator("soccer_field", camera=CAM, min_channel_margin=0.3, run_slack_px=4.0, cache=False)
    assert loc.matcher.extractor.min_channel_margin == 0.3 and loc.matcher.extractor.run_slack_px == 4.0
    # the tracked frames' half-size look counts pixels of the half-size image
    assert loc.matcher.tracking_extractor.inner.run_slack_px == 2.0
    cfg = tmp_path / "lines.toml"
    cfg.write_text('min_channel_margin = 0.25\nboundary = "hull"\n', encoding="utf-8")
    loc = Locator("soccer_field", camera=CAM, extractor=str(cfg), cache=False)
    assert loc.matcher.extractor.min_channel_margin == 0.25 and loc.matcher.extractor.boundary == "hull"
    with pytest.raises(MapmatchError, match="min_channel_margin must be a number in \\[0, 1\\]"):
        Locator("soccer_field", camera=CAM, min_channel_margin=2.0, cache=False)
    with pytest.raises(MapmatchError, match="has no option"):
        Locator("soccer_field", camera=CAM, min_chanel_margin=0.3, cache=False)
    for bad in (True, 3, [1.0]):  # neither a table nor a path (found by the fuzz campaign)
        with pytest.raises(MapmatchError, match="extractor must be a table of options or the path"):
            Locator("soccer_field", camera=CAM, extractor=bad, cache=False)


def test_carpet_tops_equal_the_column_scan():
    from mapmatch_soccer_field.extract import _carpet_tops

    def scan(green, gap):  # up each column from the bottom, until a gap longer than ``gap``
        rows, cols = green.shape
        out = []
        for c in range(cols):
            top, run = -1, 0
            for r in range(rows - 1, -1, -1):
                run = 0 if green[r, c] else run + 1
                if run > gap:
                    break
                if green[r, c]:
                    top = r
            if top >= 0:
                out.append((c, top))
        return out

    rng = np.random.default_rng(0)
    for _ in range(200):
        g = rng.random((30, 20)) < rng.uniform(0.3, 0.9)
        gap = int(rng.integers(1, 6))
        want = scan(g, gap)
        got = _carpet_tops(g, gap)
        assert [tuple(p) for p in got[:-2]] == want
        if want:
            assert got[-2:].tolist() == [[want[0][0], 29], [want[-1][0], 29]]


def test_a_lone_rejected_block_grows_no_halo_a_region_does():
    from mapmatch_soccer_field.extract import LineExtractor, RunLimits

    w = np.zeros((20, 20), bool)   # blocks of 2 × 2 pixels
    w[5, 5] = True                 # a lone block that fails the run test (where two lines cross)
    w[14:18, 10:16] = True         # a region that fails it (a robot)
    w[3, :] = w[12, :] = True      # two lines across the view, near each
    vertical = np.zeros(20, np.int16)
    vertical[[3, 12]] = 2          # only the lines' rows allow a run
    limits = RunLimits(0, 2, vertical, np.zeros(20, np.int16))
    white = (np.kron(w, np.ones((2, 2))) * 255).astype(np.uint8)
    green = 255 - white
    out = {m: LineExtractor._between_green(green, white, limits, 2, halo_min=m) > 0 for m in (1, 2, 3)}
    line1, line2 = out[1][6:8], out[2][6:8]
    assert not line1[:, 6:16].any() and line2.all()   # the lone block's halo (min 1) cut the first line
    assert np.array_equal(out[2], out[3])             # the one-pass path for 2 equals the labelling
    assert not out[2][24:26, 16:36].any() and out[2][24:26, :12].all()  # the region's halo cuts the second


def test_paint_sat_ratio_refuses_a_sunlit_patch_and_keeps_the_lines_in_it():
    """A patch of sun: the carpet there far brighter yet still green (saturation 0.66 of the
    carpet's), a line crossing it brighter still and grey. With one level for the image the
    patch passes as paint; refused above 0.6 of the carpet's saturation, only the line stays
    (with carpet_blocks the cap holds in and beside the sunlit blocks only)."""
    img = np.zeros((480, 640, 3), np.uint8)
    img[:] = (40, 140, 40)  # carpet: saturation 181
    img[120:360, 240:480] = (130, 250, 130)  # sunlit: saturation 122, min channel 130
    img[236:244, :] = (205, 210, 205)
    img[236:244, 240:480] = (245, 250, 245)  # the line in the sun
    plain = LineExtractor(white_test="min_channel", open_px=0).extract(img).mask
    capped = LineExtractor(white_test="min_channel", open_px=0, paint_sat_ratio=0.6).extract(img).mask
    line = np.zeros_like(plain)
    line[236:244, :] = True
    assert plain[160:200, 280:440].all() and plain[236:244, 8:-8].all()
    assert not capped[~line].any() and capped[236:244, 8:-8].all()
    # a line's blurred rim away from the sun (0.7 of the carpet's saturation, bright enough for
    # paint): refused by the cap over the whole image, kept when only the sunlit blocks are capped
    img[400:404, 20:620] = (100, 200, 100)
    whole = LineExtractor(white_test="min_channel", open_px=0, paint_sat_ratio=0.6).extract(img).mask
    blocks = LineExtractor(white_test="min_channel", open_px=0, paint_sat_ratio=0.6, carpet_blocks=16).extract(img).mask
    assert not whole[400:404, 40:600].any() and blocks[400:404, 40:600].all()
    assert not blocks[160:200, 280:440].any() and blocks[236:244, 8:-8].all()
    with pytest.raises(MapmatchError, match="paint_sat_ratio"):
        LineExtractor(white_test="min_channel", paint_sat_ratio=1.5)


def test_default_preset_caps_paint_saturation():
    from mapmatch.locator import Locator

    assert Locator("soccer_field", camera=CAM).matcher.extractor.paint_sat_ratio == 0.6


@pytest.mark.parametrize("k", range(1, 9))
def test_block_pooling_equals_a_dilation_read_every_kth_pixel(k):
    from mapmatch_soccer_field.extract import _pool

    rng = np.random.default_rng(k)
    for h, w in ((1, 1), (k, k), (37, 53), (378, 640), (5 * k + 1, 3 * k - 1 if k > 1 else 7)):
        for density in (0.0, 0.002, 0.05, 1.0):
            mask = ((rng.random((h, w)) < density) * 255).astype(np.uint8)
            ref = cv2.dilate(mask, np.ones((k, k), np.uint8), anchor=(0, 0))[::k, ::k] > 0
            got = _pool(mask, k)
            assert got.shape == (-(-h // k), -(-w // k)) and np.array_equal(got, ref)
            if density == 0.002 and mask.any():  # a lone set pixel still marks its block
                r, c = np.argwhere(mask)[0]
                assert got[r // k, c // k]


def test_a_robot_cut_by_the_image_edge_does_not_pass_for_paint():
    """A NAO bottom camera (0.41 m high, 40° down) on bare carpet, another robot's feet at the
    image's top-left corner: the run test takes the edge for carpet, so the feet's rims pass
    (180 pixels) unless the blocks near an object the edge cuts are dropped (6 left of them).
    Paint pays a little: where a line the run test rejects (a diagonal one, across the
    image's corner) meets another at the edge, 258 of 9217 line pixels go."""
    from mapmatch_soccer_field import field_model
    from mapmatch_soccer_field.plugin import PRESETS
    from mapmatch_soccer_field.sim import Scene, render_frame
    from mapmatch_soccer_field.sim.profiles import PROFILES

    cam = PROFILES["nao-v6-bottom"].nominal()
    opts = {k: v for k, v in PRESETS["default"]["extractor"].items() if k != "between_green"}
    plain = LineExtractor.for_camera(cam, **opts)
    assert plain.edge_cut_blocks == 0  # off in the preset: it costs the real walks and the top camera frames
    cut = replace(plain, edge_cut_blocks=6)
    spl, scene = field_model("spl"), Scene(robots=0, ball=False)

    def pixels(ext, img):
        try:
            return int(ext.extract(img).mask.sum())
        except NoFeaturesError:
            return 0

    pose = dict(x=-0.68, y=0.59, heading_deg=99.5)  # no paint within the camera's 1.25 m
    bare = render_frame(spl, cam, **pose, scene=scene, rng=0, obstacles=[])
    assert pixels(plain, bare) == 0
    feet = render_frame(spl, cam, **pose, scene=scene, rng=0, obstacles=[(-1.167, 1.278, 149.1)])
    assert pixels(plain, feet) > 150
    assert pixels(cut, feet) <= 10
    line = render_frame(spl, cam, x=2.0, y=1.5, heading_deg=0.0, scene=scene, rng=0, obstacles=[(-3.0, -2.0, 0.0)])
    assert pixels(plain, line) > 5000 and pixels(cut, line) >= 0.95 * pixels(plain, line)
    with pytest.raises(MapmatchError, match="edge_cut_blocks"):
        LineExtractor.for_camera(cam, edge_cut_blocks=-1)


def _tinted_reference(white, sat, carpet, ratio, least):
    """The tinted-core test written out on the whole image: label every 8-connected piece,
    refuse those whose core (the 5 × 5 erosion) holds ≥ least² pixels, most of them more
    saturated than ratio × the carpet's median saturation (its 1/16 sample)."""
    carpet_s = np.median(sat[::4, ::4][carpet])
    n, labels = cv2.connectedComponents(white, connectivity=8)
    core = cv2.erode(white, np.ones((5, 5), np.uint8)) > 0
    out = white.copy()
    for k in range(1, n):
        c = core & (labels == k)
        if c.sum() >= least**2 and 2 * (sat[c] > ratio * carpet_s).sum() > c.sum():
            out[labels == k] = 0
    return out


@pytest.mark.parametrize("seed", range(6))
def test_tinted_pieces_are_refused_as_on_the_whole_image(seed):
    """Pieces of every size and tint, some cut by the image's edges: the test, which labels
    only the box around the line pixels and skips the labelling when too few cores are
    tinted, refuses exactly the pieces the whole-image reference refuses."""
    rng = np.random.default_rng(seed)
    H, W = 120, 160
    sat = rng.integers(0, 40, (H, W)).astype(np.uint8)  # carpet's saturation about 20 below
    white = np.zeros((H, W), np.uint8)
    for _ in range(int(rng.integers(0, 9))):
        x, y, r = int(rng.integers(-5, W + 5)), int(rng.integers(-5, H + 5)), int(rng.integers(1, 12))
        cv2.circle(white, (x, y), r, 255, -1)
        if rng.random() < 0.5:  # a tinted object: its own colour all over
            disk = np.zeros_like(white)
            cv2.circle(disk, (x, y), r, 255, -1)
            sat[disk > 0] = rng.integers(30, 200)
    carpet = np.ones((H // 4, W // 4), bool)
    ext = LineExtractor(core_sat_ratio=0.5, core_min_px=3)
    got = ext._without_tinted(white, sat, carpet)
    np.testing.assert_array_equal(got, _tinted_reference(white, sat, carpet, 0.5, 3))
