"""Reading and checking images: every problem becomes an :class:`ImageError`."""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import cv2
import numpy as np

from .geometry import Camera
from .errors import ImageError

__all__ = ["read_image", "check_image", "declared_size", "yuv422_to_bgr", "MAX_PIXELS", "YUV_SUFFIXES"]

# raw YUV 4:2:2 frames (YUYV byte order, as a NAO's camera driver delivers them)
YUV_SUFFIXES = (".yuv", ".yuyv", ".yuv422")

# the largest image decoded: a file of a megabyte can declare a gigapixel
MAX_PIXELS = 50_000_000


def declared_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` an image file's header declares (PNG, JPEG, BMP, GIF, WebP,
    TIFF), read without decoding; None when the format is not one of these or the header
    is cut short (the decoder then judges the file)."""
    try:
        if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
            return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
        if data[:2] == b"BM" and len(data) >= 26:
            return abs(int.from_bytes(data[18:22], "little", signed=True)), \
                abs(int.from_bytes(data[22:26], "little", signed=True))
        if data[:6] in (b"GIF87a", b"GIF89a") and len(data) >= 10:
            return int.from_bytes(data[6:8], "little"), int.from_bytes(data[8:10], "little")
        if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
            return _webp_size(data)
        if data[:2] == b"\xff\xd8":
            return _jpeg_size(data)
        if data[:4] in (b"II*\x00", b"MM\x00*"):
            return _tiff_size(data)
    except (IndexError, ValueError):
        return None
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        length = int.from_bytes(data[i + 2:i + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7], "big")
        i += 2 + length
    return None


def _webp_size(data: bytes) -> tuple[int, int] | None:
    kind = data[12:16]
    if kind == b"VP8X":
        return 1 + int.from_bytes(data[24:27], "little"), 1 + int.from_bytes(data[27:30], "little")
    if kind == b"VP8L":
        b = int.from_bytes(data[21:25], "little")
        return 1 + (b & 0x3FFF), 1 + ((b >> 14) & 0x3FFF)
    if kind == b"VP8 ":
        return int.from_bytes(data[26:28], "little") & 0x3FFF, int.from_bytes(data[28:30], "little") & 0x3FFF
    return None


def _tiff_size(data: bytes) -> tuple[int, int] | None:
    order = "little" if data[:2] == b"II" else "big"
    ifd = int.from_bytes(data[4:8], order)
    n = int.from_bytes(data[ifd:ifd + 2], order)
    size: dict[int, int] = {}
    for k in range(n):
        e = ifd + 2 + 12 * k
        tag, kind = int.from_bytes(data[e:e + 2], order), int.from_bytes(data[e + 2:e + 4], order)
        if tag in (256, 257):
            size[tag] = int.from_bytes(data[e + 8:e + 10] if kind == 3 else data[e + 8:e + 12], order)
    return (size[256], size[257]) if len(size) == 2 else None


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
    if p.suffix.lower() in YUV_SUFFIXES:
        return _raw_yuv422(data, str(p))
    size = declared_size(data)
    if size is not None and size[0] * size[1] > MAX_PIXELS:
        raise ImageError(f"image {p} declares {size[0]} × {size[1]} pixels: more than mapmatch reads "
                         f"({MAX_PIXELS // 10**6} megapixels)")
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:  # e.g. a header announcing an absurd size
        img = None
    if img is None or img.size == 0:
        raise ImageError(f"cannot decode image {p}: corrupt or unsupported format")
    return _to_uint8_bgr(img, str(p))


def yuv422_to_bgr(image: np.ndarray) -> np.ndarray:
    """A YUV 4:2:2 image in YUYV byte order (Y0 U Y1 V per pair of pixels, the NAO's native
    format), shape (height, width, 2) uint8, as BGR uint8, shape (height, width, 3).

    Raises
    ------
    ImageError
        When the array is not (height, width, 2) uint8 with an even width.
    """
    if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 2 and image.dtype == np.uint8):
        raise ImageError(f"a YUV 4:2:2 image must be a (height, width, 2) uint8 array, got "
                         f"{getattr(image, 'shape', None)} {getattr(image, 'dtype', type(image).__name__)}")
    if image.shape[1] % 2:
        raise ImageError(f"a YUV 4:2:2 image has an even width, got {image.shape[1]}")
    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_YUV2BGR_YUYV)


def _raw_yuv422(data: bytes, what: str) -> np.ndarray:
    """A raw YUYV file of a 4:3 image: its size follows from its length (2 bytes a pixel)."""
    pixels = len(data) // 2
    w = int(round((pixels * 4 / 3) ** 0.5))
    h = w * 3 // 4
    if len(data) % 2 or w * h != pixels or w % 2 or pixels > MAX_PIXELS:
        raise ImageError(f"{what}: a raw YUV 4:2:2 file holds 2 bytes per pixel of a 4:3 image "
                         f"(e.g. 640 × 480: 614400 bytes); {len(data)} bytes is none")
    return yuv422_to_bgr(np.frombuffer(data, np.uint8).reshape(h, w, 2))


def check_image(image: object, camera: Camera | None = None) -> np.ndarray:
    """Check an in-memory image and return it as BGR uint8 (never modifying the input).

    Parameters
    ----------
    image : ndarray, shape (height, width), (height, width, 3 | 4) or (height, width, 2)
        uint8, uint16 or float in [0, 1]; ``(height, width, 2)`` uint8 is YUV 4:2:2 in YUYV
        byte order (:func:`yuv422_to_bgr`).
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
    if img.ndim == 3 and img.shape[2] == 2 and img.dtype == np.uint8:
        return yuv422_to_bgr(img)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise ImageError(f"{what} must have shape (h, w), (h, w, 3), (h, w, 4) or (h, w, 2) (YUV 4:2:2), "
                         f"got {img.shape}")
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
