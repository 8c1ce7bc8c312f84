"""The room around the field: walls with advertising boards and an audience, and a ceiling.

The walls are one texture unrolled along the perimeter, a property of the venue (cached);
a frame casts a ray per output pixel at them in the rows where a wall can be nearer than
the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..field import FieldModel

if TYPE_CHECKING:
    from .rays import _RayGrid

_CEILING_BGR = (58, 56, 54)
_ROOM_GAP = 1.5         # floor between the carpet edge and the walls, m
_WALL_HEIGHT = 3.2      # m; above it the ceiling
_WALL_TEXEL = 0.01      # m


@dataclass(frozen=True)
class _Room:
    """Walls at ``x = ±rx``, ``y = ±ry``; ``tex`` BGRA unrolled along the perimeter.

    Perimeter coordinate ``s`` runs anticlockwise (seen from above) from the corner
    ``(rx, −ry)``; texture row 0 is the wall top ``height``.
    """

    rx: float
    ry: float
    height: float
    tex: np.ndarray


@lru_cache(maxsize=4)
def _room(field: FieldModel, seed: int) -> _Room:
    rx = float(field.carpet[0, 1]) + _ROOM_GAP
    ry = float(field.carpet[1, 1]) + _ROOM_GAP
    rng = np.random.default_rng([seed, 2])
    w, h = math.ceil(4 * (rx + ry) / _WALL_TEXEL), math.ceil(_WALL_HEIGHT / _WALL_TEXEL)
    tex = np.empty((h, w, 3), np.uint8)
    tex[:] = (150, 160, 170)  # plain wall above the audience
    _audience(tex, rng, z0=0.95, z1=2.5)
    _boards(tex, rng, z0=0.05, z1=0.9)
    tex[_zrows(0.0, 0.05, h)] = (30, 30, 30)  # skirting
    tex[_zrows(0.9, 0.95, h)] = (40, 40, 40)  # top rail of the boards
    tex = cv2.GaussianBlur(tex, (0, 0), 1.2)
    out = np.dstack([tex, np.full((h, w), 255, np.uint8)])
    out.setflags(write=False)
    return _Room(rx, ry, _WALL_HEIGHT, out)


def _zrows(z0: float, z1: float, h: int) -> slice:
    """Texture rows of the heights [z0, z1) (row 0 is the wall top)."""
    return slice(max(0, int((_WALL_HEIGHT - z1) / _WALL_TEXEL)), min(h, int((_WALL_HEIGHT - z0) / _WALL_TEXEL)))


def _boards(tex: np.ndarray, rng: np.random.Generator, *, z0: float, z1: float) -> None:
    """Advertising boards, a third of them white with dark lettering (line-like clutter)."""
    # No carpet-like greens: a green board above the field would merge with the carpet
    # for any field-boundary detector, a harder case than these defaults are meant to be.
    palette = [(235, 235, 235), (235, 235, 235), (230, 232, 225), (160, 60, 20), (30, 30, 190),
               (30, 30, 30), (120, 120, 120), (20, 160, 230), (120, 40, 110)]
    rows = _zrows(z0, z1, tex.shape[0])
    c = 0
    while c < tex.shape[1]:
        wd = int(rng.uniform(1.2, 3.5) / _WALL_TEXEL)
        bg = palette[rng.integers(len(palette))]
        tex[rows, c:c + wd] = bg
        ink = (40, 40, 40) if sum(bg) > 500 else (235, 235, 235)
        for _ in range(rng.integers(1, 5)):  # lettering blocks and stripes
            lx, lw = c + int(rng.uniform(0, 0.7) * wd), int(rng.uniform(0.05, 0.4) * wd)
            a, b = sorted(rng.uniform(rows.start, rows.stop, 2).astype(int))
            tex[a:b + 3, lx:min(lx + lw, c + wd)] = ink
        c += wd + int(rng.uniform(0.0, 0.1) / _WALL_TEXEL)


def _audience(tex: np.ndarray, rng: np.random.Generator, *, z0: float, z1: float) -> None:
    """Rows of spectators: dark stands, shirts of every colour (many white), heads."""
    rows = _zrows(z0, z1, tex.shape[0])
    tex[rows] = (45, 42, 40)
    shirts = [(235, 235, 235), (240, 240, 240), (30, 30, 30), (150, 40, 20), (40, 40, 170),
              (130, 60, 120), (40, 180, 220), (120, 120, 120), (200, 200, 205)]
    skins = [(150, 180, 220), (110, 140, 190), (60, 90, 140), (90, 120, 160)]
    n = int(tex.shape[1] * _WALL_TEXEL * rng.uniform(4.0, 7.0))  # spectators per metre
    u = rng.uniform(0, tex.shape[1], n).astype(int)
    zb = rng.uniform(z0, z1 - 0.5, n)
    for ui, z in zip(u, zb):
        r_body = int(rng.uniform(0.17, 0.24) / _WALL_TEXEL)
        vb = int((_WALL_HEIGHT - z - 0.2) / _WALL_TEXEL)
        cv2.ellipse(tex, (int(ui), vb), (r_body, int(0.22 / _WALL_TEXEL)), 0, 180, 360,
                    shirts[rng.integers(len(shirts))], -1)
        cv2.rectangle(tex, (int(ui) - r_body, vb), (int(ui) + r_body, vb + int(0.25 / _WALL_TEXEL)),
                      shirts[rng.integers(len(shirts))], -1)
        cv2.circle(tex, (int(ui), vb - int(0.3 / _WALL_TEXEL)), int(0.1 / _WALL_TEXEL),
                   skins[rng.integers(len(skins))], -1)
    tex[: rows.start] = (150, 160, 170)  # keep heads inside the stands band


def _draw_walls(buf: np.ndarray, grid: _RayGrid, room: _Room, x: float, y: float,
                heading: float, h: float) -> None:
    """Walls where they are nearer than the ground, in the rows that can reach a wall.

    Walls are far and soft, so they are cast once per output pixel (not per sub-pixel)
    and spread over its sub-pixels; only the wall-or-ground test is per sub-pixel.
    """
    d_min = min(room.rx - x, room.rx + x, room.ry - y, room.ry + y)
    if d_min <= 0:  # camera outside the room: no walls to see
        return
    rows = np.flatnonzero(grid.row_range_max > d_min)
    if not len(rows):
        return
    ss = grid.ss
    r0, r1 = rows[0] // ss * ss, -(-(rows[-1] + 1) // ss) * ss
    ray = grid.ray0[r0 + ss // 2:r1:ss, ss // 2::ss]
    t, col = _wall_cast(ray, room, x, y, heading, h)
    size = (grid.cols, r1 - r0)
    if ss > 1:
        t = cv2.resize(t, size, interpolation=cv2.INTER_NEAREST)
        col = cv2.resize(col, size, interpolation=cv2.INTER_NEAREST)
    seen = t < grid.t_ground[r0:r1]
    # one 32-bit word per BGRA pixel: a 2-D masked copy is much cheaper than a 3-D one
    np.copyto(buf[r0:r1].view(np.uint32)[..., 0], col.view(np.uint32)[..., 0], where=seen)


def _wall_cast(ray: np.ndarray, room: _Room, x: float, y: float, heading: float,
               h: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameter (rows, cols) and BGRA colour (rows, cols, 4) of the wall hit of each ray."""
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    X, Y, Z = ray[..., 0], ray[..., 1], ray[..., 2]
    dx, dy = c * X - s * Y, s * X + c * Y
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = (np.copysign(np.float32(room.rx), dx) - np.float32(x)) / dx
        ty = (np.copysign(np.float32(room.ry), dy) - np.float32(y)) / dy
    on_x = tx < ty
    t = np.where(on_x, tx, ty)
    along = np.where(on_x, y + t * dy, x + t * dx)
    # perimeter offset and direction of the four walls: +x, +y, −x, −y
    wall = np.where(on_x, np.where(dx > 0, 0, 2), np.where(dy > 0, 1, 3))
    off = np.array([room.ry, 2 * room.ry + room.rx, 3 * room.ry + 2 * room.rx,
                    4 * room.ry + 3 * room.rx], np.float32)
    sign = np.array([1, -1, -1, 1], np.float32)
    mx = (off[wall] + sign[wall] * along) / np.float32(_WALL_TEXEL) - np.float32(0.5)
    my = (np.float32(room.height - h) - t * Z) / np.float32(_WALL_TEXEL) - np.float32(0.5)
    col = cv2.remap(room.tex, mx, my, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=(*_CEILING_BGR, 255))
    return t, col
