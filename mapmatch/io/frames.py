"""Frame sources: what a stream is made of, one :class:`FrameInput` per input frame.

A source never skips: a frame that cannot be read is still a :class:`FrameInput` (its
``read()`` raises, or its ``error`` says why), so every record's ``index`` is the frame's
position in the input. Directories and globs are sorted naturally (``frame_2`` before
``frame_10``); a video's frames carry the container's timestamps; a video that ends before
the frames its container announces ends with error frames, never silently.
"""

from __future__ import annotations

import glob
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from ..errors import ImageError, MapmatchError
from ..imageio import read_image

__all__ = ["FrameInput", "natural_key", "image_files", "frame_source", "video_frames", "frame_readings",
           "FRAME_KEYS", "VIDEO_SUFFIXES"]

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm")
# what a frame's readings may hold (Tracker.step's keywords, and the camera on the robot)
FRAME_KEYS = ("heading_deg", "heading_sigma_deg", "odometry", "timestamp", "attitude_deg", "attitude_sigma_deg",
              "extrinsics", "head_deg")
# a video whose reads fail this many times in a row has ended
_MAX_FAILED_READS = 3


@dataclass(frozen=True)
class FrameInput:
    """One input frame, read only when it is located.

    Attributes
    ----------
    index : int
        Position in the input, from 0.
    source : str
        A file path, ``VIDEO#i`` or ``BAG:TOPIC#i``.
    read : callable or None
        ``read()`` gives the BGR uint8 image, shape (height, width, 3), or raises
        :class:`~mapmatch.ImageError` (None: no image, see ``error``).
    stamp : float or None
        Seconds (a video container's time from its start, a ROS header's time).
    stamp_ns : int or None
        The same, exactly, in nanoseconds (ROS).
    readings : mapping
        What the input itself says about the frame (:data:`FRAME_KEYS`; a bag's
        odometry and attitude).
    error : str or None
        Why the frame is known bad before it is read (a truncated video).
    """

    index: int
    source: str
    read: Callable[[], np.ndarray] | None = None
    stamp: float | None = None
    stamp_ns: int | None = None
    readings: Mapping[str, Any] = field(default_factory=dict)
    error: str | None = None

    def image(self) -> np.ndarray:
        """The frame's image.

        Raises
        ------
        MapmatchError
            The frame's ``error``, the reader's :class:`~mapmatch.ImageError`, or "no image".
        """
        if self.error is not None:
            raise ImageError(self.error)
        if self.read is None:
            raise ImageError(f"frame {self.index} has no image")
        return self.read()


def natural_key(name: str) -> tuple[Any, ...]:
    """A sort key that orders the digits in names by value: ``f2`` < ``f10`` < ``F11``.

    Text is compared case-folded; equal keys fall back to the name itself.

    Examples
    --------
    >>> sorted(["frame_10.png", "frame_2.png", "Frame_1.png"], key=natural_key)
    ['Frame_1.png', 'frame_2.png', 'frame_10.png']
    """
    parts = re.split(r"(\d+)", name)
    return tuple(int(p) if i % 2 else p.casefold() for i, p in enumerate(parts)) + (name,)


def image_files(spec: str) -> list[Path]:
    """The files of a directory (not hidden), one file, or a glob, in natural order.

    Raises
    ------
    ImageError
        When nothing matches.
    """
    p = Path(spec)
    if p.is_dir():
        files = [f for f in p.iterdir() if f.is_file() and not f.name.startswith(".")]
    elif p.is_file():
        files = [p]
    else:
        files = [Path(f) for f in glob.glob(spec) if Path(f).is_file()]
    if not files:
        raise ImageError(f"--images {spec}: no frames found (a directory, a glob or a video file)")
    return sorted(files, key=lambda f: natural_key(str(f)))


def frame_source(spec: str) -> Iterator[FrameInput]:
    """The frames of ``--images``: a directory, a glob, an image file or a video.

    Raises
    ------
    ImageError
        When nothing matches, or a video cannot be opened (before any frame).
    """
    p = Path(spec)
    if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
        return video_frames(p)
    files = image_files(spec)
    return iter([FrameInput(i, str(f), (lambda f=f: read_image(f))) for i, f in enumerate(files)])


def video_frames(path: str | Path) -> Iterator[FrameInput]:
    """A video's frames, read one at a time (a long video is never held in memory).

    ``stamp`` is the container's presentation time of the frame (``CAP_PROP_POS_MSEC``),
    seconds from the start. A read that fails before the frame count the container
    announces gives an error frame; after ``3`` failures in a row the video has ended and
    the last error frame says which announced frames were never read. A video with no
    readable frame gives one error frame.

    Raises
    ------
    ImageError
        When the video cannot be opened.
    """
    import cv2

    path = Path(path)
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise ImageError(f"cannot open video {path}: not a video, or corrupt")
    n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
    announced = int(n) if n and n > 0 else None

    def frames() -> Iterator[FrameInput]:
        try:
            i, failed = 0, 0
            while True:
                ok, img = cap.read()
                if ok and img is not None:
                    failed = 0
                    ms = cap.get(cv2.CAP_PROP_POS_MSEC)
                    stamp = float(ms) / 1000.0 if ms is not None and ms >= 0 else None
                    yield FrameInput(i, f"{path}#{i}", (lambda img=img: img), stamp=stamp)
                    i += 1
                    continue
                if announced is None:  # no count to hold the end against
                    if i == 0:
                        yield FrameInput(i, f"{path}#{i}", error=f"video {path} has no readable frame")
                    return
                if i >= announced:
                    return  # the end the container announced
                failed += 1
                if failed >= _MAX_FAILED_READS:
                    yield FrameInput(i, f"{path}#{i}", error=f"video {path} ends early at frame {i} of {announced} "
                                                             f"announced; frames {i}–{announced - 1} cannot be read "
                                                             "(truncated or corrupt)")
                    return
                yield FrameInput(i, f"{path}#{i}", error=f"cannot decode frame {i} of {announced} announced "
                                                         f"(video {path})")
                i += 1
        finally:
            cap.release()

    return frames()


def frame_readings(line: str | None, index: int, path: str) -> dict[str, Any]:
    """Frame ``index``'s readings from its ``--frame-data`` line (an empty line: none).

    Raises
    ------
    MapmatchError
        For a missing line, a line that is not a JSON object, or an unknown key.
    """
    if line is None:
        raise MapmatchError(f"--frame-data {path} has no line for frame {index}")
    if not line.strip():
        return {}
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        raise MapmatchError(f"--frame-data line {index + 1} is not JSON: {exc.msg}") from None
    if not isinstance(data, dict):
        raise MapmatchError(f"--frame-data line {index + 1} must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(FRAME_KEYS))
    if unknown:
        raise MapmatchError(f"--frame-data line {index + 1} has unknown key(s) {', '.join(unknown)} "
                            f"(known: {', '.join(FRAME_KEYS)})")
    return data
