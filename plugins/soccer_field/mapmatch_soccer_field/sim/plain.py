"""A deliberately plain second renderer (flat colours, ground only) for cross-checks.

It follows ``conventions.md`` independently of the plugin's renderer: per pixel, the ray
of the conventions' formula meets z = 0; paint is white, carpet green, the rest grey.
"""

from __future__ import annotations

import numpy as np

from mapmatch.geometry import Camera


def plain_frame(field, camera: Camera, *, x: float, y: float, heading_deg: float,
                rng=None, noise: float = 6.0, carpet=(40, 140, 50), paint=(235, 235, 235),
                background=(150, 150, 150)) -> np.ndarray:
    """BGR uint8 frame, shape (height, width, 3); colours are BGR triples."""
    gen = np.random.default_rng(rng)
    vv, uu = np.mgrid[0:camera.height, 0:camera.width]
    uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    g, ok = camera.pixels_to_ground(uv, heading_deg=heading_deg)
    img = np.empty((len(uv), 3))
    img[:] = background  # above the horizon / off the carpet
    world = g[ok] + [x, y]
    (x0, x1), (y0, y1) = field.carpet
    on_carpet = (world[:, 0] >= x0) & (world[:, 0] <= x1) & (world[:, 1] >= y0) & (world[:, 1] <= y1)
    on_paint = field.distance_to_paint(world) <= 0.0
    col = np.where(on_carpet[:, None], np.array(carpet), np.array(background))
    col = np.where((on_paint & on_carpet)[:, None], np.array(paint), col)
    img[ok] = col
    img += gen.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8).reshape(camera.height, camera.width, 3)
