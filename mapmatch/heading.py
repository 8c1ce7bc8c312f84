"""Heading from the longest straight line of the top view, disambiguated by a compass prior."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import MapmatchError
from .grid import point_raster
from .interfaces import TopView

__all__ = ["HeadingEstimate", "HoughHeading", "wrap_deg", "angle_diff_deg", "finite_heading"]


def wrap_deg(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles to (−180, 180] degrees."""
    r = -((-np.asarray(a, dtype=float) + 180.0) % 360.0 - 180.0)
    return float(r) if np.ndim(r) == 0 else r


def finite_heading(h: object) -> float:
    """A heading prior as a finite float, degrees.

    Raises
    ------
    MapmatchError
        When ``h`` is not a number or not finite.
    """
    try:
        v = float(h)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise MapmatchError(f"heading prior must be a number of degrees, got {h!r}") from None
    if not math.isfinite(v):
        raise MapmatchError(f"heading prior must be finite, got {h!r}")
    return v


def angle_diff_deg(a: float | np.ndarray, b: float | np.ndarray) -> float | np.ndarray:
    """Signed smallest difference ``a − b`` in (−180, 180] degrees."""
    return wrap_deg(np.asarray(a, float) - np.asarray(b, float))


@dataclass(frozen=True)
class HeadingEstimate:
    """A heading and where it came from.

    Attributes
    ----------
    heading_deg : float
        Heading, counter-clockwise from +x, in (−180, 180].
    source : str
        ``"hough"`` (from a line) or ``"prior"`` (no line qualified).
    line_angle_deg : float or None
        Direction of the longest line in the camera's ground frame, in [0, 180).
    line_length_px : float
        Its length in top-view cells (0 when none).
    """

    heading_deg: float
    source: str
    line_angle_deg: float | None = None
    line_length_px: float = 0.0


@dataclass(frozen=True)
class HoughHeading:
    """The paper's §3.3: Hough lines on the top view, candidate ``−angle + k·symmetry``.

    Field lines run along the field's axes, so the heading is the negated angle of a
    seen line plus a multiple of 90°; the candidate nearest the compass prior wins.

    Parameters
    ----------
    cell_m : float
        Top-view raster cell, metres (the paper: 5 cm).
    radius_m : float
        Half-size of the top-view raster, metres.
    min_length_px : int
        Shortest line that counts, in cells (the paper: 30).
    symmetry_deg : float
        Angle between the map's line directions (90 for a soccer field).
    threshold : int
        Hough accumulator threshold.
    max_gap_px : int
        Largest gap bridged inside a line, in cells.
    fit : bool
        Refine the angle by a least-squares fit (``cv2.fitLine``) of the top-view points
        near the longest line (off in the paper preset).
    """

    cell_m: float = 0.05
    radius_m: float = 4.5
    min_length_px: int = 30
    symmetry_deg: float = 90.0
    threshold: int = 20
    max_gap_px: int = 3
    fit: bool = False

    def estimate(self, top: TopView, prior_deg: float) -> HeadingEstimate:
        """Estimate the heading from top-view points and a compass prior (degrees)."""
        line = self.longest_line(top.points)
        if line is None:
            return HeadingEstimate(wrap_deg(prior_deg), "prior")
        angle, length = line
        k = round((prior_deg + angle) / self.symmetry_deg)
        heading = wrap_deg(k * self.symmetry_deg - angle)
        return HeadingEstimate(heading, "hough", angle, length)

    def longest_line(self, points: np.ndarray) -> tuple[float, float] | None:
        """Angle (degrees in [0, 180), camera ground frame) and length (cells) of the longest line."""
        img, inside = point_raster(points, cell_m=self.cell_m, radius_cells=int(round(self.radius_m / self.cell_m)))
        if inside < 2:
            return None
        segs = cv2.HoughLinesP(img, 1, math.pi / 180, self.threshold,
                               minLineLength=self.min_length_px, maxLineGap=self.max_gap_px)
        s = np.zeros((0, 4)) if segs is None else np.asarray(segs, dtype=float).reshape(-1, 4)
        if len(s) == 0:  # OpenCV 4 returns None, 5 an empty array; rows are (n, 1, 4) or (n, 4)
            return None
        lengths = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
        i = int(np.argmax(lengths))
        if lengths[i] < self.min_length_px:
            return None
        x0, y0, x1, y1 = s[i]
        angle = math.degrees(math.atan2(y1 - y0, x1 - x0)) % 180.0
        if self.fit:
            angle = self._fit(points, s[i], angle)
        return angle, float(lengths[i])

    def _fit(self, points: np.ndarray, seg: np.ndarray, angle: float) -> float:
        """Least-squares direction of the points within 1.5 cells of the segment."""
        R = self.radius_m / self.cell_m
        p = np.asarray(points, float) / self.cell_m + R
        a = np.array(seg[:2])
        d = np.array(seg[2:]) - a
        L = np.hypot(*d)
        d /= L
        rel = p - a
        along = rel @ d
        across = np.abs(rel @ np.array([-d[1], d[0]]))
        near = (across <= 1.5) & (along >= -2) & (along <= L + 2)
        if near.sum() < 5:
            return angle
        q = p[near]
        if len(q) > 1500:  # the robust fit iterates over every point: an even subset fits as well
            q = q[np.linspace(0, len(q) - 1, 1500).astype(np.int64)]
        vx, vy, _, _ = cv2.fitLine(q.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        fitted = math.degrees(math.atan2(vy, vx)) % 180.0
        # keep the fit only when it agrees with Hough (it may lock onto a crossing line)
        return fitted if abs(angle_diff_deg(2 * fitted, 2 * angle)) / 2 < 3.0 else angle
