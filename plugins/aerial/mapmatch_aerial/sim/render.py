"""Rendering what an aircraft camera sees of an orthophoto (``conventions.md``'s formula).

Per pixel: the ray of the conventions' formula (distortion honoured) meets z = 0 at a
map point; the orthophoto is sampled there with ``cv2.remap`` in the map's metric frame.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from mapmatch.geometry import Camera
from mapmatch.errors import CameraError, MapError

from ..footprint import footprint, ground_points
from ..georef import GeoRaster

__all__ = ["render_view", "sample_pose"]

_INTERP = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


def render_view(
    ortho: GeoRaster,
    camera: Camera,
    *,
    x: float,
    y: float,
    heading_deg: float,
    interpolation: str = "linear",
    outside: str = "error",
    sky: tuple[int, int, int] = (235, 206, 135),
) -> np.ndarray:
    """The camera's view of an orthophoto, BGR uint8, shape (height, width, 3).

    Parameters
    ----------
    ortho : GeoRaster
        The map (bands R, G, B — or one grey band).
    camera : Camera
        The camera; ``height_m`` is the altitude above the ground.
    x, y, heading_deg : float, keyword-only
        Ground point below the camera (map metres) and heading (degrees CCW from +x).
    interpolation : {"nearest", "linear", "cubic"}, keyword-only
        Map sampling.
    outside : {"error", "black"}, keyword-only
        What a pixel whose ground point leaves the map does: raise, or become black.
    sky : tuple, keyword-only
        BGR colour of pixels above the horizon.

    Raises
    ------
    CameraError
        When no pixel sees the ground.
    MapError
        When the view leaves the map and ``outside="error"``.
    """
    if interpolation not in _INTERP:
        raise ValueError(f"interpolation must be one of {', '.join(_INTERP)}, got {interpolation!r}")
    xy, hit = ground_points(camera, x=x, y=y, heading_deg=heading_deg)
    if not hit.any():
        raise CameraError("the camera sees no ground (it looks above the horizon)")
    col, row = ortho.world_to_pixel(xy[..., 0], xy[..., 1])
    col = np.where(hit, col, -10.0).astype(np.float32)
    row = np.where(hit, row, -10.0).astype(np.float32)
    data = ortho.data
    rgb = data[..., :3] if data.shape[2] >= 3 else np.repeat(data[..., :1], 3, axis=2)
    rgb = np.ascontiguousarray(rgb)
    out = cv2.remap(rgb, col, row, _INTERP[interpolation], borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
    ok = cv2.remap(ortho.valid.astype(np.uint8), col, row, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                   borderValue=0) > 0
    if out.dtype.kind == "f":
        ok &= np.isfinite(out).all(axis=2)
    missing = hit & ~ok
    if missing.any() and outside == "error":
        frac = missing.mean()
        raise MapError(f"the view at ({x:.1f}, {y:.1f}) leaves the map ({100 * frac:.1f}% of pixels off it)")
    out = np.where(ok[..., None], np.nan_to_num(out.astype(np.float32), nan=0.0), 0.0)
    img = np.clip(out[..., ::-1] + 0.5, 0, 255).astype(np.uint8)  # RGB → BGR
    img[~hit] = sky
    return img


def sample_pose(ortho: GeoRaster, camera: Camera, *, rng: Any, heading_deg: float | None = None,
                margin_m: float = 0.0, tries: int = 200) -> tuple[float, float, float]:
    """A random pose whose whole view lies on valid map data.

    Returns
    -------
    x, y, heading_deg : float

    Raises
    ------
    MapError
        When no such pose was found (the footprint is too large for the map).
    """
    gen = np.random.default_rng(rng)
    (x0, x1), (y0, y1) = ortho.bounds
    for _ in range(tries):
        h = float(gen.uniform(-180, 180)) if heading_deg is None else heading_deg
        fp = footprint(camera, heading_deg=h)
        lo, hi = fp.min(axis=0) - margin_m, fp.max(axis=0) + margin_m
        if (hi - lo)[0] > x1 - x0 or (hi - lo)[1] > y1 - y0:
            continue
        x = float(gen.uniform(x0 - lo[0], x1 - hi[0]))
        y = float(gen.uniform(y0 - lo[1], y1 - hi[1]))
        if _on_data(ortho, fp + [x, y]):
            return x, y, h
    raise MapError("no pose keeps this camera's view on the map (footprint larger than the map)")


def _on_data(ortho: GeoRaster, pts: np.ndarray) -> bool:
    c, r = ortho.world_to_pixel(pts[:, 0], pts[:, 1])
    rows, cols = ortho.shape
    ci, ri = np.rint(c).astype(int), np.rint(r).astype(int)
    inside = (ci >= 0) & (ci < cols) & (ri >= 0) & (ri < rows)
    return bool(inside.all() and ortho.valid[ri, ci].all())
