"""Ray-cast solids: cylinders, boxes, spheres and translucent planes; goals, robots, ball.

A primitive intersects many rays at once (a whole screen box) and shades only its hits,
with Lambert shading under one overhead light; a :class:`_Group` of primitives is culled
together and may cast a soft contact shadow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from ..field import FieldModel

if TYPE_CHECKING:
    from .scene import Scene

# Colours are BGR (OpenCV order), 8-bit.
_WHITE = (236.0, 238.0, 238.0)
_GREY = (96.0, 98.0, 100.0)
_LIGHT_GREY = (196.0, 198.0, 200.0)
_NET_BGR = (225.0, 228.0, 228.0)

_LIGHT = np.array([-0.35, 0.3, 0.89]) / np.linalg.norm([-0.35, 0.3, 0.89])
_AMBIENT, _DIFFUSE = 0.78, 0.3
_NET_ALPHA = 0.22
_BALL_RADIUS = 0.05


class _Prim:
    """A ray-castable solid: ``aabb`` (2, 3) world box, ``colour`` BGR, ``alpha`` (1 = opaque).

    ``intersect`` runs on many rays (a whole screen box), so it returns only the ray
    parameter; ``normal`` and ``shade`` are then evaluated at the hit points alone.
    """

    aabb: np.ndarray
    colour: np.ndarray
    alpha: float = 1.0
    bands: tuple[tuple[float, float, tuple[float, float, float]], ...] = ()  # (z0, z1, colour)

    def intersect(self, o: np.ndarray, d: tuple[np.ndarray, ...]) -> np.ndarray:
        """Ray parameter of the nearest hit of rays ``o + t·d`` (inf on a miss)."""
        raise NotImplementedError

    def normal(self, p: np.ndarray) -> np.ndarray:
        """Unit outward normals (k, 3) at surface points ``p`` (k, 3)."""
        raise NotImplementedError

    def shade(self, p: np.ndarray) -> np.ndarray:
        """Colours (k, 3) at surface points ``p`` (k, 3): base colour (or that of the height
        band the point is in) with Lambert shading."""
        n = self.normal(p)
        lam = np.maximum(n[:, 0] * _LIGHT[0] + n[:, 1] * _LIGHT[1] + n[:, 2] * _LIGHT[2], 0.0)
        base = np.empty((len(p), 3), np.float32)
        base[:] = self.colour
        for z0, z1, col in self.bands:
            base[(p[:, 2] >= z0) & (p[:, 2] < z1)] = col
        return base * (_AMBIENT + _DIFFUSE * lam)[:, None].astype(np.float32)


class _Cylinder(_Prim):
    """Cylinder along world axis ``axis`` through ``centre``, between ``lo`` and ``hi`` on it."""

    def __init__(self, axis: int, centre: Sequence[float], radius: float, lo: float, hi: float,
                 colour: Sequence[float], cap: bool = False) -> None:
        self.axis, self.c, self.r, self.lo, self.hi = axis, np.asarray(centre, float), radius, lo, hi
        self.cap = cap and axis == 2  # a top disc, for solids seen from above
        self.p, self.q = [k for k in range(3) if k != axis]
        box = np.array([self.c - radius, self.c + radius])
        box[:, axis] = lo, hi
        self.aabb, self.colour = box, np.asarray(colour, float)

    def intersect(self, o, d):
        p, q, ax = self.p, self.q, self.axis
        op, oq = float(o[p] - self.c[p]), float(o[q] - self.c[q])
        dp, dq = d[p], d[q]
        a = dp * dp + dq * dq
        b = dp * op + dq * oq
        disc = b * b - a * (op * op + oq * oq - self.r ** 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-b - np.sqrt(disc)) / a
            z = o[ax] + t * d[ax]
            t[~((t > 0) & (z >= self.lo) & (z <= self.hi))] = np.inf  # NaN (no root) too
            if self.cap and o[2] > self.hi:
                tc = (self.hi - o[2]) / d[2]
                on = (tc > 0) & (tc < t) & ((op + tc * dp) ** 2 + (oq + tc * dq) ** 2 <= self.r ** 2)
                t[on] = tc[on]
        return t

    def normal(self, p):
        n = np.zeros_like(p)
        n[:, self.p] = (p[:, self.p] - self.c[self.p]) / self.r
        n[:, self.q] = (p[:, self.q] - self.c[self.q]) / self.r
        if self.cap:
            top = p[:, 2] >= self.hi - 1e-6
            n[top] = (0.0, 0.0, 1.0)
        return n


class _Box(_Prim):
    """Box standing on its base: centre (cx, cy), half sizes (hx, hy), z in [z0, z1], yaw."""

    def __init__(self, cx: float, cy: float, hx: float, hy: float, z0: float, z1: float,
                 yaw: float, colour: Sequence[float]) -> None:
        self.cx, self.cy, self.cs, self.sn = cx, cy, math.cos(yaw), math.sin(yaw)
        self.lo, self.hi = np.array([-hx, -hy, z0]), np.array([hx, hy, z1])
        ext = abs(hx * self.cs) + abs(hy * self.sn), abs(hx * self.sn) + abs(hy * self.cs)
        self.aabb = np.array([[cx - ext[0], cy - ext[1], z0], [cx + ext[0], cy + ext[1], z1]])
        self.colour = np.asarray(colour, float)

    def _local(self, x: Any, y: Any) -> tuple[Any, Any]:
        return self.cs * x + self.sn * y, -self.sn * x + self.cs * y

    def intersect(self, o, d):
        lo_ = (*self._local(float(o[0] - self.cx), float(o[1] - self.cy)), float(o[2]))
        ld = (*self._local(d[0], d[1]), d[2])
        with np.errstate(divide="ignore", invalid="ignore"):
            tn, tf = None, None
            for k in range(3):  # slab method
                t1, t2 = (self.lo[k] - lo_[k]) / ld[k], (self.hi[k] - lo_[k]) / ld[k]
                n_, f_ = np.minimum(t1, t2), np.maximum(t1, t2)
                tn = n_ if tn is None else np.maximum(tn, n_)
                tf = f_ if tf is None else np.minimum(tf, f_)
            tn[~((tn <= tf) & (tn > 0))] = np.inf
        return tn

    def normal(self, p):
        lx, ly = self._local(p[:, 0] - self.cx, p[:, 1] - self.cy)
        loc = np.column_stack([lx, ly, p[:, 2]])
        mid, half = (self.lo + self.hi) / 2, (self.hi - self.lo) / 2
        rel = (loc - mid) / half  # ±1 on the face that was hit
        k = np.abs(rel).argmax(axis=1)
        nl = np.zeros_like(p)
        nl[np.arange(len(p)), k] = np.sign(rel[np.arange(len(p)), k])
        return np.column_stack([self.cs * nl[:, 0] - self.sn * nl[:, 1],
                                self.sn * nl[:, 0] + self.cs * nl[:, 1], nl[:, 2]])


class _Sphere(_Prim):
    """Sphere; with ``rot`` (3, 3) it wears black pentagons (a soccer ball) in that orientation."""

    def __init__(self, centre: Sequence[float], radius: float, colour: Sequence[float],
                 rot: np.ndarray | None = None) -> None:
        self.c, self.r, self.rot = np.asarray(centre, float), radius, rot
        self.aabb, self.colour = np.array([self.c - radius, self.c + radius]), np.asarray(colour, float)

    def intersect(self, o, d):
        oc = o - self.c
        a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        b = d[0] * oc[0] + d[1] * oc[1] + d[2] * oc[2]
        disc = b * b - a * float(oc @ oc - self.r ** 2)
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / a
            t[~(t > 0)] = np.inf
        return t

    def normal(self, p):
        return (p - self.c) / self.r

    def shade(self, p):
        col = super().shade(p)
        if self.rot is not None:
            nb = np.abs(self.normal(p) @ self.rot)
            col[(nb @ _PENTAGONS.T).max(axis=1) > 0.95] *= 0.12  # black patches
        return col


# The 12 vertex directions of an icosahedron (pentagon centres of a truncated icosahedron),
# folded to one octant by |·|: enough to pattern the ball.
_PHI = (1 + 5 ** 0.5) / 2
_PENTAGONS = np.array([[0, 1, _PHI], [1, _PHI, 0], [_PHI, 0, 1]]) / math.sqrt(1 + _PHI ** 2)


class _Plane(_Prim):
    """Axis-aligned rectangle ``coord[axis] = value`` within ``box`` (a translucent net)."""

    def __init__(self, axis: int, box: Any, colour: Sequence[float], alpha: float) -> None:
        self.axis, self.aabb = axis, np.asarray(box, float)
        self.value = float(self.aabb[0, axis])
        self.colour, self.alpha = np.asarray(colour, float), alpha

    def intersect(self, o, d):
        k = self.axis
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.value - o[k]) / d[k]
            ok = t > 0
            for j in range(3):
                if j != k:
                    pj = o[j] + t * d[j]
                    ok &= (pj >= self.aabb[0, j]) & (pj <= self.aabb[1, j])
        t[~ok] = np.inf
        return t

    def shade(self, p):
        return np.broadcast_to(np.asarray(self.colour, np.float32), p.shape)  # unlit haze


@dataclass(frozen=True)
class _Group:
    """Primitives culled together; ``shadow`` = (x, y, radius, strength) on the ground or None."""

    prims: tuple[_Prim, ...]
    aabb: np.ndarray
    boxes: np.ndarray  # (k, 2, 3) the primitives' boxes
    shadow: tuple[float, float, float, float] | None = None


def _group(prims: list[_Prim], shadow: tuple[float, float, float, float] | None = None) -> _Group:
    boxes = np.array([p.aabb for p in prims])
    return _Group(tuple(prims), np.array([boxes[:, 0].min(0), boxes[:, 1].max(0)]), boxes, shadow)


@lru_cache(maxsize=8)
def _goal_groups(field: FieldModel) -> tuple[_Group, ...]:
    """Both goals: white posts and crossbar, thin frame bars and a translucent net."""
    L, g, gh, dp = field.length / 2, field.goal_width / 2, field.goal_height, field.goal_depth
    r, rf = field.post_diameter / 2, field.goal_bar_diameter / 2
    out = []
    for sx in (-1.0, 1.0):
        xb = sx * (L + dp)
        xa, xz = sorted((sx * L, xb))
        prims: list[_Prim] = [_Cylinder(2, (sx * L, sy * g, 0), r, 0, gh, _WHITE, cap=True) for sy in (-1, 1)]
        prims.append(_Cylinder(1, (sx * L, 0, gh - r), r, -g - r, g + r, _WHITE))
        for sy in (-1, 1):
            prims.append(_Cylinder(2, (xb, sy * g, 0), rf, 0, gh, _LIGHT_GREY, cap=True))
            prims.append(_Cylinder(0, (0, sy * g, gh - rf), rf, xa, xz, _LIGHT_GREY))
            prims.append(_Cylinder(0, (0, sy * g, rf), rf, xa, xz, _WHITE))
        prims.append(_Cylinder(1, (xb, 0, gh - rf), rf, -g, g, _LIGHT_GREY))
        prims.append(_Cylinder(1, (xb, 0, rf), rf, -g, g, _WHITE))
        prims.append(_Plane(0, [[xb, -g, 0], [xb, g, gh]], _NET_BGR, _NET_ALPHA))
        for sy in (-1, 1):
            prims.append(_Plane(1, [[xa, sy * g, 0], [xz, sy * g, gh]], _NET_BGR, _NET_ALPHA))
        prims.append(_Plane(2, [[xa, -g, gh], [xz, g, gh]], _NET_BGR, _NET_ALPHA))
        out.append(_group(prims))
    return tuple(out)


# Humanoid robot parts in the robot's frame (x forward, y left): kind, lx, ly, dims,
# colour, grey height bands (joints). About 0.31 m across the arms and 0.555 m tall.
# Few parts on purpose: each costs a fixed overhead per frame.
_ROBOT_PARTS = (
    ("box", 0.02, 0.055, (0.08, 0.045, 0.0, 0.035), _LIGHT_GREY, ()),            # feet
    ("cyl", 0.0, 0.055, (0.043, 0.035, 0.29), _WHITE, ((0.15, 0.19, _GREY),)),   # legs, knees
    ("box", 0.0, 0.0, (0.06, 0.09, 0.29, 0.47), _WHITE, ((0.29, 0.33, _GREY),)), # hips, torso
    ("cyl", 0.0, 0.125, (0.031, 0.23, 0.46), _WHITE, ((0.23, 0.37, _GREY),)),    # arms
    ("cyl", 0.0, 0.0, (0.030, 0.46, 0.49), _GREY, ()),                           # neck
    ("sph", 0.0, 0.0, (0.055, 0.50), _WHITE, ()),                                # head
)


def _robot(x: float, y: float, yaw_deg: float) -> _Group:
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    prims: list[_Prim] = []
    for kind, lx, ly, dims, colour, bands in _ROBOT_PARTS:
        for side in ((1, -1) if ly else (1,)):
            wx, wy = x + c * lx - s * ly * side, y + s * lx + c * ly * side
            if kind == "box":
                part: _Prim = _Box(wx, wy, dims[0], dims[1], dims[2], dims[3], yaw, colour)
            elif kind == "cyl":
                part = _Cylinder(2, (wx, wy, 0), dims[0], dims[1], dims[2], colour, cap=True)
            else:
                part = _Sphere((wx, wy, dims[1]), dims[0], colour)
            part.bands = bands
            prims.append(part)
    return _group(prims, shadow=(x, y, 0.24, 0.4))


def _random_objects(field: FieldModel, scene: Scene, rng: np.random.Generator, x: float, y: float,
                    obstacles: Iterable[Sequence[float]] | None) -> list[_Group]:
    """Robots (given, or at random on the carpet) and the ball, none on top of the camera."""
    taken = [(x, y, 0.45)]  # keep-out discs: the camera's own robot
    groups = []
    if obstacles is not None:
        for ob in obstacles:
            ob = [float(v) for v in ob]
            groups.append(_robot(ob[0], ob[1], ob[2] if len(ob) > 2 else 0.0))
            taken.append((ob[0], ob[1], 0.3))
    else:
        (ax0, ax1), (ay0, ay1) = field.carpet - [[-0.2, 0.2]]
        for _ in range(scene.robots):
            px, py = _free_spot(rng, (ax0, ax1), (ay0, ay1), taken, 0.3)
            groups.append(_robot(px, py, rng.uniform(-180, 180)))
            taken.append((px, py, 0.3))
    for _ in range(int(scene.ball) + int(scene.extra_balls)):
        (bx0, bx1), (by0, by1) = field.bounds
        px, py = _free_spot(rng, (bx0, bx1), (by0, by1), taken, 0.1)
        q, _ = np.linalg.qr(rng.standard_normal((3, 3)))  # random orientation of the pattern
        groups.append(_group([_Sphere((px, py, _BALL_RADIUS), _BALL_RADIUS, _WHITE, rot=q)],
                             shadow=(px, py, 0.06, 0.5)))
        taken.append((px, py, 0.1))
    return groups


def _free_spot(rng: np.random.Generator, xr: tuple[float, float], yr: tuple[float, float],
               taken: list[tuple[float, float, float]], radius: float) -> tuple[float, float]:
    """A uniform random point in the box clear of the keep-out discs (last draw if none is)."""
    for _ in range(50):
        px, py = rng.uniform(*xr), rng.uniform(*yr)
        if all(math.hypot(px - tx, py - ty) > r + radius for tx, ty, r in taken):
            break
    return float(px), float(py)
