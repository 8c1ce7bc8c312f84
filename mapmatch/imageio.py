"""Reading and checking images: every problem becomes an :class:`ImageError`."""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import cv2
import numpy as np

from .geometry import Camera
from .errors import ImageError

__all__ = ["read_image", "check_image"]


def read_image(path: str | PathLike[str]) -> np.ndarray:
    """Read an image file as BGR uint8 (grey files are expanded to three channels), shape (height, width, 3).

    Raises
    ------
    ImageError
        If the file is missing, empty, not an image, or cannot be decoded.
    """
    p = Path(path)
    if "\x00" in str(p):
        raise ImageError(f"image path holds a NUL character: {str(p)!r}")
    if not p.exists():
        raise ImageError(f"image file not found: {p}")
    if p.is_dir():
        raise ImageError(f"image path is a directory: {p}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ImageError(f"cannot read image {p}: {exc.strerror or exc}") from None
    if not data:
        raise ImageError(f"image file is empty: {p}")
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:  # e.g. a header announcing an absurd size
        img = None
    if img is None or img.size == 0:
        raise ImageError(f"cannot decode image {p}: corrupt or unsupported format")
    return _to_uint8_bgr(img, str(p))


def check_image(image: object, camera: Camera | None = None) -> np.ndarray:
    """Check an in-memory image and return it as BGR uint8 (never modifying the input).

    Parameters
    ----------
    image : ndarray, shape (height, width) or (height, width, 3 | 4)
        uint8, uint16 or float in [0, 1].
    camera : Camera, optional
        If given, the image size must equal the camera's.

    Raises
    ------
    ImageError
        On a wrong type, shape, dtype, non-finite values or a size that differs from the camera's.
    """
    if not isinstance(image, np.ndarray):
        raise ImageError(f"image must be a numpy array, got {type(image).__name__}")
    if image.size == 0:
        raise ImageError("image is empty")
    out = _to_uint8_bgr(image, "image")
    if camera is not None and out.shape[:2] != (camera.height, camera.width):
        h, w = out.shape[:2]
        raise ImageError(
            f"image is {w}×{h} but the camera is {camera.width}×{camera.height}"
        )
    return out


def _to_uint8_bgr(img: np.ndarray, what: str) -> np.ndarray:
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise ImageError(f"{what} must have shape (h, w), (h, w, 3) or (h, w, 4), got {img.shape}")
    if img.dtype == np.uint8:
        pass
    elif img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype.kind == "f":
        if not np.isfinite(img).all():
            raise ImageError(f"{what} holds NaN or infinite values")
        img = (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    elif img.dtype == bool or img.dtype.kind in "iu":
        raise ImageError(f"{what} has unsupported dtype {img.dtype} (use uint8, uint16 or float in [0, 1])")
    else:
        raise ImageError(f"{what} has unsupported dtype {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    elif img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    return img
