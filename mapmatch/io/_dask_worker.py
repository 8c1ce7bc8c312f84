"""What runs on a Dask worker: the Locator built once per worker, and the chunk task.

Imported only by :mod:`mapmatch.io.batch` (which checks the ``batch`` extra first) and by
the workers, which unpickle :class:`LocatorPlugin`.
"""

from __future__ import annotations

from typing import Any, Sequence

from distributed import WorkerPlugin, get_worker

from ..imageio import read_image
from .frames import FrameInput, frame_readings

__all__ = ["LocatorPlugin", "locate_chunk"]


class LocatorPlugin(WorkerPlugin):
    """Builds the :class:`~mapmatch.io.stream.StreamLocator` when a worker starts (every
    worker, and every worker that joins or is restarted later), from the on-disk map cache
    where the plugin has one.

    Parameters
    ----------
    spec : BatchSpec
        What to build (picklable).
    """

    def __init__(self, spec: Any) -> None:
        self.spec = spec
        self.engine: Any = None

    def setup(self, worker: Any) -> None:
        """Build the locator (single-threaded OpenCV: one task per core)."""
        import cv2

        if self.spec.single_threaded:
            cv2.setNumThreads(1)
        self.engine = self.spec.build()

    def teardown(self, worker: Any) -> None:
        """Drop the locator."""
        self.engine = None


def locate_chunk(items: Sequence[dict[str, Any]], plugin_name: str) -> list[dict[str, Any]]:
    """Locate one chunk of frames on this worker's locator; one record per item, in order.

    Each item holds ``index``, ``source``, ``path`` or ``image``, ``stamp``, ``stamp_ns``,
    ``readings`` and the ``--frame-data`` ``line`` (or None), ``line_path``.
    """
    engine = get_worker().plugins[plugin_name].engine
    out = []
    for it in items:
        if it.get("image") is not None:
            read = (lambda img=it["image"]: img)
        else:
            read = (lambda p=it["path"]: read_image(p))
        frame = FrameInput(it["index"], it["source"], read, stamp=it.get("stamp"), stamp_ns=it.get("stamp_ns"),
                           readings=it.get("readings") or {}, error=it.get("error"))
        readings = None
        if it.get("line_path") is not None:
            readings = (lambda it=it: frame_readings(it.get("line"), it["index"], it["line_path"]))
        out.append(engine.process(frame, readings))
    return out
