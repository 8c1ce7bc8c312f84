"""Run a function over many items in worker processes that each build their state once.

A bench frame is cheap to describe (a pose and a few knobs) but expensive to process
(render, locate): so items travel to the workers, each worker builds its heavy state (a
``Locator`` with its map grid) once, and results come back in item order.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
import os
from typing import Any, Callable, Iterable, Iterator, Sequence

from ..errors import MapmatchError

__all__ = ["ONE_THREAD_ENV", "one_thread", "run_pool"]

# Per-process thread pools off: a bench worker is one core's worth of work, and on a busy
# machine nested thread pools make the per-frame times meaningless.
ONE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

Factory = Callable[[], Callable[[Any], Any]]

_worker_fn: Callable[[Any], Any] | None = None  # set once per worker process by _init


def one_thread() -> None:
    """Limit OpenCV to one thread in this process (the BLAS variables must be set before numpy loads)."""
    import cv2

    cv2.setNumThreads(1)


def _init(factory: Factory) -> None:
    global _worker_fn
    one_thread()
    _worker_fn = factory()


def _call(item: Any) -> Any:
    assert _worker_fn is not None, "worker not initialised"
    return _worker_fn(item)


@contextlib.contextmanager
def _env(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables for child processes started inside the block, then restore them."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_pool(factory: Factory, items: Sequence[Any] | Iterable[Any], *, workers: int = 1,
             chunksize: int = 4, block: int | None = None) -> Iterator[Any]:
    """Yield ``factory()(item)`` for every item, in item order.

    Parameters
    ----------
    factory : callable
        Picklable ``() -> fn``; called once per worker process (or once here when
        ``workers`` is 1) to build ``fn(item) -> result``.
    items : iterable
        Picklable work items.
    workers : int, keyword-only
        Worker processes; 1 runs in this process (no pickling, easy debugging).
    chunksize : int, keyword-only
        Items sent to a worker at a time.
    block : int or None, keyword-only
        If set, the workers compute ``block`` items at a time and then wait until the
        caller has taken all of them: a caller that times its own work on each result (a
        tracker) then has the cores to itself. None: the workers run ahead freely.

    Yields
    ------
    The results, in the order of ``items``.

    Notes
    -----
    Workers are *spawned* (not forked): forking a process that already runs threads
    (tqdm's monitor, OpenCV's pool) can deadlock. They start with BLAS/OpenMP limited to
    one thread and ``cv2.setNumThreads(1)``.
    """
    if workers < 1:
        raise MapmatchError(f"workers must be >= 1, got {workers}")
    if workers == 1:
        one_thread()
        fn = factory()
        for it in items:
            yield fn(it)
        return
    ctx = mp.get_context("spawn")
    with _env(ONE_THREAD_ENV):
        pool = ctx.Pool(workers, initializer=_init, initargs=(factory,))
    try:
        if block is None:
            yield from pool.imap(_call, items, chunksize=max(1, int(chunksize)))
        else:
            it = iter(items)
            while chunk := list(itertools.islice(it, max(1, int(block)))):
                # a generator resumes only when the caller asks: the pool is idle meanwhile
                yield from pool.map(_call, chunk, chunksize=max(1, int(chunksize)))
        pool.close()
    finally:
        pool.terminate()
        pool.join()
