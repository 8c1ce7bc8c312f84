"""Debug overlays: what the locator saw in an image and where it put the map.

:func:`debug_image` draws, over the camera image, the feature pixels the extractor found, the
map's features projected at the answer and at its rival, the horizon and the field boundary
the extractor found, so that a user sees why a frame located (or did not).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from .contracts import FeaturePixels
from .errors import CameraError
from .geometry import Camera
from .grid import MapGrid

__all__ = ["debug_image", "posed_camera", "project_map", "horizon_pixels", "COLOURS"]

# BGR colours of the overlay's layers
COLOURS = {"features": (255, 0, 255), "answer": (0, 230, 0), "rival": (0, 140, 255), "horizon": (255, 255, 0),
           "boundary": (0, 255, 255), "text": (255, 255, 255)}


def posed_camera(camera: Camera, attitude: Any) -> Camera:
    """``camera`` with a hypothesis's attitude correction (tilt, roll, height scale) applied.

    Parameters
    ----------
    camera : Camera
        The nominal camera.
    attitude : AttitudeCorrection or None
        The correction (None: the nominal camera).
    """
    if attitude is None:
        return camera
    tilt, roll = camera.attitude_deg
    cam = camera.with_attitude(tilt + attitude.tilt_deg, roll + attitude.roll_deg)
    return cam.with_(height_m=camera.height_m * attitude.height_scale)


def project_map(grid: MapGrid, camera: Camera, *, x: float, y: float, heading_deg: float,
                max_range_m: float = 8.0) -> np.ndarray:
    """Pixels of the map's feature cells the camera at a pose sees, shape (k, 2).

    Parameters
    ----------
    grid : MapGrid
        The map.
    camera : Camera
        The camera (attitude included).
    x, y, heading_deg : float, keyword-only
        The pose: metres and degrees, map frame.
    max_range_m : float, keyword-only
        Cells farther than this from the camera's ground point are left out.
    """
    rows, cols = np.nonzero(grid.support)
    xy = grid.cell_to_world(np.column_stack([cols, rows]).astype(float))
    near = np.hypot(xy[:, 0] - x, xy[:, 1] - y) <= max_range_m
    uv, front = camera.project(xy[near], x=x, y=y, heading_deg=heading_deg)
    uv = uv[front]
    inside = (uv[:, 0] >= -0.5) & (uv[:, 0] < camera.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < camera.height - 0.5)
    return uv[inside]


def horizon_pixels(camera: Camera, *, samples: int = 64) -> np.ndarray:
    """Pixels of the horizon (rays level with the camera centre) across the image, shape (k, 2)."""
    tilt, roll = camera.attitude_deg
    half = np.degrees(np.arctan2(camera.width, camera.fx)) + 10.0  # beyond the corners
    az = np.radians(np.linspace(-half, half, samples))
    far = 1e5
    pts = np.column_stack([far * np.cos(az), far * np.sin(az), np.full(samples, camera.height_m)])
    uv, front = camera.project(pts, x=0.0, y=0.0, heading_deg=0.0)
    return uv[front & np.isfinite(uv).all(axis=1)]


def debug_image(image: np.ndarray, *, camera: Camera, grid: MapGrid | None = None,
                features: FeaturePixels | None = None, answer: Any = None, rival: Any = None,
                note: str = "") -> np.ndarray:
    """The image with the locator's view drawn over it (BGR uint8, the image's shape).

    Layers: feature pixels (magenta), the map projected at ``answer`` (green) and at
    ``rival`` (orange) — each through the camera attitude its polish found —, the horizon
    (cyan), the field boundary the extractor found (yellow), and a legend.

    Parameters
    ----------
    image : ndarray, shape (height, width, 3)
        The camera image, BGR uint8 (not modified).
    camera : Camera, keyword-only
        The nominal camera.
    grid : MapGrid or None, keyword-only
        The map (None: no map layers).
    features : FeaturePixels or None, keyword-only
        What the extractor found (its ``boundary``, when it has one, is drawn).
    answer, rival : LocateResult, Hypothesis or None, keyword-only
        Poses to project the map at (anything with ``x``, ``y``, ``heading_deg`` and an
        optional ``attitude``).
    note : str, keyword-only
        A line of text for the legend (the result, or why there is none).
    """
    out = np.ascontiguousarray(image.copy())
    H, W = out.shape[:2]
    if features is not None:
        uv = np.rint(np.asarray(features.uv, float)).astype(np.int64).reshape(-1, 2)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
        out[uv[ok, 1], uv[ok, 0]] = COLOURS["features"]
        boundary = getattr(features, "boundary", None)
        if boundary is not None and len(boundary) > 1:
            cv2.polylines(out, [np.rint(np.asarray(boundary, float)).astype(np.int32)], False,
                          COLOURS["boundary"], 1, cv2.LINE_8)
    dot = max(1, int(round(min(W, H) / 240)))
    for pose, colour in ((rival, COLOURS["rival"]), (answer, COLOURS["answer"])):
        if pose is None or grid is None or not all(np.isfinite([pose.x, pose.y, pose.heading_deg])):
            continue
        try:
            cam = posed_camera(camera, getattr(pose, "attitude", None))
        except CameraError:
            cam = camera
        for u, v in np.rint(project_map(grid, cam, x=pose.x, y=pose.y, heading_deg=pose.heading_deg)).astype(int):
            cv2.circle(out, (int(u), int(v)), dot, colour, -1)
    hz = horizon_pixels(camera)
    if len(hz) > 1:
        cv2.polylines(out, [np.rint(hz).astype(np.int32)], False, COLOURS["horizon"], 1, cv2.LINE_8)
    legend = [("features", "feature pixels"), ("answer", "map at the answer"), ("rival", "map at the rival"),
              ("horizon", "horizon"), ("boundary", "field boundary")]
    scale = max(0.3, min(W, H) / 1000.0)
    y = int(14 * scale / 0.4)
    for key, text in legend + ([("text", note)] if note else []):
        cv2.putText(out, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, scale, COLOURS[key], 1, cv2.LINE_AA)
        y += int(14 * scale / 0.4)
    return out
