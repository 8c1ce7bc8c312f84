"""Rectifying a camera image onto the ground at the map's working resolution (IPM).

The top-view raster lies in the camera's ground frame (heading 0): columns grow with +x
(forward), rows with +y (left), one cell = ``cell_m`` metres — the orientation of
:class:`mapmatch.grid.MapGrid`. Without distortion the image is warped by
``cv2.warpPerspective`` with the conventions' ground homography; with distortion every
cell is projected through the full model and sampled by ``cv2.remap``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mapmatch.geometry import Camera
from mapmatch.errors import CameraError, NoFeaturesError

from .footprint import footprint

__all__ = ["TopViewRaster", "GroundWarp"]


@dataclass(frozen=True)
class TopViewRaster:
    """The image on the ground.

    Attributes
    ----------
    data : ndarray of float32, shape (rows, cols, 3)
        BGR values; NaN where the camera does not see.
    valid : ndarray of bool, shape (rows, cols)
    origin : tuple of float
        Ground ``(x, y)`` (metres, camera ground frame) of the outer corner of cell (0, 0).
    cell_m : float
    """

    data: np.ndarray
    valid: np.ndarray
    origin: tuple[float, float]
    cell_m: float

    def cell_to_ground(self, cr: np.ndarray) -> np.ndarray:
        """Ground offsets (metres) of continuous ``(col, row)`` indices, shape (n, 2)."""
        return (np.asarray(cr, float) + 0.5) * self.cell_m + np.asarray(self.origin)


@dataclass(frozen=True)
class GroundWarp:
    """Warps camera images of one camera onto the ground at one cell size.

    Parameters
    ----------
    camera : Camera
    cell_m : float
        Top-view cell, metres.
    max_range_m : float or None
        Ground seen farther than this from the camera's ground point is left out.
    """

    camera: Camera
    cell_m: float
    max_range_m: float | None = None

    def __post_init__(self) -> None:
        cam = self.camera
        if cam.horizon_row_fraction() == 0 and not self._centre_sees_ground():
            raise CameraError("the camera looks above the horizon: no pixel sees the ground")
        fp = footprint(cam, max_range_m=self.max_range_m)
        if len(fp) < 3:
            fp = self._dense_footprint()
        lo = np.floor(fp.min(axis=0) / self.cell_m) * self.cell_m
        hi = np.ceil(fp.max(axis=0) / self.cell_m) * self.cell_m
        if self.max_range_m is not None:
            lo = np.maximum(lo, -self.max_range_m)
            hi = np.minimum(hi, self.max_range_m)
        cols, rows = (np.maximum(1, np.rint((hi - lo) / self.cell_m))).astype(int)
        object.__setattr__(self, "_origin", (float(lo[0]), float(lo[1])))
        object.__setattr__(self, "_shape", (int(rows), int(cols)))
        # an image pyramid level whose pixels are about one cell on the ground: warping
        # straight from full resolution would alias the fine texture of a low camera
        gsd = cam.height_m / (cam.fx * max(math.sin(math.radians(cam.tilt_deg)), 0.2))
        object.__setattr__(self, "_level", max(0, int(math.floor(math.log2(max(self.cell_m / gsd, 1.0) / 1.5)))))
        object.__setattr__(self, "_maps", self._sampling_maps())

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the top view."""
        return self._shape  # type: ignore[attr-defined]

    @property
    def origin(self) -> tuple[float, float]:
        """Ground ``(x, y)`` of the outer corner of cell (0, 0), metres."""
        return self._origin  # type: ignore[attr-defined]

    def warp(self, image: np.ndarray) -> TopViewRaster:
        """The image on the ground.

        Parameters
        ----------
        image : ndarray of uint8, shape (height, width, 3)
            BGR image of this camera (pure black pixels count as no data).

        Raises
        ------
        NoFeaturesError
            When no valid ground cell remains.
        """
        img = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
        # (a max over the last axis of size 3 is slow in numpy; OpenCV's per-band max is not)
        nodata = (cv2.max(cv2.max(img[..., 0], img[..., 1]), img[..., 2]) == 0).astype(np.uint8)
        src = img.astype(np.float32)
        for _ in range(self._level):  # type: ignore[attr-defined]
            src = cv2.pyrDown(src)
            nodata = cv2.resize(nodata, (src.shape[1], src.shape[0]), interpolation=cv2.INTER_NEAREST)
        ok = np.ones(src.shape[:2], np.float32)
        ok[nodata > 0] = 0.0
        mx, my = self._maps  # type: ignore[attr-defined]
        rows, cols = self.shape
        if mx is None:
            H = my
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            data = cv2.warpPerspective(src, H, (cols, rows), flags=flags, borderMode=cv2.BORDER_CONSTANT)
            cover = cv2.warpPerspective(ok, H, (cols, rows), flags=flags, borderMode=cv2.BORDER_CONSTANT)
        else:
            data = cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
            cover = cv2.remap(ok, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        valid = (cover > 0.99) & self._in_range  # type: ignore[attr-defined]
        if not valid.any():
            raise NoFeaturesError("no part of the image lies on the ground within range")
        data[~valid] = np.nan
        return TopViewRaster(data, valid, self.origin, self.cell_m)

    # ------------------------------------------------------------ internals
    def _centre_sees_ground(self) -> bool:
        c = np.array([[self.camera.cx, self.camera.cy]])
        return bool(self.camera.pixel_rays(c)[0, 2] < 0)

    def _dense_footprint(self) -> np.ndarray:
        cam = self.camera
        vv, uu = np.mgrid[0:cam.height:8, 0:cam.width:8]
        uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
        g, ok = cam.pixels_to_ground(uv, max_range_m=self.max_range_m)
        if ok.sum() < 3:
            raise CameraError("the camera sees too little ground within range (looks near or above the horizon)")
        return g[ok]

    def _ground_of_cells(self) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = self.shape
        gy, gx = np.mgrid[0:rows, 0:cols]
        ground = (np.stack([gx, gy], axis=-1) + 0.5) * self.cell_m + np.asarray(self.origin)
        return ground[..., 0], ground[..., 1]

    def _sampling_maps(self):
        cam = self.camera
        s = 2.0 ** self._level  # type: ignore[attr-defined]
        gx, gy = self._ground_of_cells()
        rng = np.hypot(gx, gy)
        in_range = np.ones(gx.shape, bool) if self.max_range_m is None else rng <= self.max_range_m
        object.__setattr__(self, "_in_range", in_range)
        if not cam.has_distortion:
            # (col, row) → ground → full-resolution pixel → pyramid pixel
            A = np.array([[self.cell_m, 0, self.origin[0] + self.cell_m / 2],
                          [0, self.cell_m, self.origin[1] + self.cell_m / 2], [0, 0, 1.0]])
            P = np.array([[1 / s, 0, 0.5 / s - 0.5], [0, 1 / s, 0.5 / s - 0.5], [0, 0, 1.0]])
            H = P @ cam.ground_homography() @ A
            # ground behind the camera would wrap through the homography: mask by the ray test
            uv, front = cam.project(np.column_stack([gx.ravel(), gy.ravel()]))
            object.__setattr__(self, "_in_range", in_range & front.reshape(gx.shape))
            return None, H
        uv, front = cam.project(np.column_stack([gx.ravel(), gy.ravel()]))
        uv = np.where(front[:, None], uv, -10.0)
        u = ((uv[:, 0] + 0.5) / s - 0.5).reshape(gx.shape).astype(np.float32)
        v = ((uv[:, 1] + 0.5) / s - 0.5).reshape(gx.shape).astype(np.float32)
        object.__setattr__(self, "_in_range", in_range & front.reshape(gx.shape))
        return u, v
