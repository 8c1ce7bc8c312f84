"""Frames from a camera whose attitude and height wobble, without re-tracing rays per frame.

The renderer caches its ray grid per camera (≈ 0.3 s to build), so a camera with a new
tilt, roll and height every frame would cost far more than the frame. A rotation of a
camera about its own centre moves every image point by one homography, and a change of
height moves every *ground* point by another; so :class:`JitteredCamera` renders each
frame once with a slightly larger camera of the nominal attitude (cached), then warps it:

* pixels whose rays go down (the field, its lines, the robots' feet) with the ground-plane
  homography — exact for the paint, which is all the locator uses;
* pixels at or above the horizon (walls, audience) with the pure-rotation homography,
  exact for anything far; the two agree within a fraction of a pixel at the seam.

Sensor noise is added after the warp (interpolating noise would smooth it).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from statistics import NormalDist
from typing import Any, Iterable, Sequence

import cv2
import numpy as np

from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera

from ..field import FieldModel
from .scene import Scene, render_frame

__all__ = ["JitteredCamera", "DistortedJitteredCamera", "jittered"]

# Rays pointing down by less than this (z of a unit-depth camera ray, ≈ 1.5°) take the
# rotation warp: their ground points lie tens of metres away, where both warps agree.
_DOWN = -0.03


@lru_cache(maxsize=1)
def _normal_table() -> np.ndarray:
    """Standard-normal quantiles of 256 equal-probability bins (noise by table lookup)."""
    z = np.array([NormalDist().inv_cdf((k + 0.5) / 256) for k in range(256)])
    return (z / z.std()).astype(np.float32)


@dataclass(frozen=True)
class JitteredCamera:
    """Render a field camera with a per-frame tilt, roll and height the locator is not told.

    Parameters
    ----------
    field : FieldModel
        The field.
    camera : Camera
        The nominal camera (what the locator is given); must have no lens distortion.
    margin_px : int
        Extra border rendered around the image so the warp never reaches outside it
        (24 px covers ±3° of tilt and roll at fx = 320).
    """

    field: FieldModel
    camera: Camera
    margin_px: int = 24
    _wide: Camera = field(init=False, repr=False, compare=False)
    _uv: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.camera.has_distortion:
            raise MapmatchError("JitteredCamera needs a pinhole camera (the warps are homographies)")
        m, c = int(self.margin_px), self.camera
        wide = c.with_(width=c.width + 2 * m, height=c.height + 2 * m, cx=c.cx + m, cy=c.cy + m)
        u, v = np.meshgrid(np.arange(c.width, dtype=np.float32), np.arange(c.height, dtype=np.float32))
        object.__setattr__(self, "_wide", wide)
        object.__setattr__(self, "_uv", (u, v))

    def actual(self, *, tilt_deg: float, roll_deg: float, height_m: float) -> Camera:
        """The camera as it really is in a frame (nominal intrinsics, jittered pose)."""
        return self.camera.with_(tilt_deg=float(tilt_deg), roll_deg=float(roll_deg), height_m=float(height_m))

    def render(self, *, x: float, y: float, heading_deg: float, tilt_deg: float, roll_deg: float,
               height_m: float, scene: Scene, rng: Any = None,
               obstacles: Iterable[Sequence[float]] | None = None) -> np.ndarray:
        """One frame seen by the jittered camera.

        Parameters
        ----------
        x, y, heading_deg : float, keyword-only
            Pose (field frame, metres, degrees counter-clockwise from +x).
        tilt_deg, roll_deg, height_m : float, keyword-only
            The camera's actual attitude and height this frame.
        scene : Scene, keyword-only
            Difficulty knobs; its ``noise_sigma`` is applied after the warp.
        rng : seed or Generator, keyword-only
            Randomness of the frame (objects, photometry, noise).
        obstacles : iterable of (x, y[, yaw_deg]), optional, keyword-only
            Other robots (see :func:`~mapmatch_soccer_field.sim.scene.render_frame`).

        Returns
        -------
        ndarray of uint8, shape (camera.height, camera.width, 3)
            BGR image.
        """
        render_rng, noise_rng = np.random.default_rng(rng).spawn(2)
        src = render_frame(self.field, self._wide, x=x, y=y, heading_deg=heading_deg,
                           scene=replace(scene, noise_sigma=0.0), rng=render_rng, obstacles=obstacles)
        img = self._warp(src, self.actual(tilt_deg=tilt_deg, roll_deg=roll_deg, height_m=height_m))
        return self._noise(img, scene.noise_sigma, noise_rng)

    def _warp(self, src: np.ndarray, cam: Camera) -> np.ndarray:
        size = (cam.width, cam.height)
        # target pixel -> source pixel maps (hence WARP_INVERSE_MAP)
        ground = self._wide.ground_homography() @ np.linalg.inv(cam.ground_homography())
        rays = cam.rotation(0.0) @ np.linalg.inv(cam.K)
        rotation = self._wide.K @ self._wide.rotation(0.0).T @ rays
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        out = cv2.warpPerspective(src, ground / ground[2, 2], size, flags=flags, borderMode=cv2.BORDER_REPLICATE)
        u, v = self._uv
        a, b, c = rays[2]
        sky = (a * u + b * v + c) > _DOWN
        if sky.any():
            far = cv2.warpPerspective(src, rotation / rotation[2, 2], size, flags=flags,
                                      borderMode=cv2.BORDER_REPLICATE)
            out[sky] = far[sky]
        return out

    @staticmethod
    def _noise(img: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
        if sigma <= 0:
            return img
        idx = np.frombuffer(rng.bytes(img.size), np.uint8).reshape(img.shape)
        noise = cv2.LUT(idx, _normal_table() * np.float32(sigma))
        return cv2.add(img.astype(np.float32), noise, dtype=cv2.CV_8U)


@dataclass(frozen=True)
class DistortedJitteredCamera:
    """:class:`JitteredCamera` for a camera with lens distortion: each frame is rendered and
    jittered by a pinhole camera wide enough to hold the whole distorted view, then mapped
    through the lens (one cached remap: each distorted pixel's undistorted ray, projected
    into the pinhole image). Noise is added after the lens map.

    Parameters
    ----------
    field : FieldModel
        The field.
    camera : Camera
        The nominal camera, with distortion.
    margin_px : int
        As :class:`JitteredCamera`'s, around the pinhole image.
    """

    field: FieldModel
    camera: Camera
    margin_px: int = 24
    _inner: JitteredCamera = field(init=False, repr=False, compare=False)
    _maps: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = self.camera
        u, v = np.meshgrid(np.arange(c.width, dtype=np.float64), np.arange(c.height, dtype=np.float64))
        n = c.undistort_pixels(np.column_stack([u.ravel(), v.ravel()])).reshape(c.height, c.width, 2)
        f = float(c.fx)
        lo, hi = n.reshape(-1, 2).min(axis=0), n.reshape(-1, 2).max(axis=0)
        w = int(np.ceil(f * (hi[0] - lo[0]))) + 3
        h = int(np.ceil(f * c.fy / c.fx * (hi[1] - lo[1]))) + 3
        pin = c.with_(dist=None, width=w, height=h, fy=c.fy, cx=1.0 - f * lo[0], cy=1.0 - c.fy * lo[1])
        maps = ((n[..., 0] * pin.fx + pin.cx).astype(np.float32), (n[..., 1] * pin.fy + pin.cy).astype(np.float32))
        object.__setattr__(self, "_inner", JitteredCamera(self.field, pin, self.margin_px))
        object.__setattr__(self, "_maps", maps)

    def actual(self, *, tilt_deg: float, roll_deg: float, height_m: float) -> Camera:
        """The camera as it really is in a frame (nominal intrinsics and lens, jittered pose)."""
        return self.camera.with_(tilt_deg=float(tilt_deg), roll_deg=float(roll_deg), height_m=float(height_m))

    def render(self, *, x: float, y: float, heading_deg: float, tilt_deg: float, roll_deg: float,
               height_m: float, scene: Scene, rng: Any = None,
               obstacles: Iterable[Sequence[float]] | None = None) -> np.ndarray:
        """One frame seen by the jittered camera through its lens (as :meth:`JitteredCamera.render`)."""
        render_rng, noise_rng = np.random.default_rng(rng).spawn(2)
        pin = self._inner.render(x=x, y=y, heading_deg=heading_deg, tilt_deg=tilt_deg, roll_deg=roll_deg,
                                 height_m=height_m, scene=replace(scene, noise_sigma=0.0), rng=render_rng,
                                 obstacles=obstacles)
        img = cv2.remap(pin, *self._maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return JitteredCamera._noise(img, scene.noise_sigma, noise_rng)


def jittered(field: FieldModel, camera: Camera, *, margin_px: int = 24) -> JitteredCamera | DistortedJitteredCamera:
    """The jittered renderer for ``camera``: :class:`JitteredCamera`, or for a camera with lens
    distortion :class:`DistortedJitteredCamera`."""
    if camera.has_distortion:
        return DistortedJitteredCamera(field, camera, margin_px)
    return JitteredCamera(field, camera, margin_px)
