"""Heading from the longest straight line of the top view, disambiguated by a compass prior
(the paper's §3.3), for maps whose lines run along a few directions."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..contracts import HeadingEstimate, TopView
from ..geometry import angle_diff_deg, wrap_deg
from ..grid import point_raster
from ..params import param, validate

__all__ = ["HoughHeading"]


@dataclass(frozen=True, kw_only=True)
class HoughHeading:
    """The paper's §3.3: Hough lines on the top view, candidate ``−angle + k·symmetry``.

    For a map whose lines run along a few directions ``symmetry_deg`` apart (a soccer
    field's or a floor plan's: 90°), the heading is the negated angle of a seen line plus
    a multiple of ``symmetry_deg``; the candidate nearest the compass prior wins.

    Parameters
    ----------
    symmetry_deg : float
        Angle between the map's line directions, degrees (the map's own; no default).
    cell_m : float
        Top-view raster cell, metres (the paper: 5 cm).
    radius_m : float
        Half-size of the top-view raster, metres.
    min_length_px : int
        Shortest line that counts, in cells (the paper: 30).
    threshold : int
        Hough accumulator threshold.
    max_gap_px : int
        Largest gap bridged inside a line, in cells.
    fit : bool
        Refine the angle by a least-squares fit (``cv2.fitLine``) of the top-view points
        near the longest line (off in the paper preset).
    fit_points : int
        The fit reads at most this many of those points, evenly spread along the top
        view's order (declared: :func:`mapmatch.params.describe`).
    """

    symmetry_deg: float
    cell_m: float = 0.05
    radius_m: float = 4.5
    min_length_px: int = 30
    threshold: int = 20
    max_gap_px: int = 3
    fit: bool = False
    fit_points: int = param(1500, int, low=5, high=1_000_000,
                            doc="the angle's robust fit reads at most this many points near the longest line, "
                                "evenly spread (its iterations cost time in proportion)")

    def __post_init__(self) -> None:
        validate(self)

    def estimate(self, top: TopView, prior_deg: float) -> HeadingEstimate:
        """Estimate the heading from top-view points and a compass prior (degrees)."""
        line = self.longest_line(top.points)
        if line is None:
            return HeadingEstimate(wrap_deg(prior_deg), "prior")
        angle, length = line
        k = round((prior_deg + angle) / self.symmetry_deg)
        heading = wrap_deg(k * self.symmetry_deg - angle)
        return HeadingEstimate(heading, "hough", angle, length)

    def candidates(self, top: TopView) -> np.ndarray:
        """Every heading the longest line allows without a prior: ``k·symmetry − angle`` for
        each ``k`` around the circle, degrees in (−180, 180], shape (k,); empty without a line."""
        line = self.longest_line(top.points)
        if line is None:
            return np.zeros(0)
        n = max(1, int(round(360.0 / self.symmetry_deg)))
        return np.array([wrap_deg(k * self.symmetry_deg - line[0]) for k in range(n)], float)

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
        # a point within 1.5 cells across and 2 along of the segment lies in its box grown by
        # √(1.5² + 2²) = 2.5 cells (2.6: rounding): the exact test below runs on those only
        lo, hi = np.minimum(seg[:2], seg[2:]) - 2.6, np.maximum(seg[:2], seg[2:]) + 2.6
        p = np.compress((p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 1] >= lo[1]) & (p[:, 1] <= hi[1]), p, axis=0)
        rel = p - a
        along = rel @ d
        across = np.abs(rel @ np.array([-d[1], d[0]]))
        near = (across <= 1.5) & (along >= -2) & (along <= L + 2)
        if near.sum() < 5:
            return angle
        q = p[near]
        if len(q) > self.fit_points:  # the robust fit iterates over every point: an even subset fits as well
            q = q[np.linspace(0, len(q) - 1, self.fit_points).astype(np.int64)]
        vx, vy, _, _ = cv2.fitLine(q.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        fitted = math.degrees(math.atan2(vy, vx)) % 180.0
        # keep the fit only when it agrees with Hough (it may lock onto a crossing line)
        return fitted if abs(angle_diff_deg(2 * fitted, 2 * angle)) / 2 < 3.0 else angle
