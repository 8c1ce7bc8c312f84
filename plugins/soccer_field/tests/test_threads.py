"""Library hygiene: one Locator shared by threads, precomputed map reused, no global state."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.grid import MapGrid
from mapmatch_soccer_field.plugin import default_camera, render

POSES = [(-1.5, 0.8, -20.0), (2.0, -1.0, 100.0), (0.5, 2.0, 200.0), (-3.0, -2.0, 45.0)]


@pytest.fixture(scope="module")
def frames():
    cam = default_camera()
    return [render(cam, x=x, y=y, heading_deg=h, rng=i) for i, (x, y, h) in enumerate(POSES)]


def _key(r):
    second = None if r.second is None else tuple(r.second.__dict__.values())
    return (r.x, r.y, r.heading_deg, r.score, r.evaluations, r.heading_source, r.n_points, second,
            tuple(sorted(r.extra.items())))


def test_eight_threads_match_serial_bit_for_bit(frames):
    loc = Locator("soccer_field")
    jobs = [(i, img, POSES[i][2] + 5.0) for i, img in enumerate(frames)]
    serial = [_key(loc.locate(img, heading_deg=h, rng=i)) for i, img, h in jobs]

    def work(t):
        order = jobs[t % len(jobs):] + jobs[:t % len(jobs)]  # threads start on different frames
        return {i: _key(loc.locate(img, heading_deg=h, rng=i)) for i, img, h in order}

    with ThreadPoolExecutor(max_workers=8) as ex:
        results = list(ex.map(work, range(8)))
    assert len(results) == 8
    for got in results:
        assert [got[i] for i in range(len(jobs))] == serial
    # the frames really are located (not just equally wrong)
    errs = [np.hypot(s[0] - x, s[1] - y) for s, (x, y, _) in zip(serial, POSES)]
    assert np.median(errs) < 0.3, errs


def test_map_built_once_and_reused(frames, monkeypatch):
    builds = []
    real = MapGrid.from_features.__func__

    def counting(cls, *a, **kw):
        builds.append(1)
        return real(cls, *a, **kw)

    monkeypatch.setattr(MapGrid, "from_features", classmethod(counting))
    loc = Locator("soccer_field", cache=False)
    built = len(builds)  # the map (and any finer polish map) at construction
    assert 1 <= built <= 3
    grid = loc.grid
    coarse = grid.reweighted(max_d=30.0)
    r1 = loc.locate(frames[0], heading_deg=-15.0, rng=0)
    r2 = loc.locate(frames[1], heading_deg=105.0, rng=0)
    assert len(builds) == built  # no locate built a map again
    assert loc.grid is grid and loc.matcher.grid is grid
    assert grid.reweighted(max_d=30.0) is coarse  # the graduated map is cached, too
    assert r1.evaluations > 0 and r2.evaluations > 0
    assert not grid.weights.flags.writeable  # shared by threads: read-only


def test_import_configures_no_logging_and_no_global_rng():
    code = (
        "import logging, random, numpy as np\n"
        "np.random.seed(123); random.seed(7)\n"
        "s0, r0 = np.random.get_state(), random.getstate()\n"
        "root = list(logging.getLogger().handlers)\n"
        "import mapmatch, mapmatch.cli, mapmatch.tracking, mapmatch_soccer_field.plugin\n"
        "s1 = np.random.get_state()\n"
        "assert s0[0] == s1[0] and (s0[1] == s1[1]).all() and s0[2:] == s1[2:], 'numpy RNG touched'\n"
        "assert random.getstate() == r0, 'random touched'\n"
        "assert logging.getLogger().handlers == root == [], logging.getLogger().handlers\n"
        "bad = [n for n, l in logging.root.manager.loggerDict.items()\n"
        "       if n.startswith('mapmatch') and getattr(l, 'handlers', [])]\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_locate_and_track_leave_global_rng_alone(frames):
    from mapmatch.tracking import Tracker

    np.random.seed(5)
    before = np.random.get_state()[1].copy()
    loc = Locator("soccer_field")
    loc.locate(frames[0], heading_deg=-15.0, rng=None)  # even without a seed
    tr = Tracker(loc, rng=1)
    tr.step(frames[0], heading_deg=-15.0)
    tr.step(frames[0], heading_deg=-15.0, odometry=(0.0, 0.0, 0.0))
    render(default_camera(), x=0.0, y=0.0, heading_deg=0.0, rng=None)
    assert (np.random.get_state()[1] == before).all()
    assert np.random.random() == pytest.approx(np.random.RandomState(5).random_sample())


def test_a_second_locator_reads_the_map_from_the_cache(tmp_path, monkeypatch):
    """The grids come back bit for bit; nothing is built; a damaged file is rebuilt; an
    unwritable folder only means building every time."""
    from mapmatch.cache import MapCache

    cache = MapCache(tmp_path / "c")
    first = Locator("soccer_field", cache=cache)
    builds = []
    real = MapGrid.from_features.__func__
    monkeypatch.setattr(MapGrid, "from_features", classmethod(lambda cls, *a, **kw: builds.append(1) or real(cls, *a, **kw)))
    second = Locator("soccer_field", cache=cache)
    assert builds == []
    for a, b in ((first.matcher.grid, second.matcher.grid), (first.matcher.fine_grid, second.matcher.fine_grid)):
        assert np.array_equal(a.weights, b.weights) and np.array_equal(a.features, b.features)
        assert a.origin == b.origin and a.cell_m == b.cell_m and np.array_equal(a.search_bounds, b.search_bounds)
    pad = next(iter(first.matcher.fine_grid.__dict__["_distance"]))
    assert np.array_equal(first.matcher.fine_grid.distance_padded(pad), second.matcher.fine_grid.distance_padded(pad))
    for f in (tmp_path / "c" / "maps").iterdir():
        f.write_bytes(b"not a cache file")
    Locator("soccer_field", cache=cache)
    assert len(builds) >= 1  # rebuilt, no error
    ro = tmp_path / "ro"
    ro.write_text("a file where the folder should be")
    with pytest.warns(RuntimeWarning, match="cannot cache maps"):
        Locator("soccer_field", cache=MapCache(ro))
