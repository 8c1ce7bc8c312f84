"""The whole core on a synthetic map, with no plugin installed: locate, trace, track."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from mapmatch import Locator, MapmatchError
from mapmatch.contracts import Capabilities, MatcherProtocol
from mapmatch.plugins import make_registry
from mapmatch.testing import lines_plugin, render_lines
from mapmatch.tracking import Tracker, predict_pose

# views that see two directions of lines (a corner, a box, a stub): one place fits
POSES = [(2.2, 1.6, 30.0), (4.0, 2.0, 100.0), (6.5, 4.5, -120.0), (5.0, 1.5, 170.0), (1.0, 1.0, 45.0),
         (4.5, 5.0, -90.0), (6.0, 1.8, 150.0)]


@pytest.fixture(scope="module")
def loc():
    return Locator("lines", registry=make_registry(entry_points=False, plugins=[lines_plugin()]))


def test_the_registry_holds_only_what_it_was_given():
    reg = make_registry(entry_points=False, plugins=[lines_plugin()])
    assert list(reg.maps()) == ["lines"] and set(reg.optimisers()) == {"pso", "exhaustive"}


@pytest.mark.parametrize("i", range(len(POSES)))
def test_rendered_views_are_located_to_centimetres(loc, i):
    x, y, h = POSES[i]
    img = render_lines(loc.camera, x=x, y=y, heading_deg=h, rng=i)
    r = loc.locate(img, heading_deg=h + 5.0, rng=0)
    assert np.hypot(r.x - x, r.y - y) < 0.05 and abs(r.heading_deg - h) < 1.0
    assert r.score > 0.9 and r.confident and r.attitude is not None
    assert np.all(np.linalg.eigvalsh(r.covariance) > 0)


def test_the_same_seed_gives_the_same_answer_and_the_image_is_untouched(loc):
    x, y, h = POSES[0]
    img = render_lines(loc.camera, x=x, y=y, heading_deg=h, rng=0)
    before = img.copy()
    a, b = (loc.locate(img, heading_deg=h, rng=7) for _ in range(2))
    assert (a.x, a.y, a.heading_deg, a.score, a.evaluations) == (b.x, b.y, b.heading_deg, b.score, b.evaluations)
    assert np.array_equal(img, before)


def test_the_core_matcher_declares_what_a_tracker_may_use(loc):
    m = loc.matcher
    assert isinstance(m, MatcherProtocol)
    assert m.capabilities == Capabilities(search_box=True, seeds=True, position_prior=True, attitude_reading=True,
                                          observe=True, tracking_look=True, carry_attitude=True, polish=True,
                                          polish_alone=True, second_look=True)
    view = m.for_tracking(heading_gate_deg=10.0, prior_weight=0.3, wide=False)
    assert view.grid is m.grid and view.settings.hypotheses == 1 and view.settings.prior_weight == 0.3
    assert view.settings.refine_scales_m == m.settings.refine_scales_m[-1:]
    assert m.settings.hypotheses == 2  # the original is untouched


def test_trace_returns_every_stage(loc):
    x, y, h = POSES[1]
    r, tr = loc.trace(render_lines(loc.camera, x=x, y=y, heading_deg=h, rng=1), heading_deg=h, rng=0)
    assert len(tr.features.uv) > 100 and len(tr.top.points) > 100 and tr.heading.source in ("hough", "prior")
    assert tr.optimised.evaluations > 0 and tr.optimised.history  # record=True keeps the swarm's rounds


def test_a_tracker_follows_a_walk_and_recovers_from_a_kidnap(loc):
    pose, step = np.array([1.2, 1.0, 20.0]), (0.1, 0.0, 2.0)
    tr = Tracker(loc, rng=0)
    errs, modes = [], []
    for k in range(16):
        if k == 10:  # kidnapped: carried across the floor, odometry knows nothing
            pose = np.array([6.0, 1.8, 150.0])
        img = render_lines(loc.camera, x=pose[0], y=pose[1], heading_deg=pose[2], rng=100 + k)
        r = tr.step(img, heading_deg=float(pose[2]) + 3.0, odometry=None if k == 0 else step)
        errs.append(np.hypot(r.x - pose[0], r.y - pose[1]))
        modes.append(r.mode)
        pose = predict_pose(pose, step)
    assert modes[0] == "global" and modes[1:10].count("track") >= 7
    assert max(errs[:10]) < 0.05
    assert max(errs[12:]) < 0.05  # relocalised within two frames of the kidnap


def test_one_locator_serves_several_threads(loc):
    frames = [render_lines(loc.camera, x=x, y=y, heading_deg=h, rng=i) for i, (x, y, h) in enumerate(POSES[:4])]
    alone = [loc.locate(f, heading_deg=p[2], rng=3) for f, p in zip(frames, POSES)]
    with ThreadPoolExecutor(4) as ex:
        together = list(ex.map(lambda a: loc.locate(a[0], heading_deg=a[1][2], rng=3), zip(frames, POSES)))
    assert [(r.x, r.y, r.score) for r in alone] == [(r.x, r.y, r.score) for r in together]


def test_bad_input_raises_mapmatch_errors(loc):
    good = render_lines(loc.camera, x=2.2, y=1.6, heading_deg=30.0, rng=0)
    for bad, kw in ((np.zeros((10, 10, 3), np.uint8), {}), ("image", {}), (good, {"heading_deg": "north"}),
                    (good, {"heading_deg": float("nan")}), (np.zeros((240, 320, 3), np.uint8), {})):
        with pytest.raises(MapmatchError):
            loc.locate(bad, **{"heading_deg": 30.0, **kw})
    with pytest.raises(MapmatchError, match="unknown preset"):
        Locator("lines", registry=make_registry(entry_points=False, plugins=[lines_plugin()]), preset="fast")


def test_importing_the_core_configures_no_logging_and_touches_no_global_state():
    code = ("import logging, random, numpy as np\n"
            "s = np.random.get_state()[1].copy(); r = random.getstate()\n"
            "import mapmatch, mapmatch.tracking, mapmatch.testing\n"
            "assert (np.random.get_state()[1] == s).all() and random.getstate() == r\n"
            "assert not logging.getLogger().handlers and not logging.getLogger('mapmatch').handlers\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def _walk(loc, n, step, start=(1.2, 1.0, 20.0), rng0=300):
    pose, out = np.array(start, float), []
    for k in range(n):
        img = render_lines(loc.camera, x=pose[0], y=pose[1], heading_deg=pose[2], rng=rng0 + k)
        out.append((pose.copy(), img))
        pose = predict_pose(pose, step)
    return out


def test_without_odometry_the_track_keeps_up_with_a_moving_camera(loc):
    """10 cm and 2° a frame, no odometry: the process noise covers a frame's motion, so the
    polish follows the camera instead of lagging behind a stale prediction."""
    tr = Tracker(loc, rng=0, max_speed_mps=1.5, frame_s=0.08)
    errs, sig = [], []
    for k, (truth, img) in enumerate(_walk(loc, 20, (0.1, 0.0, 2.0))):
        r = tr.step(img, heading_deg=float(truth[2]) + 3.0 if k == 0 else None)
        errs.append(np.hypot(r.x - truth[0], r.y - truth[1]))
        sig.append(np.sqrt(np.linalg.eigvalsh(np.asarray(r.covariance)[:2, :2]).max()))
    assert max(errs) < 0.05, np.round(errs, 3)


def test_an_odometry_outlier_is_rejected_and_the_track_holds(loc):
    frames = _walk(loc, 8, (0.1, 0.0, 2.0))
    tr = Tracker(loc, rng=0)
    for k, (truth, img) in enumerate(frames):
        odo = None if k == 0 else ((50.0, 0.0, 0.0) if k == 4 else (0.1, 0.0, 2.0))
        r = tr.step(img, heading_deg=float(truth[2]) + 3.0, odometry=odo)
        assert r.odometry_rejected == (k == 4)
        assert np.hypot(r.x - truth[0], r.y - truth[1]) < 0.05 and r.mode == ("global" if k == 0 else "track")


def test_an_image_file_that_declares_a_gigapixel_is_refused_before_decoding(tmp_path):
    import struct
    import zlib

    from mapmatch.errors import ImageError
    from mapmatch.imageio import declared_size, read_image

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 40000, 40000, 8, 2, 0, 0, 0)) + \
        chunk(b"IDAT", zlib.compress(b"\x00" * 1000)) + chunk(b"IEND", b"")
    p = tmp_path / "bomb.png"
    p.write_bytes(png)
    assert declared_size(png) == (40000, 40000)
    with pytest.raises(ImageError, match="declares 40000 × 40000 pixels"):
        read_image(p)


def test_a_bad_rng_is_a_mapmatch_error(loc):
    img = render_lines(loc.camera, x=2.2, y=1.6, heading_deg=30.0, rng=0)
    for bad in ("abc", -1, 1.5, True):
        with pytest.raises(MapmatchError, match="rng must be"):
            loc.locate(img, heading_deg=30.0, rng=bad)
    with pytest.raises(MapmatchError, match="rng must be"):
        Tracker(loc, rng="abc")
