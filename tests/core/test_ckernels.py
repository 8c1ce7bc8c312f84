"""What the compiled kernels promise besides their arithmetic (which the numpy references
of each stage's tests check): clear errors on bad arguments instead of crashes, conversion
of other dtypes and layouts without copying inputs that need none, the GIL released, and
the same bits from the SSE4.1 and the baseline builds."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mapmatch.fitness import _kernels as F
from mapmatch.polish import _kernels as P
from mapmatch.search import _kernels as S

ROOT = Path(__file__).resolve().parents[2]


def test_bad_arguments_raise_clear_errors_not_crashes():
    x = np.zeros((4, 2))
    with pytest.raises(ValueError, match=r"swarm_remember: fx has shape \(3,\); its axis 0 must be 4"):
        S.swarm_remember(x, np.zeros(3), np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(ValueError, match="X must be 2-D, got 1-D"):
        F.penalised_cells(np.zeros(2), np.zeros(6), np.zeros(9, np.float32), np.zeros(1, np.int64), np.ones(1), True,
                          np.zeros(9, np.float32), np.zeros(1, np.int64), np.ones(1), 1e-9, 0.5)
    with pytest.raises(TypeError, match="base must be an integer array"):
        F.cell_scores(np.zeros(9, np.float32), np.zeros(2), np.zeros((1, 1), np.int64), np.ones((1, 1)),
                      np.zeros(2, np.int64), True)
    with pytest.raises(TypeError, match="swarm_move: x must be a float64 array, got float32"):
        S.swarm_move(np.zeros((4, 2), np.float32), np.zeros((4, 2)), x, np.zeros(4), np.zeros(2), np.zeros((2, 4, 2)),
                     0.7, 1.5, 1.5, np.zeros(2), np.ones(2), np.empty(0), 0, True)
    ro = np.zeros((4, 2))
    ro.flags.writeable = False
    with pytest.raises(TypeError, match="read-only"):
        S.swarm_move(ro, np.zeros((4, 2)), x, np.zeros(4), np.zeros(2), np.zeros((2, 4, 2)), 0.7, 1.5, 1.5,
                     np.zeros(2), np.ones(2), np.empty(0), 0, True)
    with pytest.raises(ValueError, match="a raster needs at least 2 x 2 cells"):
        P.attitude_scores(np.ones((3, 5)), np.zeros((1, 6)), np.array([30.0, 0, 0.6, 5]), np.zeros((1, 9), np.float32),
                          np.array([0.0, 0, 0.1, 2]), -1.0, np.empty(0))
    with pytest.raises(ValueError, match=r"weights must have shape \(0,\) or \(5,\)"):
        P.attitude_scores(np.ones((3, 5)), np.zeros((1, 6)), np.array([30.0, 0, 0.6, 5]), np.zeros((3, 9), np.float32),
                          np.array([0.0, 0, 0.1, 2]), -1.0, np.ones(4))
    with pytest.raises(TypeError, match="must be a real number"):
        F.missed_shares(np.zeros(9, np.float32), np.zeros(1, np.int64), np.zeros(1, np.int64), np.ones(1), "eps")


def test_an_index_outside_the_array_raises_index_error():
    wflat = np.zeros(100, np.float32)
    with pytest.raises(IndexError, match="cell_scores: an index computed from the arguments lies outside"):
        F.cell_scores(wflat, np.array([95], np.int64), np.array([[0, 10]], np.int64), np.ones((1, 2)),
                      np.zeros(1, np.int64), False)
    with pytest.raises(IndexError):
        F.missed_shares(wflat, np.array([-300], np.int64), np.array([1], np.int64), np.ones(1), 1e-9)


def test_other_dtypes_and_layouts_are_converted_and_c_contiguous_ones_are_not_copied(monkeypatch):
    rng = np.random.default_rng(0)
    wflat = rng.random(500).astype(np.float32)
    off = rng.integers(-50, 50, (1, 20))
    weights = rng.random((1, 20))
    base = rng.integers(60, 440, 30)
    want = F.cell_scores(wflat, base, off, weights, np.zeros(30, np.int64), False)
    strided = np.repeat(weights, 2, axis=1)[:, ::2]  # int32 indices, a strided weights row: converted
    got = F.cell_scores(wflat, base.astype(np.int32), off.astype(np.int32), strided, np.zeros(30, np.int16), False)
    np.testing.assert_array_equal(got, want)
    wide = np.zeros(1000)
    wide[::2] = wflat
    np.testing.assert_array_equal(F.cell_scores(wide[::2], base, off, weights, np.zeros(30, np.int64), False), want)
    copies = []  # the fast path hands the callers' arrays to C as they are
    monkeypatch.setattr(F, "_f8", lambda a: copies.append(a) or np.require(a, np.float64, "CA"))
    monkeypatch.setattr(F, "_real", lambda a: copies.append(a) or np.asarray(a))
    monkeypatch.setattr(S, "_f8", lambda a: copies.append(a) or np.require(a, np.float64, "CA"))
    F.cell_scores(wflat, base, off, weights, np.zeros(30, np.int64), False)
    X = rng.random((5, 2))
    box = np.array([[0.0, 1.0], [0.0, 1.0]])
    S.swarm_move(X, np.zeros((5, 2)), X.copy(), rng.random(5), X[0].copy(), rng.random((2, 5, 2)), 0.7, 1.5, 1.5,
                 box[:, 0], box[:, 1], np.empty(0), 0, True)
    assert copies == []


def test_the_gil_is_released_during_a_kernel():
    """Another thread runs Python code while a long kernel call runs."""
    rng = np.random.default_rng(0)
    size = 200_000
    wflat = rng.random(size).astype(np.float32)
    off = rng.integers(-1000, 1000, (1, 4000))
    base = rng.integers(1000, size - 1000, 20_000)
    hidx, weights, span = np.zeros(len(base), np.int64), rng.random((1, 4000)), {}

    def work():
        span["start"] = time.perf_counter()
        F.cell_scores(wflat, base, off, weights, hidx, False)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=work)
    inside = 0
    worker.start()
    while worker.is_alive():
        if "start" in span and "end" not in span:
            inside += 1
    worker.join()
    assert span["end"] - span["start"] > 0.02 and inside > 100, (span, inside)


def test_the_baseline_build_gives_the_same_bits():
    """The kernels run their SSE4.1 build where the CPU has one (common.h); the SSE2 build,
    forced by MAPMATCH_NATIVE_ISA=baseline, must give the same bits on a whole locate."""
    from mapmatch.fitness import _ckernels as fit
    from mapmatch.polish import _ckernels as pol

    assert {fit._isa, pol._isa} <= {"sse4.1", "baseline"}
    code = ("import json; from mapmatch import Locator; from mapmatch.testing import lines_plugin, render_lines; "
            "from mapmatch.plugins import make_registry; from mapmatch.fitness import _ckernels as f; "
            "loc = Locator('lines', registry=make_registry(entry_points=False, plugins=[lines_plugin()]), cache=False); "
            "r = loc.locate(render_lines(loc.camera, x=4.0, y=2.0, heading_deg=100.0, rng=1), heading_deg=104.0, rng=0); "
            "print(json.dumps([f._isa, r.x.hex(), r.y.hex(), r.heading_deg.hex(), r.score.hex(), r.evaluations]))")
    out = {}
    for isa in ("baseline", ""):
        env = {**os.environ, "MAPMATCH_NATIVE_ISA": isa}
        run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        out[isa] = run.stdout.strip().split("\n")[-1]
    assert '"baseline"' in out["baseline"]
    assert out["baseline"].split(",", 1)[1] == out[""].split(",", 1)[1]
