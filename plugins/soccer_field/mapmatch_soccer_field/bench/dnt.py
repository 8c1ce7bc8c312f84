"""The Dutch Nao Team's field pictures of 2013 (``shared/data/robocup_dnt2013``): real NAO
images with placed poses, the head's joint angles and hand-clicked field features.

Layout (the folder's README): ``index.csv`` (one row per image: set, pose in metres and
degrees, head pitch and yaw in radians), one folder per set (``static_qvga``, ``straightwalk``,
``triwalk``) with its images and an annotations file of lines
``'NAME [KIND<u,v>;KIND<u,v>;…]'`` (``X`` crossings and marks, ``L`` corners, ``T``
junctions, ``G`` goal posts' feet, ``U`` their tops).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mapmatch.calibration import Landmark
from mapmatch.errors import MapmatchError

from ..field import FieldModel

__all__ = ["DntImage", "read_dnt", "associated_landmarks"]

_CLICK = re.compile(r"([XLTGU])<(-?\d+(?:\.\d+)?),(-?\d+(?:\.\d+)?)>")


@dataclass(frozen=True)
class DntImage:
    """One image of the set.

    Attributes
    ----------
    path : Path
        The image file.
    set : str
        ``static_qvga``, ``straightwalk`` or ``triwalk``.
    index : int
        Its number within the set (from 1, the order of the walk).
    x, y, heading_deg : float
        The placed pose: metres, degrees counter-clockwise from +x.
    head_deg : (float, float)
        Head pitch and yaw at the shot, degrees (NAO: pitch positive looking down).
    clicks : tuple of (str, float, float)
        The annotated features: kind and pixel.
    """

    path: Path
    set: str
    index: int
    x: float
    y: float
    heading_deg: float
    head_deg: tuple[float, float]
    clicks: tuple[tuple[str, float, float], ...]

    @property
    def name(self) -> str:
        """The image's number as the file names write it (``000001``)."""
        return self.path.name.split()[0]


def read_dnt(root: str | Path) -> list[DntImage]:
    """Every image of the data set, in ``index.csv``'s order.

    Raises
    ------
    MapmatchError
        When the folder has no ``index.csv`` or an image it lists is missing.
    """
    root = Path(root)
    index = root / "index.csv"
    if not index.is_file():
        raise MapmatchError(f"{root} is not the robocup_dnt2013 folder (no index.csv)")
    clicks: dict[tuple[str, str], tuple[tuple[str, float, float], ...]] = {}
    for ann in root.glob("*/*nnotations*.txt"):
        for line in ann.read_text(encoding="utf-8").splitlines():
            line = line.strip().strip("'")
            if not line:
                continue
            name, _, rest = line.partition(" [")
            found = tuple((k, float(u), float(v)) for k, u, v in _CLICK.findall(rest))
            clicks[(ann.parent.name, name.split()[0])] = found
    out = []
    with index.open(encoding="utf-8") as f:
        for row in csv.DictReader(f):
            path = root / row["file"]
            if not path.is_file():
                raise MapmatchError(f"{root}: index.csv lists {row['file']}, which is missing")
            name = path.name.split()[0]
            out.append(DntImage(path, row["set"], int(row["index"]), float(row["x_m"]), float(row["y_m"]),
                                float(row["heading_deg"]),
                                (math.degrees(float(row["head_pitch_rad"])), math.degrees(float(row["head_yaw_rad"]))),
                                clicks.get((row["set"], name), ())))
    return out


def associated_landmarks(image: DntImage, field: FieldModel, camera, *, max_px: float = 40.0) -> list[Landmark]:
    """The image's clicks matched to the field's landmarks of their kind: for each click,
    the landmark the camera at the image's placed pose (and head angles) projects nearest to
    it, when within ``max_px`` (a click a placement error puts nearer to another landmark is
    left out rather than guessed).

    Parameters
    ----------
    image : DntImage
    field : FieldModel
    camera : Camera
        The mount (the camera at head angles zero).
    max_px : float, keyword-only
        Largest distance of an accepted match, pixels.
    """
    marks = field.landmarks()
    cam = camera.with_attitude(camera.tilt_deg + image.head_deg[0], camera.roll_deg)
    out = []
    for kind, u, v in image.clicks:
        uv, front = cam.project(marks[kind], x=image.x, y=image.y, heading_deg=image.heading_deg + image.head_deg[1])
        d = np.where(front, np.hypot(uv[:, 0] - u, uv[:, 1] - v), np.inf)
        j = int(np.argmin(d))
        if d[j] <= max_px:
            out.append(Landmark(u, v, *(float(c) for c in marks[kind][j])))
    return out
