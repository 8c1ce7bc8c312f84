"""Line pixels of a soccer image: white on green, inside the field's green region."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mapmatch.errors import NoFeaturesError
from mapmatch.interfaces import FeaturePixels

__all__ = ["LineExtractor"]


@dataclass(frozen=True)
class LineExtractor:
    """White-on-green line pixels (paper §3.1).

    Steps: HSV thresholds give green (carpet) and white (low saturation, brighter than
    the carpet); the field mask is the convex hull of the green region, so white things
    above the field (goals' nets, walls, audience) are not lines; a small opening removes
    speckle.

    Parameters
    ----------
    green_hue : tuple of int
        OpenCV hue range (0–180) of the carpet.
    green_min_sat : int
        Least saturation of carpet pixels (0–255).
    white_max_sat : int
        Largest saturation of line pixels (0–255).
    white_delta : int
        At most how much brighter (V, 0–255) than the carpet's median a line pixel must be;
        the margin used is 35 % of the room between the carpet and 255, within [15, this].
    min_green_fraction : float
        Fewer green pixels than this fraction of the image means no field in view.
    open_px : int
        Side of the square opening applied to the white mask (0 = none).
    """

    green_hue: tuple[int, int] = (30, 95)
    green_min_sat: int = 50
    white_max_sat: int = 70
    white_delta: int = 45
    min_green_fraction: float = 0.01
    open_px: int = 2

    def extract(self, image: np.ndarray) -> FeaturePixels:
        """Line pixels of a BGR image, shape (height, width, 3), uint8.

        Raises
        ------
        NoFeaturesError
            When no green field or no line pixel is in view.
        """
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        # cv2.inRange and friends: one C pass each, far cheaper than numpy boolean algebra
        green = cv2.inRange(hsv, (self.green_hue[0], self.green_min_sat, 25), (self.green_hue[1], 255, 255))
        small = green[::4, ::4]
        if cv2.countNonZero(small) < self.min_green_fraction * small.size:
            raise NoFeaturesError("no green field in view: cannot find line pixels")
        field = self._field_mask(green)
        carpet_v = float(np.median(hsv[::4, ::4, 2][small > 0]))  # a 1/16 sample is plenty
        # lines must be brighter than the carpet by a margin that shrinks as the carpet gets
        # brighter (a bright carpet leaves little room below 255 for light-grey paint)
        delta = float(np.clip(0.35 * (255.0 - carpet_v), 15.0, self.white_delta))
        white = cv2.inRange(hsv, (0, 0, int(min(carpet_v + delta, 250))), (180, self.white_max_sat, 255))
        white = cv2.bitwise_and(white, field)
        if self.open_px > 1:
            white = cv2.morphologyEx(white, cv2.MORPH_OPEN, np.ones((self.open_px, self.open_px), np.uint8))
        pts = cv2.findNonZero(white)
        if pts is None:
            raise NoFeaturesError("no line pixels found in the image")
        return FeaturePixels(pts.reshape(-1, 2).astype(float), white > 0)

    @staticmethod
    def _field_mask(green: np.ndarray) -> np.ndarray:
        """Convex hull of the green region (found on a 4× smaller mask for speed), as a 0/255 mask."""
        small = cv2.resize(green, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
        small = cv2.morphologyEx(small, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        pts = cv2.findNonZero(small)
        mask = np.zeros(green.shape, np.uint8)
        if pts is None:
            return mask
        hull = cv2.convexHull(pts.reshape(-1, 2) * 4 + 2)
        cv2.fillConvexPoly(mask, hull.astype(np.int32), 255)
        return cv2.bitwise_or(mask, green)
