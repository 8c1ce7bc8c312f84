"""The ground: carpet, paint and floor baked into a texture, and drawn with one remap.

The texture belongs to the field and the venue (cached per field, carpet texture, line
wear and venue seed): a 5 mm level and a 2 cm level for far rows, against aliasing; the
ray grid's bands choose the level of each run of rows.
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

# Colours are BGR (OpenCV order), 8-bit.
_CARPET_BGR = (52.0, 138.0, 44.0)
_PAINT_BGR = (232.0, 238.0, 236.0)
_FLOOR_BGR = (112, 110, 106)

_TEXEL = 0.005          # ground texture resolution, m (a 5 cm line is 10 texels wide)
_COARSE = 4             # the far level is 4× coarser (2 cm)
_MARGIN = 0.3           # texture margin of floor around the carpet, m


@dataclass(frozen=True)
class _GroundTexture:
    """Carpet, paint and floor, BGRA uint8, rows along +y and columns along +x.

    ``levels[k]`` has texels ``texels[k]`` metres wide; texel (i, j) of a level is centred
    at ``origin + ((j + ½)·texel, (i + ½)·texel)``.
    """

    levels: tuple[np.ndarray, ...]
    texels: tuple[float, ...]
    origin: tuple[float, float]


@lru_cache(maxsize=4)
def _ground_texture(field: FieldModel, carpet_texture: float, line_wear: float,
                    seed: int) -> _GroundTexture:
    rng = np.random.default_rng([seed, 1])
    (cx0, cx1), (cy0, cy1) = field.carpet
    x0, y0 = cx0 - _MARGIN, cy0 - _MARGIN
    step = _TEXEL * _COARSE  # sizes in whole coarse texels, so both levels align
    nx = _COARSE * math.ceil((cx1 - cx0 + 2 * _MARGIN) / step)
    ny = _COARSE * math.ceil((cy1 - cy0 + 2 * _MARGIN) / step)
    xs = x0 + (np.arange(nx) + 0.5) * _TEXEL
    ys = y0 + (np.arange(ny) + 0.5) * _TEXEL
    cover = _paint_coverage(field, xs, ys)
    if line_wear > 0:
        cover *= _wear(rng, cover, line_wear)
    col = _carpet(rng, xs, ys, carpet_texture)
    paint = np.asarray(_PAINT_BGR, np.float32) * (1 + 0.02 * _smooth_noise(rng, cover.shape, 20))[..., None]
    col += cover[..., None] * (paint - col)
    on = ((xs >= cx0) & (xs <= cx1))[None, :] & ((ys >= cy0) & (ys <= cy1))[:, None]
    col[~on] = _FLOOR_BGR
    fine = np.dstack([np.clip(col + 0.5, 0, 255).astype(np.uint8), np.full(on.shape, 255, np.uint8)])
    coarse = cv2.resize(fine, (nx // _COARSE, ny // _COARSE), interpolation=cv2.INTER_AREA)
    for a in (fine, coarse):
        a.setflags(write=False)
    return _GroundTexture((fine, coarse), (_TEXEL, _TEXEL * _COARSE), (x0, y0))


def _paint_coverage(field: FieldModel, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Fraction of each texel covered by paint, shape (len(ys), len(xs)), float32.

    Paint is where ``field.distance_to_paint == 0``, i.e. within ``line_width / 2`` of a
    line centre. The coverage is linear in that signed distance across one texel, so a
    bilinear lookup puts the 50 % edge on the true edge to a small fraction of a texel.
    Only texels near some line are evaluated (the exact distance is costly).
    """
    half = field.line_width / 2
    reach = half + 2 * _TEXEL
    near = np.zeros((len(ys), len(xs)), bool)
    boxes = [(min(a, c), max(a, c), min(b, d), max(b, d)) for a, b, c, d in field.segments()]
    boxes += [(cx - r, cx + r, cy - r, cy + r) for cx, cy, r in field.circles()]
    for bx0, bx1, by0, by1 in boxes:
        j0, j1 = np.searchsorted(xs, [bx0 - reach, bx1 + reach])
        i0, i1 = np.searchsorted(ys, [by0 - reach, by1 + reach])
        near[i0:i1, j0:j1] = True
    ii, jj = np.nonzero(near)
    d = field.distance_to_centrelines(np.column_stack([xs[jj], ys[ii]])) - half
    cover = np.zeros(near.shape, np.float32)
    cover[ii, jj] = np.clip(0.5 - d / _TEXEL, 0.0, 1.0)
    return cover


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cell: float) -> np.ndarray:
    """Smooth random field with features about ``cell`` texels across, unit std, float32."""
    small = rng.standard_normal((int(shape[0] / cell) + 3, int(shape[1] / cell) + 3)).astype(np.float32)
    big = cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return (big - big.mean()) / (big.std() + 1e-9)


def _carpet(rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray, amp: float) -> np.ndarray:
    """Carpet colour per texel, float32 (ny, nx, 3): grain, blotches, patches and stripes."""
    shape = (len(ys), len(xs))
    base = np.asarray(_CARPET_BGR, np.float32)
    if amp == 0:
        return np.broadcast_to(base, shape + (3,)).copy()
    grain = rng.standard_normal(shape).astype(np.float32)
    grain = cv2.GaussianBlur(grain, (0, 0), sigmaX=0.9, sigmaY=0.7)  # fibre tufts, ~1 cm
    grain /= grain.std() + 1e-9
    blotch = _smooth_noise(rng, shape, 0.10 / _TEXEL)
    patch = _smooth_noise(rng, shape, 0.8 / _TEXEL)
    # Mowing / roll stripes: soft bands across one axis of the field.
    width = rng.uniform(0.5, 1.0)
    along_x = rng.random() < 0.5
    coord = xs[None, :] if along_x else ys[:, None]
    stripes = np.tanh(2.5 * np.sin(np.pi * (coord - coord.min()) / width)).astype(np.float32)
    lum = 1 + amp * (0.45 * grain + 0.5 * blotch + 0.5 * patch + 0.7 * stripes)
    hue = amp * _smooth_noise(rng, shape, 0.4 / _TEXEL)  # a little yellow/blue drift
    col = base * lum[..., None]
    col[..., 2] += 25 * hue
    col[..., 0] -= 15 * hue
    return col


def _wear(rng: np.random.Generator, cover: np.ndarray, fraction: float) -> np.ndarray:
    """Multiplier removing about ``fraction`` of the painted texels in blotchy patches."""
    if fraction >= 1:
        return np.zeros_like(cover)
    n = 0.75 * _smooth_noise(rng, cover.shape, 0.06 / _TEXEL) \
        + 0.25 * _smooth_noise(rng, cover.shape, 0.015 / _TEXEL)
    painted = cover > 0.5
    q = float(np.quantile(n[painted], fraction)) if painted.any() else 0.0
    return np.clip((n - q) / 0.2 + 0.5, 0.0, 1.0).astype(np.float32)


def _draw_ground(buf: np.ndarray, grid: _RayGrid, tex: _GroundTexture, x: float, y: float,
                 heading: float) -> None:
    """Carpet/paint/floor for every sub-pixel: one affine map and a remap per row band."""
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    border = (*_FLOOR_BGR, 255)
    for r0, r1, level in grid.bands:
        if level < 0:
            buf[r0:r1] = border
            continue
        img, res = tex.levels[level], tex.texels[level]
        # world = (x, y) + Rz(heading)·g0, then to texel coordinates of this level
        M = np.array([[c / res, -s / res, (x - tex.origin[0]) / res - 0.5],
                      [s / res, c / res, (y - tex.origin[1]) / res - 0.5]])
        maps = cv2.transform(grid.g0[r0:r1], M)
        buf[r0:r1] = cv2.remap(img, maps, None, cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=border)
