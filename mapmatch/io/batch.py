"""Batch runs on Dask (``dask.distributed``): many frames, each on its own, on many cores.

:func:`run_batch` sends chunks of frames to the workers of a cluster (a ``LocalCluster``
by default, or any scheduler's address), where a :class:`~._dask_worker.LocatorPlugin`
built the locator once per worker; it writes the records in input order, one per frame,
to JSON lines or Parquet. A run is resumable: frames whose record is already in the output
are skipped. A worker that dies mid-chunk has its chunk retried elsewhere (the scheduler
reschedules it); records are written once per index, so nothing is lost or duplicated.

Every frame is located as ``mapmatch locate --images`` (without ``--track``) locates it:
``rng=(seed, index)``, the same :class:`~mapmatch.io.stream.StreamLocator`, so a batch's
records equal the stream's bit for bit (the timings aside).

Needs the ``batch`` extra (``pip install 'mapmatch[batch]'``: dask, distributed, pyarrow).
"""

from __future__ import annotations

import itertools
import math
import os
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

from ..errors import MapmatchError
from .batch_output import PARQUET_COLUMNS, OrderedWriter, done_indices, output_kind, read_output
from .extras import require_extra
from .poses import Extrinsics

__all__ = ["BatchSpec", "BatchSummary", "run_batch", "throughput", "local_cluster", "WORKER_ENV", "done_indices",
           "image_items", "bag_items", "read_output", "PARQUET_COLUMNS"]

@dataclass(frozen=True)
class BatchSpec:
    """Everything a worker needs to build its locator (picklable: it travels to the workers).

    Attributes
    ----------
    plugin, camera, optimiser, preset, options
        As :class:`~mapmatch.Locator` takes them (``camera`` a ``camera.json`` mapping or
        path, None: the plugin's).
    heading_deg, attitude, seed, frame_id, extrinsics
        As :class:`~mapmatch.io.stream.StreamLocator` takes them (``extrinsics`` as
        :meth:`Extrinsics.from_spec` takes it).
    single_threaded : bool
        One OpenCV thread per worker process (one task per core).
    """

    plugin: str
    camera: Any = None
    optimiser: str = "pso"
    preset: str | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    heading_deg: float | None = None
    attitude: Mapping[str, Any] = field(default_factory=dict)
    seed: int = 0
    frame_id: str = "map"
    extrinsics: Any = None
    single_threaded: bool = True

    def build(self) -> Any:
        """The :class:`~mapmatch.io.stream.StreamLocator` (not tracking) this spec describes."""
        from ..locator import Locator
        from .stream import StreamLocator

        loc = Locator(self.plugin, camera=self.camera, optimiser=self.optimiser, preset=self.preset,
                      **dict(self.options))
        ext = None if self.extrinsics is None else Extrinsics.from_spec(self.extrinsics)
        return StreamLocator(loc, heading_deg=self.heading_deg, attitude=self.attitude, seed=self.seed,
                             frame_id=self.frame_id, extrinsics=ext)


@dataclass
class BatchSummary:
    """What a run did: frames in the input, skipped (already in the output), written, failed
    (error records), lost (chunks that failed on every retry: rerun to retry them), and
    times (``time.perf_counter`` seconds: start, workers ready, end)."""

    total: int = 0
    skipped: int = 0
    written: int = 0
    failed: int = 0
    lost: int = 0
    t_start: float = 0.0
    t_ready: float = 0.0
    t_end: float = 0.0
    workers: int = 0
    errors: list[str] = field(default_factory=list)


# ------------------------------------------------------------------- inputs
def image_items(files: Iterable[Path], *, frame_data: str | None = None) -> Iterator[dict[str, Any]]:
    """Batch items of image files (read by the workers: on a real cluster the paths must
    be visible to them), with each frame's ``--frame-data`` line."""
    lines = open(frame_data, encoding="utf-8", errors="replace") if frame_data else None
    try:
        for i, f in enumerate(files):
            line = next(lines, None) if lines is not None else None
            yield {"index": i, "source": str(f), "path": str(f), "line": line, "line_path": frame_data}
    finally:
        if lines is not None:
            lines.close()


def bag_items(frames: Iterable[Any], *, frame_data: str | None = None) -> Iterator[dict[str, Any]]:
    """Batch items of a bag's frames: the images are read here and travel to the workers."""
    lines = open(frame_data, encoding="utf-8", errors="replace") if frame_data else None
    try:
        for fr in frames:
            line = next(lines, None) if lines is not None else None
            item = {"index": fr.index, "source": fr.source, "stamp": fr.stamp, "stamp_ns": fr.stamp_ns,
                    "readings": {k: v for k, v in fr.readings.items() if k != "odometry"}, "error": fr.error,
                    "line": line, "line_path": frame_data}
            if fr.error is None:
                try:
                    item["image"] = fr.image()
                except MapmatchError as exc:
                    item["error"] = str(exc)
            yield item
    finally:
        if lines is not None:
            lines.close()


# --------------------------------------------------------------------- run
def _chunks(items: Iterable[dict[str, Any]], size: int) -> Iterator[list[dict[str, Any]]]:
    chunk: list[dict[str, Any]] = []
    for it in items:
        chunk.append(it)
        if len(chunk) >= size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def run_batch(items: Iterable[dict[str, Any]], *, spec: BatchSpec, out: str | Path, scheduler: str | None = None,
              client: Any = None, n_workers: int | None = None, chunk_size: int = 8, in_flight: int | None = None,
              on_progress: Callable[[int, int], Any] | None = None, cluster_options: Mapping[str, Any] | None = None,
              total: int | None = None) -> BatchSummary:
    """Locate every item on a Dask cluster and write one record per frame to ``out``.

    Parameters
    ----------
    items : iterable of dict
        :func:`image_items` or :func:`bag_items`, in input order.
    spec : BatchSpec, keyword-only
    out : path, keyword-only
        ``.jsonl`` or ``.parquet``; frames already in it are skipped.
    scheduler : str or None, keyword-only
        A scheduler's address (``tcp://host:8786``); None: a ``LocalCluster``.
    client : distributed.Client or None, keyword-only
        An open client instead (tests, notebooks); it is not closed.
    n_workers : int or None, keyword-only
        LocalCluster workers (default: the machine's cores), one thread each.
    chunk_size : int, keyword-only
        Frames per task.
    in_flight : int or None, keyword-only
        Chunks submitted at once (default 2 per worker thread): memory stays bounded.
    on_progress : callable or None, keyword-only
        ``on_progress(written, to_do)`` after each chunk is in.
    cluster_options : mapping or None, keyword-only
        More ``LocalCluster`` keywords.
    total : int or None, keyword-only
        The number of items, when known (progress only).

    Returns
    -------
    BatchSummary

    Raises
    ------
    MapmatchError
        For a bad output name, a scheduler that cannot be reached, or a locator that the
        workers cannot build (the error of the first).
    """
    distributed = require_extra("distributed", "batch", "mapmatch batch")
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise MapmatchError(f"chunk size must be a whole number ≥ 1, got {chunk_size!r}")
    from ._dask_worker import LocatorPlugin, locate_chunk

    out = Path(out)
    output_kind(out)
    summary = BatchSummary(t_start=time.perf_counter())
    done = done_indices(out)
    summary.skipped = len(done)
    todo = (it for it in items if it["index"] not in done)
    first = next(todo, None)
    if first is None:  # everything is done already: no cluster to start
        summary.total = total if total is not None else summary.skipped
        summary.t_ready = summary.t_end = time.perf_counter()
        return summary
    todo = itertools.chain([first], todo)
    own = client is None
    cluster = registered = None
    try:
        if own:
            client, cluster = _connect(distributed, scheduler, n_workers, cluster_options)
        name = f"mapmatch-locator-{uuid.uuid4().hex[:8]}"
        registered = name
        try:
            client.register_plugin(LocatorPlugin(spec), name=name)
        except MapmatchError as exc:
            raise MapmatchError(f"the workers cannot build the locator: {exc}") from None
        summary.workers = len(client.scheduler_info().get("workers", {}))
        summary.t_ready = time.perf_counter()
        window = in_flight or 2 * (sum(client.nthreads().values()) or 1)
        writer = OrderedWriter(out, done)
        to_do = max(0, total - len(done)) if total is not None else 0
        pending = distributed.as_completed()
        seq_of: dict[Any, tuple[int, int]] = {}
        chunks = enumerate(_chunks(todo, chunk_size))
        token = uuid.uuid4().hex[:8]

        def submit() -> None:
            nxt = next(chunks, None)
            if nxt is not None:
                seq, chunk = nxt
                # retries: a task that raised; a worker that died is rescheduled by the scheduler
                fut = client.submit(locate_chunk, chunk, name, key=f"mapmatch-chunk-{token}-{seq}", pure=False,
                                    retries=2)
                seq_of[fut] = (seq, len(chunk))
                pending.add(fut)

        for _ in range(window):
            submit()
        for fut in pending:
            seq, n = seq_of.pop(fut)
            try:
                records = fut.result()
            except Exception as exc:  # KilledWorker after its allowed failures, a bug in a task
                summary.lost += n
                summary.errors.append(f"chunk {seq} ({n} frames): {type(exc).__name__}: {exc}")
                records = None
            writer.add(seq, records)
            if on_progress is not None:
                on_progress(writer.count, to_do)
            submit()
        writer.finish()
        summary.written, summary.failed = writer.count, writer.failed
        summary.total = total if total is not None else summary.skipped + summary.written + summary.lost
        summary.t_end = time.perf_counter()
        return summary
    finally:
        if registered is not None and cluster is None:  # a shared cluster: its workers drop our locator
            try:
                client.unregister_worker_plugin(registered)
            except Exception:  # a worker gone, a scheduler closing: nothing left to drop
                pass
        if own and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


# The environment of LocalCluster workers, set before they start. Dask's own default
# (distributed.nanny.pre-spawn-environ) sets MALLOC_TRIM_THRESHOLD_=65536, which also fixes
# glibc's mmap threshold at 128 KiB: every large array is then mapped and unmapped again, and
# an aerial frame cost 251 ms of CPU instead of 126 (one process, same frames, 2026-12-20).
# Arrays below 32 MiB from the heap and a 128 MiB trim threshold: 133 ms.
WORKER_ENV = {"MALLOC_MMAP_THRESHOLD_": str(32 << 20), "MALLOC_TRIM_THRESHOLD_": str(128 << 20),
              "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def local_cluster(n_workers: int | None = None, **options: Any) -> Any:
    """The LocalCluster ``mapmatch batch`` starts: ``n_workers`` processes (default: the
    cores) of one thread each, started with :data:`WORKER_ENV` (dask's nanny also puts these
    variables into this process's environment).

    Raises
    ------
    MissingExtraError
        Without the ``batch`` extra.
    """
    distributed = require_extra("distributed", "batch", "mapmatch batch")
    import dask

    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **WORKER_ENV}
    opts = {"n_workers": n_workers or os.cpu_count() or 1, "threads_per_worker": 1, "processes": True,
            "dashboard_address": None, **options}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
        return distributed.LocalCluster(**opts)


def _connect(distributed: Any, scheduler: str | None, n_workers: int | None,
             cluster_options: Mapping[str, Any] | None) -> tuple[Any, Any]:
    """A client of the scheduler, or of a new :func:`local_cluster`."""
    try:
        if scheduler is not None:
            return distributed.Client(scheduler, timeout="20s"), None
        cluster = local_cluster(n_workers, **dict(cluster_options or {}))
        return distributed.Client(cluster), cluster
    except OSError as exc:  # connection refused, a timeout
        raise MapmatchError(f"cannot reach the Dask scheduler {scheduler or '(local)'}: {exc}") from None


def throughput(summary: BatchSummary) -> float:
    """Frames per second from the workers being ready to the end."""
    dt = summary.t_end - summary.t_ready
    return summary.written / dt if dt > 0 else math.nan
