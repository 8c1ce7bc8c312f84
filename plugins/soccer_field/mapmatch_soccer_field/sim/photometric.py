"""The camera's photometric chain: lighting gain and gradient, vignetting, colour cast,
motion blur and sensor noise, applied to the rendered frame."""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from .scene import Scene


def _photometric(img: np.ndarray, scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Lighting gain and gradient, vignetting, colour cast, motion blur and sensor noise."""
    H, W = img.shape[:2]
    u = np.linspace(-1, 1, W, dtype=np.float32)
    v = np.linspace(-1, 1, H, dtype=np.float32) * (H / W)
    phi = rng.uniform(0, 2 * math.pi)
    a = 0.5 * scene.illumination_gradient
    gain = (1 + a * math.cos(phi) * u)[None, :] + (a * math.sin(phi) * v)[:, None]
    r2 = ((u * u)[None, :] + (v * v)[:, None]) / (1 + (H / W) ** 2)  # 1 in the corners
    gain *= (1 - scene.vignetting * r2) * scene.brightness
    wb = 1 + scene.white_balance * rng.standard_normal(3)
    # cv2 element-wise ops on float32: several times faster than numpy's on one core
    out = cv2.multiply(img.astype(np.float32), cv2.merge([gain * float(w) for w in wb]))
    if scene.blur_px > 0:
        out = cv2.filter2D(out, -1, _line_kernel(scene.blur_px, rng.uniform(0, math.pi)),
                           borderType=cv2.BORDER_REFLECT)
    if scene.noise_sigma > 0:
        # Gaussian noise by table lookup on random bytes: 10× cheaper than standard_normal.
        idx = np.frombuffer(rng.bytes(out.size), np.uint8).reshape(out.shape)
        noise = cv2.LUT(idx, _NOISE_TABLE * np.float32(scene.noise_sigma))
    else:
        noise = np.zeros_like(out)
    return cv2.addWeighted(out, 1.0, noise, 1.0, 0.0, dtype=cv2.CV_8U)  # rounds, saturates


def _noise_table() -> np.ndarray:
    # normal quantiles of 256 equal-probability bins
    z = np.array([NormalDist().inv_cdf((k + 0.5) / 256) for k in range(256)])
    return (z / z.std()).astype(np.float32)


_NOISE_TABLE = _noise_table()


def _line_kernel(length: float, angle: float) -> np.ndarray:
    """Normalised motion-blur kernel: a segment of ``length`` px at ``angle`` rad, splatted."""
    k = 2 * math.ceil(length / 2) + 1
    ker = np.zeros((k, k), np.float32)
    f = np.linspace(-0.5, 0.5, max(2, int(length * 4) + 1)) * length
    px, py = k // 2 + f * math.cos(angle), k // 2 + f * math.sin(angle)
    x0, y0 = np.floor(px).astype(int), np.floor(py).astype(int)
    wx, wy = px - x0, py - y0
    for dx_, dy_, w in ((0, 0, (1 - wx) * (1 - wy)), (1, 0, wx * (1 - wy)),
                        (0, 1, (1 - wx) * wy), (1, 1, wx * wy)):
        np.add.at(ker, (np.clip(y0 + dy_, 0, k - 1), np.clip(x0 + dx_, 0, k - 1)), w)
    return ker / ker.sum()
