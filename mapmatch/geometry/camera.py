"""The camera model of ``conventions.md``: ``camera.json``, projection and its inverse (IPM).

World-from-camera rotation ``R = Rz(heading) · Ry(tilt) · Rx(roll) · B`` with
``B = [[0,0,1], [-1,0,0], [0,-1,0]]`` turning OpenCV camera axes (x right, y down,
z forward) into world axes for a camera looking along +x. A world point ``X`` maps
to ``Xc = Rᵀ (X − C)`` with ``C = (x, y, height_m)`` and to the pixel
``u = fx·Xc_x/Xc_z + cx``, ``v = fy·Xc_y/Xc_z + cy`` (then lens distortion).
The inverse perspective map (IPM) runs that formula backwards onto ``z = 0``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from os import PathLike
from pathlib import Path
from typing import Any, Mapping, Union

import cv2
import numpy as np

from ..errors import CameraError, MapmatchError
from . import _kernels as kernels

__all__ = [
    "Camera",
    "CameraLike",
    "load_camera",
    "rotation_matrix",
    "rotation_matrices",
    "paper_ipm",
    "rays_to_ground",
    "equivalent_attitude",
]

_REQUIRED = ("width", "height", "fx", "fy", "cx", "cy", "height_m", "tilt_deg")
_OPTIONAL = ("dist", "roll_deg", "height_sigma_m", "tilt_sigma_deg", "roll_sigma_deg", "focal_sigma_px")
# how well the told height, attitude and focal length are known: 1-σ, optional, never negative
_SIGMAS = ("height_sigma_m", "tilt_sigma_deg", "roll_sigma_deg", "focal_sigma_px")
_B = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_matrices(heading_deg: np.ndarray, tilt_deg: np.ndarray, roll_deg: np.ndarray) -> np.ndarray:
    """:func:`rotation_matrix` for many attitudes at once.

    Parameters
    ----------
    heading_deg, tilt_deg, roll_deg : array_like, shape (n,)
        Angles in degrees (broadcast together).

    Returns
    -------
    R : ndarray, shape (n, 3, 3)
    """
    h, t, r = (np.radians(np.asarray(a, float)) for a in np.broadcast_arrays(heading_deg, tilt_deg, roll_deg))
    ch, sh, ct, st, cr, sr = np.cos(h), np.sin(h), np.cos(t), np.sin(t), np.cos(r), np.sin(r)
    a, b = ch * st, sh * st
    # Rz · Ry · Rx · B written out (the polish builds these for every step): B's columns
    # pick −(column 1), −(column 2) and column 0 of Rz · Ry · Rx
    R = np.stack([sh * cr - a * sr, -sh * sr - a * cr, ch * ct,
                  -ch * cr - b * sr, ch * sr - b * cr, sh * ct,
                  -ct * sr, -ct * cr, -st], -1)
    return R.reshape(*h.shape, 3, 3)


def _wrap(a: float) -> float:
    """``a`` wrapped to (−180, 180] degrees."""
    return float(-((-a + 180.0) % 360.0 - 180.0))


def equivalent_attitude(heading_deg: float, tilt_deg: float, roll_deg: float) -> tuple[float, float, float]:
    """The same world-from-camera rotation with the tilt in (−90, 90], degrees.

    ``Rz(h + 180°) · Ry(180° − t) · Rx(r + 180°) = Rz(h) · Ry(t) · Rx(r)``, because
    ``Rz(180°) · Ry(180°) = Rx(180°)`` and ``Rx(180°) · Ry(−t) = Ry(t) · Rx(180°)``: a tilt past
    nadir is the camera turned about, looking back down, upside down. (The roll is not
    negated: ``(h + 180°, 180° − t, −r)`` is another camera unless ``r = ±90°``.)

    Parameters
    ----------
    heading_deg, tilt_deg, roll_deg : float
        Any angles, degrees.

    Returns
    -------
    heading_deg, tilt_deg, roll_deg : float
        ``(h, t, r)`` itself when ``t`` (wrapped to (−180, 180]) lies in (−90, 90], else
        ``(h + 180°, 180° − t, r + 180°)``, each wrapped to (−180, 180]; a tilt of exactly
        −90° (straight up) stays −90°.
    """
    h, t, r = float(heading_deg), _wrap(float(tilt_deg)), float(roll_deg)
    if -90.0 < t <= 90.0 or t == -90.0:
        return h, t, r
    return _wrap(h + 180.0), _wrap(180.0 - t), _wrap(r + 180.0)


def rotation_matrix(heading_deg: float, tilt_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """World-from-camera rotation of the conventions.

    Parameters
    ----------
    heading_deg, tilt_deg, roll_deg : float
        Heading (counter-clockwise from +x), tilt below the horizon and roll about
        the optical axis, in degrees.

    Returns
    -------
    R : ndarray, shape (3, 3)
        Columns are the camera's x (right), y (down) and z (forward) axes in world axes.
    """
    return (
        _rz(math.radians(heading_deg))
        @ _ry(math.radians(tilt_deg))
        @ _rx(math.radians(roll_deg))
        @ _B
    )


@dataclass(frozen=True)
class Camera:
    """A pinhole camera at a known height above a ground plane.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    fx, fy, cx, cy : float
        Intrinsics in pixels; pixel (0, 0) is the centre of the top-left pixel.
    height_m : float
        Height of the camera centre above the ground, metres.
    tilt_deg : float
        Angle of the optical axis below the horizon, degrees (90 looks straight down).
    roll_deg : float
        Rotation about the optical axis, degrees.
    dist : tuple of float or None
        OpenCV distortion coefficients ``(k1, k2, p1, p2[, k3 ...])``; ``None`` for none.
    height_sigma_m, tilt_sigma_deg, roll_sigma_deg : float or None
        1-σ of ``height_m`` (metres), ``tilt_deg`` and ``roll_deg`` (degrees) as told: how
        well the aircraft knows them (a barometer over uneven ground, a gimbal's IMU). A
        matcher that estimates them with the pose starts from the told values and pays for
        leaving them by these; None: the matcher's own default, 0: exact.
    focal_sigma_px : float or None
        1-σ of ``fx`` and ``fy`` (pixels; the two scale together), e.g. what
        :func:`~mapmatch.calibration.calibrate` fitted. The core matcher polishes each answer
        again with the focal length at ±σ and adds the spread of those poses to the
        covariance (a focal length 4 % off moves a pose seen 3 m away by several
        centimetres; its ``paper`` preset, which does not polish, does not use it). The aerial
        matcher adds it to the height's relative σ: a focal length's error scales the
        footprint as the altitude's does. None or 0: exact. At most half of ``fx``.
    turned : bool
        Not a ``camera.json`` key: set by :meth:`with_attitude` for a camera whose attitude
        was corrected past nadir (tilt beyond 90°). Such a camera is stored as its
        equivalent with the tilt in (−90, 90] (:func:`equivalent_attitude`: heading + 180°,
        tilt 180° − t, roll + 180°), and every projection adds the 180° to the heading it is
        posed at, so that a pose's heading keeps meaning what it meant for the camera
        before the correction. :attr:`attitude_deg` gives the tilt and roll in that frame.

    Notes
    -----
    Straight down, heading and roll turn the image about the same (vertical) axis; a
    correction that leans a nadir camera backwards is exact through :attr:`turned`, so a
    polish or a second look may cross 90° without a discontinuity in the pose.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    height_m: float
    tilt_deg: float
    roll_deg: float = 0.0
    dist: tuple[float, ...] | None = field(default=None)
    height_sigma_m: float | None = None
    tilt_sigma_deg: float | None = None
    roll_sigma_deg: float | None = None
    focal_sigma_px: float | None = None
    turned: bool = False

    def __post_init__(self) -> None:
        _validate(self)

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Camera":
        """Build a camera from a ``camera.json`` mapping, checking every key.

        Raises
        ------
        CameraError
            On a missing required key, an unknown key, a non-numeric or non-finite
            value, or a camera that sees no ground.
        """
        if not isinstance(data, Mapping):
            raise CameraError(f"camera must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - set(_REQUIRED) - set(_OPTIONAL))
        if unknown:
            raise CameraError(f"camera has unknown key(s): {', '.join(map(str, unknown))}")
        missing = [k for k in _REQUIRED if k not in data]
        if missing:
            raise CameraError(f"camera is missing required key(s): {', '.join(missing)}")
        values = {k: _number(k, data[k]) for k in _REQUIRED}
        for k in ("width", "height"):
            if values[k] != int(values[k]):
                raise CameraError(f"camera key '{k}' must be a whole number, got {data[k]!r}")
            values[k] = int(values[k])
        roll = _number("roll_deg", data.get("roll_deg", 0.0))
        dist = _dist(data.get("dist"))
        sigmas = {k: _number(k, data[k]) for k in _SIGMAS if data.get(k) is not None}
        return cls(**values, roll_deg=roll, dist=dist, **sigmas)

    @classmethod
    def from_file(cls, path: str | PathLike[str]) -> "Camera":
        """Read ``camera.json`` from ``path``."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise CameraError(f"camera file not found: {p}") from None
        except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: a NUL in the path
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise CameraError(f"cannot read camera file {str(p)!r}: {why}") from None
        if len(text) > _MAX_FILE_CHARS:
            raise CameraError(f"camera file {p} is {len(text)} characters long; a camera.json is a few hundred")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CameraError(f"camera file {p} is not valid JSON: {exc.msg} at line {exc.lineno}") from None
        except (RecursionError, ValueError) as exc:  # nesting too deep, an integer too long to convert
            raise CameraError(f"camera file {p} cannot be read as a camera: {type(exc).__name__}") from None
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """The ``camera.json`` mapping of this camera.

        Raises
        ------
        CameraError
            For a :attr:`turned` camera: ``camera.json`` has no form for a tilt past 90°.
        """
        if self.turned:
            t, r = self.attitude_deg
            raise CameraError(f"a camera corrected past nadir (tilt {t:.3f}°, roll {r:.3f}°) has no camera.json form; "
                              f"its equivalent is heading + 180°, tilt {self.tilt_deg:.3f}°, roll {self.roll_deg:.3f}°")
        out: dict[str, Any] = {
            "width": self.width, "height": self.height,
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "height_m": self.height_m, "tilt_deg": self.tilt_deg, "roll_deg": self.roll_deg,
        }
        if self.dist is not None:
            out["dist"] = list(self.dist)
        out.update({k: getattr(self, k) for k in _SIGMAS if getattr(self, k) is not None})
        return out

    def with_(self, **changes: Any) -> "Camera":
        """A copy with some attributes changed (validated again)."""
        return replace(self, **changes)

    @property
    def attitude_deg(self) -> tuple[float, float]:
        """``(tilt, roll)`` in degrees in the frame of the pose heading: ``(tilt_deg, roll_deg)``,
        or for a :attr:`turned` camera the tilt past 90° it stands for."""
        if not self.turned:
            return self.tilt_deg, self.roll_deg
        return 180.0 - self.tilt_deg, _wrap(self.roll_deg + 180.0)

    def with_attitude(self, tilt_deg: float, roll_deg: float) -> "Camera":
        """This camera with another tilt and roll, any tilt (a correction may pass nadir).

        Parameters
        ----------
        tilt_deg, roll_deg : float
            The attitude in the frame of the pose heading, degrees; a tilt outside
            (−90, 90] is stored as its equivalent (:func:`equivalent_attitude`) with
            :attr:`turned` set, so projections at a pose heading stay exact.

        Raises
        ------
        CameraError
            When the camera then sees no ground (it looks up).
        """
        t, r = float(tilt_deg), float(roll_deg)
        if not -90.0 < t <= 90.0:
            t = _wrap(t)
        if -90.0 < t <= 90.0 or t == -90.0:  # straight up: the validation says it sees nothing
            return replace(self, tilt_deg=t, roll_deg=r, turned=False)
        _, t2, r2 = equivalent_attitude(0.0, t, r)
        return replace(self, tilt_deg=t2, roll_deg=r2, turned=True)

    def scaled(self, factor: int) -> "Camera":
        """The camera of its images shrunk ``factor`` times in each direction.

        Pixel ``(u, v)`` of the small image covers ``(factor·(u + 0.5) − 0.5, factor·(v +
        0.5) − 0.5)`` of the full one (pixel centres, as the conventions count them); the
        distortion, in normalised coordinates, stays.

        Raises
        ------
        CameraError
            When ``factor`` is not a positive integer that divides width and height.
        """
        if not (isinstance(factor, (int, np.integer)) and factor >= 1
                and self.width % factor == 0 and self.height % factor == 0):
            raise CameraError(f"scale factor must be a positive integer dividing {self.width} × {self.height}, "
                              f"got {factor!r}")
        f = float(factor)
        focal = None if self.focal_sigma_px is None else self.focal_sigma_px / f
        return replace(self, width=self.width // factor, height=self.height // factor, fx=self.fx / f,
                       fy=self.fy / f, cx=(self.cx + 0.5) / f - 0.5, cy=(self.cy + 0.5) / f - 0.5,
                       focal_sigma_px=focal)

    # ------------------------------------------------------------ geometry
    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix, shape (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return self.dist is not None and any(c != 0.0 for c in self.dist)

    def rotation(self, heading_deg: float = 0.0) -> np.ndarray:
        """World-from-camera rotation for a pose heading, shape (3, 3) (a :attr:`turned`
        camera adds 180° to it)."""
        return rotation_matrix(heading_deg + 180.0 if self.turned else heading_deg, self.tilt_deg, self.roll_deg)

    def project(
        self,
        points: np.ndarray,
        *,
        x: float = 0.0,
        y: float = 0.0,
        heading_deg: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Project world points to pixels.

        Parameters
        ----------
        points : array_like, shape (n, 3) or (n, 2)
            World points in metres; ``(n, 2)`` means on the ground (z = 0).
        x, y, heading_deg : float, keyword-only
            Camera pose: ground point below the camera (metres) and heading (degrees).

        Returns
        -------
        uv : ndarray, shape (n, 2)
            Pixel coordinates (distortion applied); NaN for points not in front.
        in_front : ndarray of bool, shape (n,)
            Whether the point lies in front of the camera (``Xc_z > 0``).
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise MapmatchError(f"points must have shape (n, 2) or (n, 3), got {pts.shape}")
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        R = self.rotation(heading_deg)
        xc = (pts - np.array([x, y, self.height_m])) @ R  # rows: Rᵀ (X − C)
        in_front = xc[:, 2] > 1e-9
        uv = np.full((len(pts), 2), np.nan)
        if in_front.any():
            n = xc[in_front, :2] / xc[in_front, 2:3]
            if self.has_distortion:
                n = _distort(n, self.dist)  # type: ignore[arg-type]
            uv[in_front] = n * [self.fx, self.fy] + [self.cx, self.cy]
        return uv, in_front

    def undistort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Normalised, undistorted image coordinates of pixels, shape (n, 2)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if self.has_distortion:
            out = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, np.asarray(self.dist, float))
            return out.reshape(-1, 2)
        return (uv - [self.cx, self.cy]) / [self.fx, self.fy]

    def pixels_to_ground(
        self,
        uv: np.ndarray,
        *,
        heading_deg: float = 0.0,
        max_range_m: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Inverse perspective map: pixels to ground points relative to the camera's ground point.

        Parameters
        ----------
        uv : array_like, shape (n, 2)
            Pixel coordinates (as seen, i.e. distorted when the camera has distortion).
        heading_deg : float, keyword-only
            Heading of the camera; 0 gives the camera's own ground frame
            (+x forward along the optical axis's ground projection, +y to the left).
        max_range_m : float, optional, keyword-only
            Points farther than this from the camera's ground point are marked invalid.

        Returns
        -------
        ground : ndarray, shape (n, 2)
            Ground offsets in metres; NaN where the ray does not hit the ground.
        valid : ndarray of bool, shape (n,)
            Whether the ray hits the ground ahead (and within ``max_range_m``).
        """
        if not self.has_distortion:  # the common case, in one compiled pass (same arithmetic)
            pix = np.ascontiguousarray(np.asarray(uv, dtype=np.float64).reshape(-1, 2))
            reach = -1.0 if max_range_m is None else float(max_range_m)
            intrinsics = np.array([self.fx, self.fy, self.cx, self.cy])
            return kernels.ground_points(pix, intrinsics, self.rotation(heading_deg), float(self.height_m), reach)
        return rays_to_ground(self.pixel_rays(uv, heading_deg=heading_deg), self.height_m, max_range_m)

    def pixel_rays(self, uv: np.ndarray, *, heading_deg: float = 0.0) -> np.ndarray:
        """World directions of the rays through pixels, shape (n, 3) (not normalised)."""
        n = self.undistort_pixels(uv)
        R = self.rotation(heading_deg)
        # written out instead of ``rc @ R.T``: a multi-threaded BLAS call costs more than the
        # arithmetic at these sizes on a busy machine
        return np.column_stack([R[i, 0] * n[:, 0] + R[i, 1] * n[:, 1] + R[i, 2] for i in range(3)])

    def ground_homography(self, *, heading_deg: float = 0.0) -> np.ndarray:
        """Homography from ground offsets (metres, camera ground frame) to undistorted pixels.

        Returns
        -------
        H : ndarray, shape (3, 3)
            ``[u, v, 1]ᵀ ~ H [gx, gy, 1]ᵀ`` for ground points ``(gx, gy, 0)`` relative to
            the camera's ground point.
        """
        Rt = self.rotation(heading_deg).T
        # Xc = Rᵀ (X − C) with X = (gx, gy, 0): columns for gx, gy and the constant term.
        M = np.column_stack([Rt[:, 0], Rt[:, 1], -Rt[:, 2] * self.height_m])
        return self.K @ M

    def horizon_row_fraction(self) -> float:
        """Fraction of image corners whose rays point below the horizon (0 means no ground)."""
        corners = np.array(
            [[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1]],
            dtype=float,
        )
        return float(np.mean(self.pixel_rays(corners)[:, 2] < 0))


CameraLike = Union[Camera, Mapping[str, Any], str, "PathLike[str]"]


def load_camera(camera: CameraLike) -> Camera:
    """Turn a :class:`Camera`, a ``camera.json`` mapping or a path into a :class:`Camera`.

    Raises
    ------
    CameraError
        When the description is invalid or the file cannot be read.
    """
    if isinstance(camera, Camera):
        return camera
    if isinstance(camera, Mapping):
        return Camera.from_dict(camera)
    if isinstance(camera, (str, PathLike)):
        return Camera.from_file(camera)
    raise CameraError(f"camera must be a Camera, a mapping or a path, got {type(camera).__name__}")


def rays_to_ground(rays: np.ndarray, height_m: float, max_range_m: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Where world rays from a camera ``height_m`` above the ground meet it (numpy).

    Parameters
    ----------
    rays : ndarray, shape (n, 3)
        World directions (:meth:`Camera.pixel_rays`).
    height_m : float
        Camera height, metres.
    max_range_m : float, optional
        Points farther than this from the camera's ground point are marked invalid.

    Returns
    -------
    ground : ndarray, shape (n, 2)
        Ground offsets in metres; NaN where the ray does not hit the ground (or lands
        beyond range).
    valid : ndarray of bool, shape (n,)
    """
    down = -rays[:, 2]
    valid = down > 1e-9
    # whole-array arithmetic, no boolean row indexing (slow on (n, 2) arrays): NaN rides
    # along for the rays that miss the ground
    t = np.where(valid, height_m / np.where(valid, down, 1.0), np.nan)
    ground = rays[:, :2] * t[:, None]
    if max_range_m is not None:
        far = ground[:, 0] * ground[:, 0] + ground[:, 1] * ground[:, 1] > max_range_m * max_range_m
        valid &= ~far
        ground = np.where(far[:, None], np.nan, ground)
    return ground, valid


def paper_ipm(
    x: np.ndarray, y: np.ndarray, *, f: float, height_m: float, tilt_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's IPM, equations (3)–(5), for a centred principal point and no roll.

    Parameters
    ----------
    x, y : array_like
        Pixel position relative to the principal point, ``x`` to the right and ``y``
        upwards, in pixels.
    f : float, keyword-only
        Focal length in pixels (``fx = fy``).
    height_m, tilt_deg : float, keyword-only
        Camera height (metres) and angle below the horizon (degrees).

    Returns
    -------
    forward, lateral : ndarray
        Ground offsets from the camera's ground point, metres: ``forward`` along the
        heading, ``lateral`` to the right (the paper's image-x direction).
    """
    th = math.radians(tilt_deg)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    den = f * math.sin(th) - y * math.cos(th)
    forward = height_m * (y * math.sin(th) + f * math.cos(th)) / den
    lateral = height_m * x / den
    return forward, lateral


# ---------------------------------------------------------------- helpers
# bounds that keep every stage's memory and time finite whatever a file says
_MAX_SIDE = 8192
_MAX_PIXELS = 50_000_000
_MAX_FILE_CHARS = 100_000


def _short(value: Any) -> str:
    """``repr`` of a value, cut to 60 characters (a message stays one line)."""
    try:
        r = repr(value)
    except ValueError:  # an integer too long to print
        return f"<{type(value).__name__}>"
    return r if len(r) <= 60 else r[:57] + "..."


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CameraError(f"camera key '{key}' must be a number, got {_short(value)}")
    if isinstance(value, int) and value.bit_length() > 1000:  # float() would overflow, repr() refuse
        raise CameraError(f"camera key '{key}' is out of range, got an integer of {value.bit_length()} bits")
    v = float(value)
    if not math.isfinite(v):
        raise CameraError(f"camera key '{key}' must be finite, got {value!r}")
    return v


def _dist(value: Any) -> tuple[float, ...] | None:
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or len(value) not in (4, 5, 8, 12, 14):
        raise CameraError("camera key 'dist' must be a list of 4, 5, 8, 12 or 14 numbers")
    return tuple(_number("dist", v) for v in value)


def _validate(cam: Camera) -> None:
    for k in ("fx", "fy", "cx", "cy", "height_m", "tilt_deg", "roll_deg"):
        v = getattr(cam, k)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise CameraError(f"camera key '{k}' must be a finite number, got {v!r}")
    if not (isinstance(cam.width, int) and isinstance(cam.height, int)) or cam.width < 2 or cam.height < 2:
        raise CameraError(f"camera width/height must be whole numbers ≥ 2, got {cam.width}×{cam.height}")
    if cam.width > _MAX_SIDE or cam.height > _MAX_SIDE or cam.width * cam.height > _MAX_PIXELS:
        raise CameraError(f"camera size {cam.width}×{cam.height} is larger than mapmatch handles "
                          f"(at most {_MAX_SIDE} pixels a side and {_MAX_PIXELS // 10**6} megapixels)")
    if cam.fx <= 0 or cam.fy <= 0:
        raise CameraError(f"camera fx and fy must be positive, got fx={cam.fx}, fy={cam.fy}")
    if cam.height_m <= 0:
        raise CameraError(f"camera height_m must be positive, got {cam.height_m}")
    if not -90.0 < cam.tilt_deg <= 90.0:
        hint = ""
        if 90.0 < cam.tilt_deg < 180.0:  # a camera leaning past nadir (a refined near-nadir pose): name the fix
            _, t2, r2 = equivalent_attitude(0.0, cam.tilt_deg, cam.roll_deg)
            hint = (f"; a tilt past nadir is the same camera as tilt_deg {t2:.6g}, roll_deg {r2:.6g} with every heading "
                    f"turned by 180° (in Python: Camera.with_attitude({cam.tilt_deg:.6g}, {cam.roll_deg:.6g}) keeps "
                    f"the headings), or, looking straight down, tilt_deg 90, roll_deg 0 with the heading the image "
                    f"top faces")
        raise CameraError(f"camera tilt_deg must be in (-90, 90], got {cam.tilt_deg}{hint}")
    for k in _SIGMAS:
        v = getattr(cam, k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0):
            raise CameraError(f"camera key '{k}' must be a finite number ≥ 0, got {v!r}")
    if cam.focal_sigma_px is not None and cam.focal_sigma_px > 0.5 * min(cam.fx, cam.fy):
        raise CameraError(f"camera key 'focal_sigma_px' must be at most half of fx and fy, got {cam.focal_sigma_px!r} "
                          f"for fx={cam.fx}, fy={cam.fy}")
    if not isinstance(cam.turned, bool):
        raise CameraError(f"camera 'turned' must be True or False, got {cam.turned!r}")
    if cam.dist is not None:
        if any(not math.isfinite(c) for c in cam.dist):
            raise CameraError("camera key 'dist' must hold finite numbers")
        if any(abs(c) > 100 for c in cam.dist):
            raise CameraError("camera key 'dist' holds implausibly large coefficients")
    if not _surely_sees_ground(cam) and cam.horizon_row_fraction() == 0.0:
        raise CameraError(
            f"camera sees no ground: tilt_deg={cam.tilt_deg} looks above the horizon for every pixel"
        )


def _surely_sees_ground(cam: Camera) -> bool:
    """Whether the camera sees ground without tracing its corners' rays (a camera is built
    for every attitude a polish tries, and the trace is most of that).

    Without distortion a ray's height is an affine function of the pixel, and a principal
    point inside the image is a convex combination of the corners: when its ray points
    down (tilt > 0; roll turns the image about that ray), so does some corner's.
    """
    return (not cam.has_distortion and cam.tilt_deg > 0.0
            and 0.0 <= cam.cx <= cam.width - 1 and 0.0 <= cam.cy <= cam.height - 1)


def _distort(n: np.ndarray, dist: tuple[float, ...]) -> np.ndarray:
    """Apply OpenCV's distortion model to normalised coordinates, shape (n, 2)."""
    pts = np.column_stack([n, np.ones(len(n))]).astype(np.float64)
    uv, _ = cv2.projectPoints(
        pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), np.eye(3), np.asarray(dist, float)
    )
    return uv.reshape(-1, 2)
