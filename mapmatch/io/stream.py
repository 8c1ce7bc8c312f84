"""From frames to records: the one loop body behind every path out of mapmatch.

:class:`StreamLocator` turns each :class:`~mapmatch.io.frames.FrameInput` into its record
(:mod:`mapmatch.io.records`): ``mapmatch locate --images/--bag``, each task of ``mapmatch
batch`` and the ROS 2 node example all call :meth:`StreamLocator.process`, so their answers
agree bit for bit. A frame that fails gives an error record and the stream goes on; when a
tracked frame fails before the tracker moved by its odometry, that odometry is composed
into the next frame's (:func:`~mapmatch.io.poses.compose_odometry`).
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

from ..errors import MapmatchError
from ..sensors import head_reading, odometry_reading, timestamp_reading
from .conventions import UNOBSERVED_VARIANCE
from .frames import FrameInput
from .poses import Extrinsics, compose_odometry
from .records import error_record, result_record

__all__ = ["StreamLocator"]

Readings = Mapping[str, Any] | Callable[[], Mapping[str, Any]] | None


class StreamLocator:
    """Locate (or track) a stream of frames, one record per frame.

    Parameters
    ----------
    locator : Locator
        The map and camera (shared: it keeps no state).
    track : bool, keyword-only
        Track frame to frame with a :class:`~mapmatch.Tracker` (one stream, in order);
        False: every frame on its own (any order, any worker).
    tracker_config : TrackerConfig or None, keyword-only
        The tracker's options (default: the plugin's calibrated ones).
    heading_deg : float or None, keyword-only
        The compass prior of every frame without its own (with ``track``: of the first
        frame, and of a lost track, only); None: no compass.
    attitude : dict, keyword-only
        ``attitude_deg`` / ``attitude_sigma_deg`` for every frame (an IMU's fixed reading).
    seed : int, keyword-only
        A frame's search uses ``rng=(seed, index)``; the tracker ``rng=seed``.
    frame_id : str, keyword-only
        Name of the map frame in the records.
    extrinsics : Extrinsics or None, keyword-only
        The camera on the robot: records' ``pose6`` is then the base's.
    unobserved : float, keyword-only
        The variance ``pose6`` gives z, roll and pitch.
    start : str, sequence or None, keyword-only
        With ``track``: where the track starts (``"own_half"``, a box, a start pose;
        :func:`~mapmatch.tracking.start.start_region`), which tells the map's twins apart
        without a compass. None: no such knowledge.
    """

    def __init__(self, locator: Any, *, track: bool = False, tracker_config: Any = None,
                 heading_deg: float | None = None, attitude: Mapping[str, Any] | None = None, seed: int = 0,
                 frame_id: str = "map", extrinsics: Extrinsics | None = None,
                 unobserved: float = UNOBSERVED_VARIANCE, start: Any = None) -> None:
        self.locator = locator
        self.heading_deg = heading_deg
        self.attitude = dict(attitude or {})
        self.seed = int(seed)
        self.frame_id = str(frame_id)
        self.extrinsics = extrinsics
        self.unobserved = float(unobserved)
        self.tracker = None
        if track:
            from ..tracking import Tracker

            self.tracker = Tracker(locator, config=tracker_config, rng=self.seed, start=start)
        self._pending: tuple[float, float, float] | None = None  # odometry of failed frames, composed

    @property
    def pending_odometry(self) -> tuple[float, float, float] | None:
        """The odometry of the failed frames since the last tracked one, composed (or None)."""
        return self._pending

    def process(self, frame: FrameInput, readings: Readings = None) -> dict[str, Any]:
        """The record of one frame.

        Parameters
        ----------
        frame : FrameInput
        readings : mapping, callable or None
            The frame's readings (``FRAME_KEYS``: compass, odometry, timestamp, attitude,
            extrinsics) over ``frame.readings``; a callable is called here, so that the
            error of a bad reading becomes this frame's error record.

        Returns
        -------
        dict
            A result record, or an error record (``error``) when the frame could not be
            read or located.
        """
        where = {"index": frame.index, "source": frame.source, "stamp": frame.stamp, "stamp_ns": frame.stamp_ns,
                 "frame_id": self.frame_id}
        # with a tracker: the motion since the last tracked frame (a failed frame's is kept)
        odometry = self._pending if self.tracker is not None else None
        consumed = False
        try:
            data = dict(frame.readings)
            data.update((readings() if callable(readings) else readings) or {})
            if data.get("odometry") is not None:
                step = odometry_reading(data["odometry"])
                odometry = step if odometry is None else compose_odometry(odometry, step)
            extrinsics = self.extrinsics if data.get("extrinsics") is None else Extrinsics.from_spec(data["extrinsics"])
            if where["stamp"] is None and data.get("timestamp") is not None:
                where["stamp"] = timestamp_reading(data["timestamp"])  # the log's clock, when the frame has none
            image = frame.image()
            kw = {**self.attitude, **{k: data[k] for k in ("attitude_deg", "attitude_sigma_deg") if k in data}}
            yaw = 0.0
            if data.get("head_deg") is not None:  # the head's joints turn the calibrated mount
                if data.get("attitude_deg") is not None:
                    raise MapmatchError(f"frame {frame.index}: give head_deg or attitude_deg, not both")
                kw["attitude_deg"], yaw = head_reading(self.locator.camera, data["head_deg"])
                if data.get("heading_deg") is not None:
                    data["heading_deg"] = float(data["heading_deg"]) + yaw  # the body's compass → the camera's
            if self.tracker is None:
                heading = data.get("heading_deg", self.heading_deg)  # None: no compass
                res = self.locator.locate(image, heading_deg=heading, rng=(self.seed, frame.index), **kw)
            else:
                # without a compass reading per frame the prior seeds the track and the track carries
                # the heading (a constant reading would fight a turning robot)
                tr = self.tracker
                compass = data.get("heading_deg", self.heading_deg if not tr.hypotheses else None)
                kw.update({k: data[k] for k in ("heading_sigma_deg", "timestamp") if k in data})
                kw.setdefault("timestamp", frame.stamp)
                before = tr.steps
                try:
                    res = tr.step(image, heading_deg=compass, odometry=odometry, **kw)
                finally:
                    consumed = tr.steps != before  # the hypotheses moved by it, whatever came next
        except MapmatchError as exc:
            if self.tracker is not None:
                self._pending = None if consumed else odometry
            return error_record(error=str(exc), **where)
        self._pending = None
        return result_record(res, camera=self.locator.camera, extrinsics=extrinsics, unobserved=self.unobserved,
                             **where)
