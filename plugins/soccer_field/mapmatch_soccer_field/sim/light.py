"""Sunlight and hard shadows on the carpet: the light of a hall with windows.

Sun through a window lays bright parallelograms on the floor, cut into stripes by the window's
frame, bright enough to overexpose the paint inside them and to lift the carpet towards white;
a pillar, a robot or a goal in the sun casts a long dark shadow with a sharp edge. Both are
fixed in the venue (drawn from its seed, like the carpet) and stored as a gain texture on the
ground, which each frame samples with the ground's own affine map (:mod:`.texture`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from ..field import FieldModel
from .rays import _RayGrid

__all__ = ["LightTexture", "light_texture", "draw_light"]

_TEXEL = 0.01  # m: edges stay sharp (a frame's texels are 0.5–2 cm wide)


@dataclass(frozen=True)
class LightTexture:
    """A gain per ground texel (1: unlit change), rows along +y, columns along +x.

    Attributes
    ----------
    gain : ndarray of float32, shape (rows, cols, 2)
        Per texel the gain on the ground's colour and the white added to it (levels): sun
        lifts every channel (the carpet's fibres glint), a shadow only darkens.
    texel : float
        Texel size, metres.
    origin : (float, float)
        World position of the texture's outer corner, metres.
    """

    gain: np.ndarray
    texel: float
    origin: tuple[float, float]


@lru_cache(maxsize=4)
def light_texture(field: FieldModel, sun_patches: int, hard_shadows: int, seed: int) -> LightTexture | None:
    """The venue's sunlight (``sun_patches`` windows' worth) and ``hard_shadows`` shadows, or
    None when there is neither.

    Each sun patch is a parallelogram 0.6–1.4 m wide and 2–4.5 m long along the sun's
    azimuth, split by 1–3 frame bars into stripes, of gain 1.7–2.5 plus 20–60 levels of white;
    each shadow a bar 0.08–0.35 m
    wide and 0.8–3 m long, of gain 0.35–0.6, mostly along the same azimuth (the sun casts
    them), both anywhere on the carpet.
    """
    if sun_patches <= 0 and hard_shadows <= 0:
        return None
    rng = np.random.default_rng([seed, 7])
    (cx0, cx1), (cy0, cy1) = field.carpet
    nx, ny = int(math.ceil((cx1 - cx0) / _TEXEL)), int(math.ceil((cy1 - cy0) / _TEXEL))
    gain = np.ones((ny, nx), np.float32)
    lift = np.zeros((ny, nx), np.float32)
    sun = float(rng.uniform(-math.pi, math.pi))  # the sun's azimuth (the patches' long direction)

    def poly(cx: float, cy: float, length: float, width: float, angle: float, skew: float = 0.0) -> np.ndarray:
        u = np.array([math.cos(angle), math.sin(angle)])
        w = np.array([-u[1], u[0]])
        c = np.array([cx, cy])
        s = skew * u
        corners = [c - u * length / 2 - w * width / 2, c + u * length / 2 - w * width / 2 + s,
                   c + u * length / 2 + w * width / 2 + s, c - u * length / 2 + w * width / 2]
        return np.rint((np.array(corners) - [cx0, cy0]) / _TEXEL).astype(np.int32)

    for _ in range(int(sun_patches)):
        cx, cy = rng.uniform(cx0, cx1), rng.uniform(cy0, cy1)
        length, width = rng.uniform(2.0, 4.5), rng.uniform(0.6, 1.4)
        bars = int(rng.integers(1, 4))
        g, white = float(rng.uniform(1.7, 2.5)), float(rng.uniform(20.0, 60.0))
        angle = sun + float(rng.normal(0, 0.05))
        mask = np.zeros_like(gain, np.uint8)
        cv2.fillPoly(mask, [poly(cx, cy, length, width, angle, float(rng.uniform(-0.4, 0.4)))], 255, cv2.LINE_AA)
        for k in range(bars):  # the window frame's bars: dark stripes across the patch
            t = (k + 1) / (bars + 1) - 0.5
            bx, by = cx + t * length * math.cos(angle), cy + t * length * math.sin(angle)
            cv2.fillPoly(mask, [poly(bx, by, 0.08, width * 1.5, angle)], 0, cv2.LINE_AA)
        a = mask.astype(np.float32) / 255.0  # anti-aliased edges: sharp, not stair-stepped
        gain *= 1.0 + (g - 1.0) * a
        lift += white * a
    for _ in range(int(hard_shadows)):
        cx, cy = rng.uniform(cx0, cx1), rng.uniform(cy0, cy1)
        mask = np.zeros_like(gain, np.uint8)
        angle = sun + (float(rng.normal(0, 0.1)) if rng.random() < 0.8 else float(rng.uniform(-math.pi, math.pi)))
        cv2.fillPoly(mask, [poly(cx, cy, rng.uniform(0.8, 3.0), rng.uniform(0.08, 0.35), angle)], 255, cv2.LINE_AA)
        a = mask.astype(np.float32) / 255.0
        dark = float(rng.uniform(0.35, 0.6))
        gain *= 1.0 + (dark - 1.0) * a
        lift *= 1.0 + (dark - 1.0) * a  # a shadow in a sunlit patch takes its glint too
    out = np.dstack([gain, lift])
    out.setflags(write=False)
    return LightTexture(out, _TEXEL, (float(cx0), float(cy0)))


def draw_light(buf: np.ndarray, grid: _RayGrid, light: LightTexture, x: float, y: float, heading: float) -> None:
    """Multiply the ground sub-pixels of ``buf`` (BGRA, drawn by the ground pass) by the light."""
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    res = light.texel
    M = np.array([[c / res, -s / res, (x - light.origin[0]) / res - 0.5],
                  [s / res, c / res, (y - light.origin[1]) / res - 0.5]])
    for r0, r1, level in grid.bands:
        if level < 0:
            continue
        maps = cv2.transform(grid.g0[r0:r1], M)
        g = cv2.remap(light.gain, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                      borderValue=(1.0, 0.0))
        band = buf[r0:r1, :, :3].astype(np.float32) * g[..., :1] + g[..., 1:]
        buf[r0:r1, :, :3] = np.clip(band, 0, 255).astype(np.uint8)
