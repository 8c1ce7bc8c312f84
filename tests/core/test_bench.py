"""The generic bench helpers: success criterion, angle wrap-around, error summaries, reports."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from mapmatch.bench import (angle_error_deg, error_summary, percentile, position_error_m, precision_recall,
                            recovery_frames, rounds, stage_summary, success, trackable_frames)
from mapmatch.bench.arguments import BenchArgumentParser, parse_or_exit_code
from mapmatch.errors import MapmatchError
from mapmatch.bench.progress import progress
from mapmatch.bench.report import jsonable, md_table, write_report
from mapmatch.bench.runner import run_pool
from mapmatch.bench.yardstick import _data, _workload, yardstick_ms


def test_success_criterion_limits_inclusive_and_nan_fails():
    pos = np.array([0.0, 0.30, 0.3001, 0.1, 0.1, np.nan])
    head = np.array([0.0, 15.0, 1.0, 15.01, 1.0, 0.0])
    assert success(pos, head).tolist() == [True, True, False, False, True, False]


@pytest.mark.parametrize("a, b, want", [(179.0, -179.0, 2.0), (-179.5, 179.5, 1.0), (0.0, 360.0, 0.0),
                                        (10.0, 190.0, 180.0), (-90.0, 90.0, 180.0), (720.5, 0.0, 0.5),
                                        (180.0, -180.0, 0.0)])
def test_angle_error_wraps_at_180(a, b, want):
    assert angle_error_deg(a, b) == pytest.approx(want)
    assert angle_error_deg(b, a) == pytest.approx(want)


def test_angle_error_is_in_0_180():
    rng = np.random.default_rng(0)
    e = angle_error_deg(rng.uniform(-1000, 1000, 1000), rng.uniform(-1000, 1000, 1000))
    assert (e >= 0).all() and (e <= 180).all()


def test_error_summary_means_over_successful_frames():
    pos = np.array([0.10, 0.20, 0.50, np.nan])  # metres
    head = np.array([2.0, 4.0, 1.0, np.nan])
    s = error_summary(pos, head)
    assert s["frames"] == 4 and s["successes"] == 2 and s["rate"] == 0.5
    assert s["position_cm"]["mean"] == pytest.approx(15.0)
    assert s["position_cm"]["max"] == pytest.approx(20.0)
    assert s["heading_deg"]["mean"] == pytest.approx(3.0)
    assert s["position_cm_all"]["mean"] == pytest.approx(80 / 3)  # NaN left out
    m = error_summary(pos, head, mask=[False, True, True, False])
    assert m["frames"] == 2 and m["successes"] == 1 and m["position_cm"]["mean"] == pytest.approx(20.0)


def test_error_summary_without_successes_is_nan_not_crash():
    s = error_summary(np.array([1.0]), np.array([0.0]))
    assert s["successes"] == 0 and math.isnan(s["position_cm"]["mean"])


def test_position_error_and_percentile():
    assert position_error_m(3.0, 4.0, 0.0, 0.0) == pytest.approx(5.0)
    assert percentile([1, 2, 3, np.nan], 50) == 2.0
    assert math.isnan(percentile([], 50))


def test_stage_summary_median_p90():
    t = [{"extract": float(i), "total": 2.0 * i} for i in range(1, 11)]
    s = stage_summary(t)
    assert list(s) == ["extract", "total"]
    assert s["extract"]["median"] == pytest.approx(5.5) and s["extract"]["p90"] == pytest.approx(9.1)
    assert s["total"]["n"] == 10


def test_rounds_split_and_mask():
    v = np.arange(40, dtype=float)
    r = rounds(v, 20)
    assert len(r) == 20 and r[0] == 0.5 and r[-1] == 38.5
    m = rounds(v, 4, mask=v % 2 == 0)
    assert m.tolist() == [4.0, 14.0, 24.0, 34.0]
    assert len(rounds(v[:3], 20)) == 3


def test_precision_recall_and_recovery():
    pr = precision_recall([True, True, False, False], [True, False, True, False])
    assert pr["precision"] == 0.5 and pr["recall"] == 0.5
    assert math.isnan(precision_recall([False], [False])["precision"])
    ok = np.array([1, 1, 0, 0, 0, 1, 1, 0, 1, 1], bool)
    assert recovery_frames(ok, [2, 7]) == [3, 1]
    assert recovery_frames(ok, [2], horizon=2) == [None]
    # a kidnap into a view nothing locates: counted from the first frame that can be located
    ready = np.ones(len(ok), bool)
    ready[2:4] = False
    assert recovery_frames(ok, [2, 7], ready=ready) == [1, 1]
    assert recovery_frames(ok, [2], ready=np.zeros(len(ok), bool)) == [None]


def test_trackable_frames_start_at_the_first_located_view_after_each_kidnap():
    #        frame:  0  1  2  3  4  5  6  7  8  9
    ready = np.array([0, 1, 0, 1, 0, 0, 0, 1, 0, 0], bool)
    got = trackable_frames(ready, [4, 9])
    # from frame 1 on; the kidnap at 4 blinds 4-6 (lineless 2 stays trackable inside the track);
    # the one at 9 has no located view before the end
    assert got.tolist() == [False, True, True, True, False, False, False, True, True, False]
    assert not trackable_frames(np.zeros(5, bool), []).any()
    assert trackable_frames(np.ones(3, bool), [0, 1, 2]).all()


def test_report_files_and_strict_json(tmp_path):
    md = md_table(["a", "b"], [["x", 1.23456], ["y", float("nan")]])
    assert "| x | 1.23 |" in md and "n/a" in md
    paths = write_report(tmp_path / "r", markdown=md, data={"v": np.float32(1.5), "n": float("nan"),
                                                            "a": np.arange(3)})
    d = json.loads(paths["json"].read_text())
    assert d == {"v": 1.5, "n": None, "a": [0, 1, 2]}
    assert paths["markdown"].read_text().startswith("| a | b |")
    assert jsonable({1: (np.int64(2),)}) == {"1": [2]}


def test_progress_is_off_when_not_a_tty():
    buf = io.StringIO()
    assert list(progress(range(5), stream=buf)) == [0, 1, 2, 3, 4]
    assert buf.getvalue() == ""


def _square_factory():
    return lambda x: x * x


def test_run_pool_in_process_and_in_workers():
    assert list(run_pool(_square_factory, range(6), workers=1)) == [0, 1, 4, 9, 16, 25]
    assert list(run_pool(_square_factory, range(6), workers=2, chunksize=2)) == [0, 1, 4, 9, 16, 25]
    with pytest.raises(MapmatchError):
        list(run_pool(_square_factory, [], workers=0))


def _logging_factory(path):
    def fn(x):
        with open(path, "a") as fh:
            fh.write(f"{x}\n")
        return x * x
    return fn


def test_run_pool_in_blocks_waits_for_the_caller(tmp_path):
    import functools
    import time

    log = tmp_path / "done.txt"
    it = run_pool(functools.partial(_logging_factory, str(log)), range(10), workers=2, chunksize=1, block=4)
    first = next(it)
    time.sleep(0.5)  # free-running workers would have finished all ten by now
    assert first == 0
    assert len(log.read_text().split()) == 4
    assert [first, *it] == [x * x for x in range(10)]
    assert sorted(map(int, log.read_text().split())) == list(range(10))


def test_argument_errors_are_one_line_exit_2(capsys):
    ap = BenchArgumentParser(prog="bench")
    ap.add_argument("--frames", type=int)
    assert parse_or_exit_code(ap, ["--frames", "x"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("bench: error:")
    assert parse_or_exit_code(ap, ["--frames", "3"]).frames == 3


def test_yardstick_is_a_fixed_workload_timed_in_milliseconds():
    # the same data and the same answer every time: only the machine can change its time
    a, b = _data(), _data()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[0].shape == (480, 640, 3)
    assert _workload(*a) == _workload(*b)
    t = yardstick_ms(repeats=3)
    assert math.isfinite(t) and 0.0 < t < 10_000.0
    for bad in (0, -1, 2.5, "3"):
        with pytest.raises(MapmatchError, match="repeats"):
            yardstick_ms(repeats=bad)
