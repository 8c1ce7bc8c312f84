"""A fixed workload that measures the machine, so that step times of different runs compare.

A shared 2-core machine's speed swings within the hour (by up to two times on the one
these benches were run on): the same tracker took 4.6 ms a step on one sequence in one run
and 2.2 ms on it in another. A run that also times a workload that never changes can be read against
it: the ratio ``step median / yardstick`` moves when the code does, not when the machine
does.

The workload is a frame's worth of the same kinds of work as a tracking step — OpenCV
passes over a 640 × 480 image, numpy calls on a few thousand numbers and a Python loop —
on data drawn from a fixed seed. **Do not change it**: its value is that it stays the same
from run to run and from commit to commit.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from ..errors import MapmatchError

__all__ = ["yardstick_ms"]

_SHAPE = (480, 640, 3)


def _data() -> tuple[np.ndarray, np.ndarray]:
    """The workload's image, shape (480, 640, 3) uint8, and numbers, shape (4000,): seed 0."""
    gen = np.random.default_rng(0)
    return gen.integers(0, 256, _SHAPE, dtype=np.uint8), gen.normal(size=4000)


def _workload(image: np.ndarray, values: np.ndarray) -> float:
    """One round: about 0.6 ms on the 2-core x86 machine of the benches in docs/benchmarks.md."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    small = cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA)
    mask = cv2.inRange(hsv, (35, 60, 25), (85, 255, 255))
    mask = cv2.dilate(mask, np.ones((5, 5), np.uint8))
    total = float(cv2.countNonZero(mask)) + float(small[0, 0, 0])
    for k in range(20):  # numpy on small arrays: per-call overhead, as in a polish
        total += float(np.sort(values[k * 200:(k + 1) * 200]).sum())
    for v in values[:1000].tolist():  # the interpreter itself
        total += v * v
    return total


def yardstick_ms(*, repeats: int = 25) -> float:
    """Median time of the fixed workload, milliseconds.

    Parameters
    ----------
    repeats : int, keyword-only
        Rounds timed (after one untimed round); the median of them is returned.

    Returns
    -------
    float
        Milliseconds per round: larger on a slower (or busier) machine.

    Raises
    ------
    ValueError
        When ``repeats`` is not a positive integer.

    Examples
    --------
    >>> yardstick_ms(repeats=3) > 0
    True
    """
    if not (isinstance(repeats, (int, np.integer)) and repeats >= 1):
        raise MapmatchError(f"repeats must be a positive integer, got {repeats!r}")
    image, values = _data()
    _workload(image, values)
    times = []
    for _ in range(int(repeats)):
        t = time.perf_counter()
        _workload(image, values)
        times.append(time.perf_counter() - t)
    return 1000.0 * float(np.median(times))
