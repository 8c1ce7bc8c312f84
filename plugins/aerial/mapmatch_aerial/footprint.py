"""Where an aircraft camera's view lies on the ground (``conventions.md``'s formula)."""

from __future__ import annotations

import numpy as np

from mapmatch.geometry import Camera

__all__ = ["ground_points", "footprint", "outline"]


def ground_points(camera: Camera, *, x: float, y: float, heading_deg: float,
                  step: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Map points seen by every ``step``-th pixel.

    Returns
    -------
    xy : ndarray, shape (rows, cols, 2)
        Map ``x, y`` in metres (NaN above the horizon).
    hit : ndarray of bool, shape (rows, cols)
        Whether the pixel's ray meets the ground.
    """
    vv, uu = np.mgrid[0:camera.height:step, 0:camera.width:step]
    uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    g, ok = camera.pixels_to_ground(uv, heading_deg=heading_deg)
    xy = g + [x, y]
    return xy.reshape(*uu.shape, 2), ok.reshape(uu.shape)


def footprint(camera: Camera, *, x: float = 0.0, y: float = 0.0, heading_deg: float = 0.0,
              max_range_m: float | None = None) -> np.ndarray:
    """Ground outline of the image border, shape (k, 2), metres (rays that miss the ground dropped)."""
    w, h = camera.width - 1, camera.height - 1
    n = 16
    t = np.linspace(0, 1, n, endpoint=False)
    border = np.concatenate([np.column_stack([t * w, 0 * t]), np.column_stack([w + 0 * t, t * h]),
                             np.column_stack([w - t * w, h + 0 * t]), np.column_stack([0 * t, h - t * h])])
    g, ok = camera.pixels_to_ground(border, heading_deg=heading_deg, max_range_m=max_range_m)
    return g[ok] + [x, y]


def outline(camera: Camera, *, x: float = 0.0, y: float = 0.0, heading_deg: float = 0.0,
            max_range_m: float, n: int = 16) -> np.ndarray:
    """Ground outline of the image border, shape (4n, 2), metres: where a border ray meets the
    ground within ``max_range_m``, else the point ``max_range_m`` away in the ray's ground
    direction (rays above the horizon are cut there, not dropped)."""
    w, h = camera.width - 1, camera.height - 1
    t = np.linspace(0, 1, n, endpoint=False)
    border = np.concatenate([np.column_stack([t * w, 0 * t]), np.column_stack([w + 0 * t, t * h]),
                             np.column_stack([w - t * w, h + 0 * t]), np.column_stack([0 * t, h - t * h])])
    g, ok = camera.pixels_to_ground(border, heading_deg=heading_deg, max_range_m=max_range_m)
    rays = camera.pixel_rays(border, heading_deg=heading_deg)[:, :2]
    norm = np.hypot(rays[:, 0], rays[:, 1])
    far = rays * (max_range_m / np.where(norm > 0, norm, 1.0))[:, None]
    pts = np.where(ok[:, None], g, far)
    return pts[ok | (norm > 0)] + [x, y]
