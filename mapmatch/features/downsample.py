"""A feature extractor that works on a shrunk image: a cheaper look for tracked frames.

A tracker knows where the camera is to a few centimetres before it looks; the polish then
needs the near lines, which stay several pixels wide at half resolution, not the far ones
that only a full-resolution search resolves. :class:`Downsampled` shrinks the image
(``cv2.resize`` with area averaging), runs an extractor made for the shrunk camera
(:meth:`~mapmatch.camera.Camera.scaled`) and reports its pixels in full-resolution
coordinates, so everything downstream (the perspective map, the polish) keeps the full
camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..contracts import FeatureExtractor, FeaturePixels
from ..errors import ImageError, MapmatchError

__all__ = ["Downsampled"]


@dataclass(frozen=True)
class Downsampled:
    """Run ``inner`` on the image shrunk ``factor`` times; pixels back in full-image coordinates.

    Parameters
    ----------
    inner : FeatureExtractor
        An extractor for the shrunk camera (``camera.scaled(factor)``).
    factor : int
        Shrink factor per axis (2: a quarter of the pixels).

    Examples
    --------
    >>> from mapmatch.geometry import Camera
    >>> cam = Camera(640, 480, 320.0, 320.0, 319.5, 239.5, 0.6, 30.0)
    >>> small = cam.scaled(2)
    >>> (small.width, small.fx, small.cx)
    (320, 160.0, 159.5)
    """

    inner: FeatureExtractor
    factor: int = 2

    def __post_init__(self) -> None:
        if not (isinstance(self.factor, (int, np.integer)) and self.factor >= 1):
            raise MapmatchError(f"factor must be a positive integer, got {self.factor!r}")

    def extract(self, image: np.ndarray) -> FeaturePixels:
        """Feature pixels of a BGR (or grey) uint8 image, shape (height, width[, 3]).

        Returns
        -------
        FeaturePixels
            ``uv`` in full-image pixels, shape (n, 2); ``mask`` and ``visible`` at the
            shrunk size, ``scale = factor`` (each of their pixels covers a
            ``factor × factor`` block of the image).

        Raises
        ------
        ImageError
            When the image size is not a multiple of ``factor``.
        NoFeaturesError
            As the inner extractor raises it.
        """
        h, w = image.shape[:2]
        k = int(self.factor)
        if h % k or w % k:
            raise ImageError(f"image of {w} × {h} pixels cannot be shrunk {k} times: not a multiple of {k}")
        small = cv2.resize(image, (w // k, h // k), interpolation=cv2.INTER_AREA) if k > 1 else image
        found = self.inner.extract(small)
        uv = k * (np.asarray(found.uv, float) + 0.5) - 0.5  # a shrunk pixel's centre, in full pixels
        # the masks stay small (growing them back costs more than the extraction saves)
        return FeaturePixels(uv, found.mask, found.visible, scale=k * int(found.scale))

