"""Pose algebra shared by every output: rotations, quaternions, planar motions, extrinsics.

Frames (``conventions.md``): the map frame is right-handed with +z up (aerial: +x east,
+y north, i.e. ENU). A camera's *body* frame is FLU (+x along the optical axis, +y left,
+z up: ROS's ``camera_link``); its optical frame (x right, y down, z forward: ROS's
``camera_optical_frame``, OpenCV's) is the body frame times ``B`` of the projection formula.
mapmatch's ``heading_deg``, ``tilt_deg`` and ``roll_deg`` are the body frame's yaw, pitch
and roll: ``R_map_body = Rz(heading) · Ry(tilt) · Rx(roll)`` (positive tilt looks down,
as a positive pitch of a FLU body does).

Angles in degrees unless a name ends in ``_rad``; quaternions are ``(x, y, z, w)`` (ROS's
order) with ``w ≥ 0``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import MapmatchError
from ..geometry import wrap_deg

__all__ = ["rpy_matrix", "matrix_rpy", "quaternion_from_matrix", "matrix_from_quaternion", "body_rotation",
           "compose_odometry", "relative_odometry", "Extrinsics", "OPTICAL_FROM_BODY"]

# columns: the optical frame's x (right), y (down), z (forward) in body (FLU) axes (``B``)
OPTICAL_FROM_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rpy_matrix(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """``Rz(yaw) · Ry(pitch) · Rx(roll)`` (ROS's RPY, fixed axes x-y-z), shape (3, 3)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """``(roll, pitch, yaw)`` radians of a rotation matrix (inverse of :func:`rpy_matrix`;
    pitch in [−π/2, π/2])."""
    R = np.asarray(R, float)
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: yaw and roll share one axis; put it all in yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def quaternion_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)``, ``w ≥ 0``, of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    n = math.sqrt(sum(c * c for c in q))
    sign = -1.0 if q[3] < 0 else 1.0
    return tuple(float(sign * c / n) for c in q)  # type: ignore[return-value]


def matrix_from_quaternion(q: Sequence[float]) -> np.ndarray:
    """The rotation matrix of a quaternion ``(x, y, z, w)`` (normalised first), shape (3, 3).

    Raises
    ------
    MapmatchError
        For a quaternion that is not four finite numbers of non-zero norm.
    """
    try:
        x, y, z, w = (float(v) for v in q)
    except (TypeError, ValueError):
        raise MapmatchError(f"a quaternion must be four numbers (x, y, z, w), got {q!r}") from None
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-9:
        raise MapmatchError(f"a quaternion must be finite and non-zero, got {q!r}")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def body_rotation(heading_deg: float, tilt_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """``R_map_body`` of a camera (FLU body frame) at a mapmatch heading, tilt and roll, shape (3, 3).

    Equals :func:`mapmatch.geometry.rotation_matrix` times ``Bᵀ`` (the optical axes dropped).
    """
    return rpy_matrix(math.radians(roll_deg), math.radians(tilt_deg), math.radians(heading_deg))


# ------------------------------------------------------------------- planar motion
def compose_odometry(first: Sequence[float], then: Sequence[float]) -> tuple[float, float, float]:
    """One odometry step equal to ``first`` followed by ``then``.

    Each is ``(dx, dy, dtheta_deg)`` in the robot frame where it starts (+x forward, +y
    left, metres; counter-clockwise degrees), as :meth:`Tracker.step` takes them; ``then``
    starts where ``first`` ends.

    Examples
    --------
    >>> compose_odometry((1.0, 0.0, 90.0), (1.0, 0.0, 0.0))
    (1.0, 1.0, 90.0)
    """
    ax, ay, ah = (float(v) for v in first)
    bx, by, bh = (float(v) for v in then)
    c, s = math.cos(math.radians(ah)), math.sin(math.radians(ah))
    return ax + c * bx - s * by, ay + s * bx + c * by, ah + bh


def relative_odometry(previous: Sequence[float], current: Sequence[float]) -> tuple[float, float, float]:
    """The motion from pose ``previous`` to pose ``current`` in ``previous``'s robot frame.

    Poses are ``(x, y, heading_deg)`` in any one fixed frame (an odometry frame); the answer
    ``(dx, dy, dtheta_deg)`` is what :meth:`Tracker.step` takes (``dtheta`` wrapped to
    (−180, 180]).

    Examples
    --------
    >>> relative_odometry((1.0, 2.0, 90.0), (1.0, 3.0, 100.0))
    (1.0, 0.0, 10.0)
    """
    x0, y0, h0 = (float(v) for v in previous)
    x1, y1, h1 = (float(v) for v in current)
    c, s = math.cos(math.radians(h0)), math.sin(math.radians(h0))
    dx, dy = x1 - x0, y1 - y0
    return c * dx + s * dy, -s * dx + c * dy, float(wrap_deg(h1 - h0))


# ------------------------------------------------------------------- extrinsics
@dataclass(frozen=True)
class Extrinsics:
    """Where the camera sits on the robot: the camera body frame (FLU) in the base frame.

    The base frame is the robot's (ROS ``base_footprint``/``base_link``: +x forward, +y
    left, +z up) with its origin on the ground, so the camera's ``z`` is its height.

    Attributes
    ----------
    translation_m : ndarray, shape (3,)
        The camera centre in the base frame, metres.
    rotation : ndarray, shape (3, 3)
        ``R_base_body``: the camera body frame's axes in base axes.
    """

    translation_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        t = np.asarray(self.translation_m, float).reshape(-1)
        R = np.asarray(self.rotation, float)
        if t.shape != (3,) or not np.isfinite(t).all():
            raise MapmatchError(f"extrinsics translation must be three finite metres, got {self.translation_m!r}")
        if R.shape != (3, 3) or not np.isfinite(R).all() or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) \
                or np.linalg.det(R) < 0:
            raise MapmatchError("extrinsics rotation must be a proper 3 × 3 rotation matrix")
        object.__setattr__(self, "translation_m", t)
        object.__setattr__(self, "rotation", R)

    @classmethod
    def from_xyz_rpy(cls, xyz_m: Sequence[float], rpy_deg: Sequence[float], *, optical: bool = False) -> Extrinsics:
        """From a translation (metres) and ROS RPY angles (degrees) of the camera in the base.

        ``optical``: the angles are those of the optical frame (x right, y down, z forward),
        as a URDF's ``camera_optical_frame`` joint or ``tf2_echo base_link
        camera_optical_frame`` gives them.
        """
        xyz, rpy = _numbers("xyz_m", xyz_m, 3), _numbers("rpy_deg", rpy_deg, 3)
        R = rpy_matrix(*(math.radians(a) for a in rpy))
        return cls(np.array(xyz), R @ OPTICAL_FROM_BODY.T if optical else R)

    @classmethod
    def from_spec(cls, spec: Any) -> Extrinsics:
        """From what ``--extrinsics`` takes.

        Parameters
        ----------
        spec : str, path or mapping
            Six comma-separated numbers ``x,y,z,roll,pitch,yaw`` (metres, degrees; the
            camera body frame); a JSON file; or a mapping with ``xyz_m`` and either
            ``rpy_deg`` or ``quaternion_xyzw``, and optionally ``"optical": true``.

        Raises
        ------
        MapmatchError
            On anything else, naming what was expected.
        """
        if isinstance(spec, Extrinsics):
            return spec
        if isinstance(spec, (str, PathLike)):
            text = str(spec)
            parts = text.split(",")
            if len(parts) == 6:
                try:
                    v = [float(p) for p in parts]
                except ValueError:
                    raise MapmatchError(f"extrinsics {text!r}: six numbers x,y,z,roll,pitch,yaw expected") from None
                return cls.from_xyz_rpy(v[:3], v[3:])
            p = Path(text)
            try:
                spec = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise MapmatchError(f"extrinsics {text!r}: neither x,y,z,roll,pitch,yaw nor a readable JSON file "
                                    f"({exc})") from None
        if not isinstance(spec, Mapping):
            raise MapmatchError(f"extrinsics must be a mapping, got {type(spec).__name__}")
        unknown = sorted(set(spec) - {"xyz_m", "rpy_deg", "quaternion_xyzw", "optical"})
        if unknown:
            raise MapmatchError(f"extrinsics has unknown key(s) {', '.join(map(str, unknown))} "
                                "(known: xyz_m, rpy_deg, quaternion_xyzw, optical)")
        if "xyz_m" not in spec or ("rpy_deg" in spec) == ("quaternion_xyzw" in spec):
            raise MapmatchError("extrinsics needs xyz_m and one of rpy_deg or quaternion_xyzw")
        optical = spec.get("optical", False)
        if not isinstance(optical, bool):
            raise MapmatchError(f"extrinsics 'optical' must be true or false, got {optical!r}")
        if "rpy_deg" in spec:
            return cls.from_xyz_rpy(spec["xyz_m"], spec["rpy_deg"], optical=optical)
        R = matrix_from_quaternion(spec["quaternion_xyzw"])
        return cls(np.array(_numbers("xyz_m", spec["xyz_m"], 3)), R @ OPTICAL_FROM_BODY.T if optical else R)

    @property
    def rpy_deg(self) -> tuple[float, float, float]:
        """Roll, pitch and yaw of the camera body frame in the base frame, degrees."""
        return tuple(math.degrees(a) for a in matrix_rpy(self.rotation))  # type: ignore[return-value]

    def camera_keys(self) -> dict[str, float]:
        """``height_m``, ``tilt_deg`` and ``roll_deg`` of ``camera.json`` for a level base."""
        roll, pitch, _ = self.rpy_deg
        return {"height_m": float(self.translation_m[2]), "tilt_deg": float(pitch), "roll_deg": float(roll)}

    def planar(self) -> tuple[float, float, float]:
        """The camera's ground point and heading in the base's ground frame: ``(x, y, yaw_deg)``.

        The heading is that of the optical axis projected on the ground (for a level base).
        """
        return float(self.translation_m[0]), float(self.translation_m[1]), float(self.rpy_deg[2])

    def base_pose(self, camera_rotation: np.ndarray, camera_position_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The base's rotation and origin in the map from the camera body's.

        Parameters
        ----------
        camera_rotation : ndarray, shape (3, 3)
            ``R_map_body`` of the camera.
        camera_position_m : ndarray, shape (3,)
            The camera centre in the map, metres.

        Returns
        -------
        R_map_base : ndarray, shape (3, 3)
        p_map_base : ndarray, shape (3,)
        """
        R = np.asarray(camera_rotation, float) @ self.rotation.T
        return R, np.asarray(camera_position_m, float) - R @ self.translation_m

    def base_planar(self, x: float, y: float, heading_deg: float) -> tuple[float, float, float]:
        """The base's ground pose ``(x, y, heading_deg)`` from the camera's (level base)."""
        ex, ey, eh = self.planar()
        hb = float(wrap_deg(heading_deg - eh))
        c, s = math.cos(math.radians(hb)), math.sin(math.radians(hb))
        return x - (c * ex - s * ey), y - (s * ex + c * ey), hb

    def base_planar_jacobian(self, heading_deg: float) -> np.ndarray:
        """∂(base x, y, heading) / ∂(camera x, y, heading) at a camera heading, shape (3, 3),
        positions in metres and headings in **radians**."""
        ex, ey, eh = self.planar()
        hb = math.radians(heading_deg - eh)
        c, s = math.cos(hb), math.sin(hb)
        dx, dy = c * ex - s * ey, s * ex + c * ey
        return np.array([[1.0, 0.0, dy], [0.0, 1.0, -dx], [0.0, 0.0, 1.0]])

    def camera_odometry(self, base_odometry: Sequence[float]) -> tuple[float, float, float]:
        """The camera ground point's motion from the base's (each in its own previous frame)."""
        ex, ey, eh = self.planar()
        # E⁻¹ · Δbase · E, with E the camera's planar pose in the base
        c, s = math.cos(math.radians(eh)), math.sin(math.radians(eh))
        inv = (-(c * ex + s * ey), -(-s * ex + c * ey), -eh)
        return compose_odometry(compose_odometry(inv, base_odometry), (ex, ey, eh))


def _numbers(name: str, values: Any, n: int) -> list[float]:
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise MapmatchError(f"extrinsics {name} must be {n} numbers, got {values!r}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise MapmatchError(f"extrinsics {name} must be {n} finite numbers, got {values!r}")
    return out
