"""End to end: frames from the renderer are located (the paper's 30 cm / 15° criterion)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch import ImageError, Locator, MapmatchError, NoFeaturesError
from mapmatch.geometry import angle_diff_deg
from mapmatch_soccer_field import field_model
from mapmatch_soccer_field.plugin import render

from mapmatch_soccer_field.sim import plain_frame


def _poses(rng):
    """24 poses on a grid over the field, facing the field's centre ± 60°."""
    out = []
    for x in (-3.5, -1.5, 0.5, 2.5):
        for y in (-2.0, 0.0, 2.0):
            for _ in range(2):
                px, py = x + rng.uniform(-0.4, 0.4), y + rng.uniform(-0.4, 0.4)
                h = math.degrees(math.atan2(-py, -px)) + rng.uniform(-60, 60)
                out.append((px, py, float(angle_diff_deg(h, 0.0))))
    return out


@pytest.fixture(scope="module")
def frames():
    rng = np.random.default_rng(2024)
    cam = Locator("soccer_field").camera
    out = []
    for i, (x, y, h) in enumerate(_poses(rng)):
        prior = h + rng.uniform(-20, 20)  # compass off by up to 20°
        out.append((x, y, h, prior, render(cam, x=x, y=y, heading_deg=h, rng=i)))
    return out


def _success(loc, frames):
    ok, errors = 0, []
    for i, (x, y, h, prior, img) in enumerate(frames):
        r = loc.locate(img, heading_deg=prior, rng=i)
        e, he = math.hypot(r.x - x, r.y - y), abs(angle_diff_deg(r.heading_deg, h))
        ok += e <= 0.30 and he <= 15
        errors.append(e)
        assert -1.0 <= r.score <= 1.0 and r.evaluations > 0
    return ok / len(frames), np.array(errors)


@pytest.mark.parametrize("optimiser", ["pso", "exhaustive"])
def test_default_preset_locates_rendered_frames(frames, optimiser):
    rate, err = _success(Locator("soccer_field", optimiser=optimiser), frames)
    assert rate >= 0.9, f"{optimiser}: success {rate:.0%}"
    assert np.median(err) < 0.06


def test_paper_preset_pso_and_exhaustive(frames):
    pso, _ = _success(Locator("soccer_field", preset="paper"), frames)
    exh, _ = _success(Locator("soccer_field", preset="paper", optimiser="exhaustive"), frames)
    assert exh >= 0.75 and pso >= 0.6


def test_paper_preset_spends_the_papers_budgets(frames):
    x, y, h, prior, img = frames[0]
    assert Locator("soccer_field", preset="paper").locate(img, heading_deg=prior, rng=0).evaluations == 2000
    exh = Locator("soccer_field", preset="paper", optimiser="exhaustive").locate(img, heading_deg=prior)
    assert exh.evaluations == 21600


def test_default_pso_budget_fits_2000_evaluations_with_the_polish(frames):
    """50 particles × 30 rounds for the global search; the polish of three hypotheses
    stays within the rest of the paper's 2000 evaluations."""
    loc = Locator("soccer_field")
    for k in (1, 3, 5):
        img, prior = frames[k][4], frames[k][3]
        r, tr = loc.trace(img, heading_deg=prior, rng=0)
        assert tr.optimised.evaluations == 1500
        assert 1500 < r.evaluations <= 2000


def test_same_seed_same_answer(frames):
    loc = Locator("soccer_field")
    _, _, _, prior, img = frames[5]
    a = loc.locate(img, heading_deg=prior, rng=11)
    b = loc.locate(img, heading_deg=prior, rng=11)
    assert (a.x, a.y, a.heading_deg, a.score) == (b.x, b.y, b.heading_deg, b.score)


def test_independent_plain_renderer_is_located():
    loc = Locator("soccer_field")
    field = field_model("spl")
    r = loc.locate(plain_frame(field, loc.camera, x=1.2, y=-0.7, heading_deg=150.0, rng=0), heading_deg=160.0, rng=0)
    assert math.hypot(r.x - 1.2, r.y + 0.7) < 0.1 and abs(angle_diff_deg(r.heading_deg, 150.0)) < 3


@pytest.mark.parametrize(
    "carpet, paint, background",
    [((70, 190, 80), (215, 215, 215), (40, 40, 40)),     # bright carpet, light-grey paint
     ((30, 110, 30), (255, 255, 255), (90, 90, 90)),     # dark carpet
     ((0, 128, 0), (255, 255, 255), (0, 0, 0))],         # flat colours
)
def test_other_renderers_colours(carpet, paint, background):
    loc = Locator("soccer_field")
    img = plain_frame(field_model("spl"), loc.camera, x=-1.0, y=0.8, heading_deg=-40.0, rng=3,
                      carpet=carpet, paint=paint, background=background)
    r = loc.locate(img, heading_deg=-30.0, rng=0)
    assert math.hypot(r.x + 1.0, r.y - 0.8) < 0.1 and abs(angle_diff_deg(r.heading_deg, -40.0)) < 3


def test_kidsize_field():
    loc = Locator("soccer_field", field="kidsize")
    field = field_model("kidsize")
    img = plain_frame(field, loc.camera, x=-2.0, y=1.0, heading_deg=-20.0, rng=1)
    r = loc.locate(img, heading_deg=-12.0, rng=0)
    assert math.hypot(r.x + 2.0, r.y - 1.0) < 0.3


def test_input_image_is_not_modified(frames):
    img = frames[0][4]
    before = img.copy()
    Locator("soccer_field").locate(img, heading_deg=frames[0][3], rng=0)
    np.testing.assert_array_equal(img, before)


@pytest.mark.parametrize(
    "image, exc, needle",
    [
        (np.zeros((480, 640, 3), np.int32), ImageError, "unsupported dtype int32"),
        (np.zeros((240, 320, 3), np.uint8), ImageError, "image is 320×240 but the camera is 640×480"),
        (np.zeros((480, 640, 2), np.uint8), ImageError, "must have shape"),
        (np.full((480, 640, 3), np.nan), ImageError, "NaN"),
        ("frame.png", ImageError, "numpy array"),
        (np.zeros((0, 640, 3), np.uint8), ImageError, "empty"),
        (np.zeros((480, 640, 3), np.uint8), NoFeaturesError, "no green field"),
    ],
)
def test_api_bad_images(image, exc, needle):
    with pytest.raises(exc, match=needle):
        Locator("soccer_field").locate(image, heading_deg=0.0)


def test_api_bad_heading(frames):
    with pytest.raises(MapmatchError, match="heading prior must be finite"):
        Locator("soccer_field").locate(frames[0][4], heading_deg=float("inf"))


def test_observation_reused_gives_the_same_answer(frames):
    """``Matcher.observe`` once, ``run(observed=)`` twice: the image is not looked at again and
    the answer equals a plain ``run`` on the image."""
    loc = Locator("soccer_field")
    m = loc.matcher
    x, y, h, prior, img = frames[4]
    plain = m.run(img, heading_deg=prior, rng=3)[0]
    obs = m.observe(img)
    again = m.run(np.zeros(1), heading_deg=prior, rng=3, observed=obs)[0]  # the image is not used
    assert (again.x, again.y, again.heading_deg, again.score) == (plain.x, plain.y, plain.heading_deg, plain.score)
    assert obs.top.points.shape[1] == 2 and obs.extract_ms > 0
    assert again.timings_ms["extract"] == pytest.approx(obs.extract_ms)


def test_pixel_stride_keeps_every_kth_image_diagonal(frames):
    """``pixel_stride = 2``: the top view is that of the pixels with ``u + v`` even, and the
    frame is still located."""
    import copy
    import dataclasses

    m = copy.copy(Locator("soccer_field").matcher)
    m.levelling = None  # the nominal camera's top view, to compare with the rectifier's
    thin = copy.copy(m)
    thin.settings = dataclasses.replace(m.settings, pixel_stride=2)
    x, y, h, prior, img = frames[4]
    feats = m.extractor.extract(img)
    uv = feats.uv
    even = uv[(uv[:, 0].astype(int) + uv[:, 1].astype(int)) % 2 == 0]
    expect = m.rectifier.rectify(type(feats)(even, feats.mask, feats.visible), m.camera).points
    got = thin.observe(img).top.points
    np.testing.assert_array_equal(got, expect)
    assert 0.4 < len(got) / len(m.observe(img).top.points) < 0.6
    r = thin.locate(img, heading_deg=prior, rng=0)
    assert math.hypot(r.x - x, r.y - y) <= 0.1 and abs(angle_diff_deg(r.heading_deg, h)) <= 3


def _without_second_look(loc):
    import dataclasses

    m = loc.matcher
    return dataclasses.replace(m, settings=dataclasses.replace(m.settings, retry_below=None))


@pytest.mark.parametrize("x, y, h, tilt, roll", [
    (3.48196, -0.79855, 157.054, 32.0, 0.0),
    (3.05545, -0.617986, 157.054, 32.0, 0.0),
    (3.05545, -0.617986, 157.054, 32.5, -1.0),
])
def test_second_look_finds_a_camera_tilted_more_than_its_json_says(x, y, h, tilt, roll):
    """A near line and far, unsquared lines: the levelling sees no right angle, the 2–2.5°
    of unannounced tilt stretch the top view and the first look is unsure, metres off (or,
    in the first case, 8 cm off with the tilt taken for a roll); the second look, rectified
    1.5° more tilted, finds the camera and its tilt, sure of it — within 2000 evaluations."""
    loc = Locator("soccer_field")
    img = render(loc.camera.with_(tilt_deg=tilt, roll_deg=roll), x=x, y=y, heading_deg=h, rng=0)
    first = _without_second_look(loc).locate(img, heading_deg=h + 5, rng=0)
    first_err = math.hypot(first.x - x, first.y - y)
    assert first_err > 0.07 and first.confidence < 0.9
    r = loc.locate(img, heading_deg=h + 5, rng=0)
    assert math.hypot(r.x - x, r.y - y) < min(0.1, first_err) and abs(angle_diff_deg(r.heading_deg, h)) < 2.0
    assert r.score > first.score and r.confident
    assert abs(r.attitude.tilt_deg - (tilt - 30.0)) < 0.5
    # 50 × 30 rounds and three polished hypotheses, then 25 × 12 rounds and one polish
    assert first.evaluations < r.evaluations <= 2000


def test_a_confident_first_look_is_the_answer(frames):
    loc = Locator("soccer_field")
    _, _, _, prior, img = frames[2]
    a = loc.locate(img, heading_deg=prior, rng=3)
    b = _without_second_look(loc).locate(img, heading_deg=prior, rng=3)
    assert a.confidence >= 0.9
    assert (a.x, a.y, a.heading_deg, a.score, a.evaluations) == (b.x, b.y, b.heading_deg, b.score, b.evaluations)
