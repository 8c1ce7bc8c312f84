"""What a camera calibration is fitted on: images with known poses, their feature pixels and
clicked landmarks, and the files that describe them."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..errors import MapmatchError
from ..io.tables import read_text
from ..sensors import head_angles

__all__ = ["Landmark", "CalibrationView", "read_views", "read_landmarks", "head_angles"]

# a views or landmarks file of a calibration lists a few dozen rows
_MAX_FILE_CHARS = 5_000_000


@dataclass(frozen=True)
class Landmark:
    """A clicked pixel whose place in the map is known.

    Attributes
    ----------
    u, v : float
        The pixel as seen (distorted, if the lens distorts), OpenCV's convention.
    x, y, z : float
        The point in the map frame, metres (``z`` above the ground: 0 for a corner of the
        lines, the goal's height for a post's top).
    """

    u: float
    v: float
    x: float
    y: float
    z: float = 0.0

    def __post_init__(self) -> None:
        if not all(math.isfinite(float(getattr(self, k))) for k in ("u", "v", "x", "y", "z")):
            raise MapmatchError(f"a landmark needs finite u, v, x, y, z, got {self!r}")


@dataclass(frozen=True)
class CalibrationView:
    """One image of a calibration: its known pose, what it shows, the head's joint angles.

    Attributes
    ----------
    x, y : float
        The camera's ground point, metres (map frame).
    heading_deg : float
        The robot's heading, degrees counter-clockwise from +x (the camera's is this plus the
        head's yaw).
    pixels : ndarray, shape (m, 2), or None
        Feature pixels of the image (the plugin's extractor: what the locator sees), as seen;
        None: the view has landmarks only.
    landmarks : tuple of Landmark
        Clicked pixels with known map positions.
    head_deg : (float, float) or None
        The head's ``(pitch, yaw)`` in degrees when the image was taken (pitch positive
        looking down, yaw positive turning left): the camera is then the fitted mount turned
        by them (:func:`head_angles`). None: the camera is the fitted one itself.
    source : str
        Where the view came from (a file name), for the report.
    """

    x: float
    y: float
    heading_deg: float
    pixels: np.ndarray | None = field(default=None, repr=False)
    landmarks: tuple[Landmark, ...] = ()
    head_deg: tuple[float, float] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if not all(math.isfinite(float(v)) for v in (self.x, self.y, self.heading_deg)):
            raise MapmatchError(f"view {self.source or ''}: the pose must be three finite numbers, "
                                f"got {(self.x, self.y, self.heading_deg)!r}")
        if self.pixels is not None:
            p = np.asarray(self.pixels, float)
            if p.ndim != 2 or p.shape[1] != 2 or not np.isfinite(p).all():
                raise MapmatchError(f"view {self.source}: pixels must be an (m, 2) array of finite numbers")
        if self.head_deg is not None:
            head_angles(self.head_deg, where=f"view {self.source}")
        if (self.pixels is None or len(self.pixels) == 0) and not self.landmarks:
            raise MapmatchError(f"view {self.source or '(unnamed)'} has neither feature pixels nor landmarks")


def _read_text(path: str | Path, what: str) -> str:
    return read_text(path, what=what, max_chars=_MAX_FILE_CHARS)


def _rows(path: str | Path, what: str) -> list[dict[str, Any]]:
    """The rows of a CSV (with a header) or JSON-lines / JSON-list file, as dicts."""
    text = _read_text(path, what)
    p = Path(path)
    if p.suffix.lower() == ".csv":
        rows = list(csv.DictReader(text.splitlines()))
        return [{k.strip(): (v.strip() if isinstance(v, str) else v) for k, v in r.items() if k is not None}
                for r in rows]
    stripped = text.lstrip()
    try:
        if stripped.startswith("["):
            data = json.loads(text)
        else:
            data = [json.loads(line) for line in text.splitlines() if line.strip()]
    except json.JSONDecodeError as exc:
        raise MapmatchError(f"{what} file {p} is neither CSV (.csv) nor JSON lines: {exc.msg}") from None
    if not all(isinstance(r, dict) for r in data):
        raise MapmatchError(f"{what} file {p}: every row must be a JSON object")
    return data


def _number(row: Mapping[str, Any], key: str, where: str, default: float | None = None) -> float:
    value = row.get(key, default)
    if value is None or value == "":
        if default is not None:
            return default
        raise MapmatchError(f"{where}: missing {key!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MapmatchError(f"{where}: {key} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise MapmatchError(f"{where}: {key} must be finite, got {value!r}")
    return v


def read_views(path: str | Path) -> list[dict[str, Any]]:
    """The views of a calibration: ``image``, ``x``, ``y``, ``heading_deg`` per row, optionally
    ``head_pitch_deg`` and ``head_yaw_deg``.

    A CSV file with a header, or JSON lines (one object per line) or a JSON list. Image
    paths are relative to the file.

    Returns
    -------
    list of dict
        ``{"image": Path, "x", "y", "heading_deg", "head_deg": (pitch, yaw) or None}``.

    Raises
    ------
    MapmatchError
        When the file cannot be read, a row lacks a key, or a value is not a number.
    """
    base = Path(path).parent
    out = []
    for i, row in enumerate(_rows(path, "views")):
        where = f"views file {path}, row {i + 1}"
        if not row.get("image"):
            raise MapmatchError(f"{where}: missing 'image'")
        img = Path(str(row["image"]))
        head = None
        if row.get("head_pitch_deg") not in (None, "") or row.get("head_yaw_deg") not in (None, ""):
            head = (_number(row, "head_pitch_deg", where, 0.0), _number(row, "head_yaw_deg", where, 0.0))
        out.append({"image": img if img.is_absolute() else base / img, "x": _number(row, "x", where),
                    "y": _number(row, "y", where), "heading_deg": _number(row, "heading_deg", where),
                    "head_deg": head})
    if not out:
        raise MapmatchError(f"views file {path} lists no view")
    return out


def read_landmarks(path: str | Path) -> dict[str, list[Landmark]]:
    """Clicked landmarks by image: rows of ``image``, ``u``, ``v``, ``x``, ``y`` and optionally
    ``z`` (metres, default 0). CSV with a header, JSON lines or a JSON list.

    Returns
    -------
    dict
        Image name (as written in the file) → its landmarks.

    Raises
    ------
    MapmatchError
        When the file cannot be read, or a row lacks a key or holds a non-number.
    """
    out: dict[str, list[Landmark]] = {}
    for i, row in enumerate(_rows(path, "landmarks")):
        where = f"landmarks file {path}, row {i + 1}"
        if not row.get("image"):
            raise MapmatchError(f"{where}: missing 'image'")
        lm = Landmark(*(_number(row, k, where) for k in ("u", "v", "x", "y")), z=_number(row, "z", where, 0.0))
        out.setdefault(str(row["image"]), []).append(lm)
    return out


def matched_landmarks(landmarks: Mapping[str, Iterable[Landmark]], image: Path) -> tuple[Landmark, ...]:
    """The landmarks a file gives ``image``: under its path as written, or its file name."""
    for key in (str(image), image.name):
        if key in landmarks:
            return tuple(landmarks[key])
    for key, lms in landmarks.items():
        if Path(key).name == image.name:
            return tuple(lms)
    return ()
