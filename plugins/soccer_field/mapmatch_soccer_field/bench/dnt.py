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

import cv2
import numpy as np

from mapmatch.calibration import Landmark
from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera, wrap_deg

from ..field import FieldModel

__all__ = ["DntImage", "read_dnt", "associated_landmarks", "ClickedPose", "clicked_pose"]

# a click this far (pixels) from where the fitted pose puts its landmark is a mismatch
_CLICK_OUTLIER_PX = 6.0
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


@dataclass(frozen=True)
class ClickedPose:
    """The camera's pose as the image's clicked features alone give it (a check of the
    recorded pose that owes nothing to the line extractor).

    Attributes
    ----------
    x, y, heading_deg : float
        The robot's pose (metres; degrees, the head's yaw taken off), field frame.
    tilt_deg, roll_deg : float
        The camera's attitude the clicks give (``camera.json``'s convention).
    dtilt_deg : float
        ``tilt_deg`` minus the tilt of the mount turned by the head's pitch: the attitude
        the joint angles do not tell (the body's sway while walking, a calibration error).
    rms_px : float
        Root mean square reprojection error of the clicks used, pixels.
    clicks : int
        Clicks used (a click the first fit puts more than 6 px and 3 medians off is left out).
    gap_m : float
        Distance from the recorded pose, metres.
    """

    x: float
    y: float
    heading_deg: float
    tilt_deg: float
    roll_deg: float
    dtilt_deg: float
    rms_px: float
    clicks: int
    gap_m: float


def clicked_pose(image: DntImage, field: FieldModel, mount: Camera, *, min_clicks: int = 5,
                 max_px: float = 40.0) -> ClickedPose | None:
    """The full camera pose fitted to the image's clicks (OpenCV's ``solvePnP``, from the
    recorded pose and the mount turned by the head's angles), or None with fewer than
    ``min_clicks`` clicks matched to landmarks (:func:`associated_landmarks`).

    Six unknowns (position, heading, tilt, roll; the height follows from the fit and is
    not reported): five clicks or more leave it overdetermined. On the static images
    (hand-placed poses) the fit lies a median 6 cm from the placed pose.
    """
    marks = associated_landmarks(image, field, mount, max_px=max_px)
    if len(marks) < max(min_clicks, 4):
        return None
    obj = np.array([[m.x, m.y, m.z] for m in marks], float)
    uv = np.array([[m.u, m.v] for m in marks], float)
    cam = mount.with_attitude(mount.tilt_deg + image.head_deg[0], mount.roll_deg)
    heading = image.heading_deg + image.head_deg[1]
    R = cam.rotation(heading)  # world from camera
    C = np.array([image.x, image.y, cam.height_m])
    rvec, _ = cv2.Rodrigues(R.T)
    tvec = -R.T @ C
    dist = np.asarray(cam.dist if cam.dist is not None else np.zeros(5), float)
    rvec, tvec = rvec.reshape(3, 1).copy(), tvec.reshape(3, 1).copy()
    keep = np.ones(len(obj), bool)
    for _ in range(2):  # once more without a click that the first fit puts far off (a mismatch)
        ok, rvec, tvec = cv2.solvePnP(obj[keep], uv[keep], cam.K, dist, rvec, tvec, useExtrinsicGuess=True,
                                      flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            return None
        proj, _ = cv2.projectPoints(obj, rvec, tvec, cam.K, dist)
        err = np.hypot(*(proj.reshape(-1, 2) - uv).T)
        bad = err > max(3.0 * float(np.median(err)), _CLICK_OUTLIER_PX)
        if not bad.any() or (~bad).sum() < max(min_clicks, 4) or not (keep & bad).any():
            break
        keep = ~bad
    Rc, _ = cv2.Rodrigues(rvec)
    Rw = Rc.T
    centre = -Rw @ tvec.ravel()
    axis = Rw @ np.array([0.0, 0.0, 1.0])  # the optical axis in the field frame
    cam_heading = math.degrees(math.atan2(axis[1], axis[0]))
    tilt = math.degrees(math.asin(max(-1.0, min(1.0, -axis[2]))))
    # roll: the image's x axis against the horizontal right of the heading
    right = np.array([math.sin(math.radians(cam_heading)), -math.cos(math.radians(cam_heading)), 0.0])
    xaxis = Rw @ np.array([1.0, 0.0, 0.0])
    roll = math.degrees(math.atan2(-xaxis[2], float(xaxis @ right)))
    proj, _ = cv2.projectPoints(obj[keep], rvec, tvec, cam.K, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - uv[keep]) ** 2, axis=1))))
    x, y = float(centre[0]), float(centre[1])
    return ClickedPose(x=x, y=y, heading_deg=float(wrap_deg(cam_heading - image.head_deg[1])), tilt_deg=tilt,
                       roll_deg=roll, dtilt_deg=tilt - cam.tilt_deg, rms_px=rms, clicks=int(keep.sum()),
                       gap_m=math.hypot(x - image.x, y - image.y))
