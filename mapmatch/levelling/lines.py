"""Camera tilt and roll from the top view's lines: a level camera sees right angles.

A humanoid's head camera sways: its real tilt and roll are a degree or two off what its
``camera.json`` says, and the inverse perspective map of a tilted camera bends the
ground's geometry. Two lines 3 m ahead that run along the view move apart or together
(a 2° tilt error turns each by about 2.5°), so the global search, which trusts the
nominal camera, matches a stretched top view and lands 0.5 m off or at another place.

Most man-made ground markings (a soccer field's lines, a car park, a floor plan) run in
two perpendicular directions. :class:`LineLevelling` re-projects the endpoints of the
top view's straight segments under candidate tilt and roll corrections and keeps the
correction under which the segments are closest to parallel or perpendicular to each
other — no map needed, a few hundred re-projections. The matcher then rectifies the
frame with the corrected camera (:class:`~mapmatch.matcher.Matcher`'s ``levelling``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from ..contracts import TopView
from ..geometry import Camera
from ..grid import point_raster
from ..params import param, validate
from ..polish.attitude import camera_rays
from . import _kernels as kernels

__all__ = ["LineLevelling"]


@dataclass(frozen=True)
class LineLevelling:
    """Tilt and roll corrections that square up the top view's straight lines.

    Segments are found by a probabilistic Hough transform on the top view rasterised at
    ``cell_m``; each is refined by a trimmed least-squares fit of its pixels in the image
    (where a straight ground line stays straight under any attitude), so its endpoints
    carry sub-pixel precision. A correction ``(Δtilt, Δroll)`` re-projects the endpoints; its
    cost is the length-weighted robust mean of ``sin² 2(θᵢ − θ₀)`` over the segments'
    ground directions ``θᵢ`` (``θ₀``: their dominant direction modulo 90°), plus
    ``prior_weight · (Δtilt² + Δroll²)``. A coarse lattice, then a fine one around its
    best, is searched.

    Parameters
    ----------
    span_deg : float
        Largest correction searched, degrees (±, both angles).
    step_deg, fine_step_deg : float
        Spacing of the coarse lattice, and of the fine one around its best (spanning
        ±0.75 coarse steps).
    prior_weight : float
        Cost per squared degree of correction: with few or short lines the nominal
        attitude wins.
    min_segments : int
        Fewer refined segments than this: no correction (one line tells nothing).
    cell_m : float
        Raster cell of the Hough transform, metres.
    radius_m : float
        Half-size of that raster, metres.
    min_length_m : float
        Shortest segment used, metres.
    inlier_m : float
        Points within this distance of a Hough segment are its pixels.
    robust : float
        Scale of the robust loss on ``sin 2(θ − θ₀)`` (a centre circle's chords and a
        diagonal line are outliers, not evidence).
    max_fit_points : int
        Pixels per segment's line fit (evenly subsampled): least squares, trimmed once.
    max_search_points : int
        Top-view points searched for the segments' pixels (evenly subsampled).
    min_correction_deg : float
        A correction whose larger angle is below this is not applied (a dead band: on a
        level camera the estimate's own noise should not move the top view).
    same_line_px : float
        Refined segments parallel within 2° whose midpoints lie within this many pixels
        of each other's line are one painted line (its two edges), counted once.
    hough_theta_deg : float
        Angle step of the Hough transform that finds the segments, degrees (each segment
        is then fitted to its pixels in the image; declared: :func:`mapmatch.params.describe`).
    """

    span_deg: float = 3.0
    step_deg: float = 1.0
    fine_step_deg: float = 0.25
    prior_weight: float = 0.005
    min_segments: int = 2
    cell_m: float = 0.05
    radius_m: float = 4.5
    min_length_m: float = 0.8
    inlier_m: float = 0.1
    robust: float = 0.15
    max_fit_points: int = 300
    max_search_points: int = 2000
    min_correction_deg: float = 0.75
    same_line_px: float = 4.0
    hough_theta_deg: float = param(0.5, float, "deg", low=0.05, high=10.0,
                                   doc="angle step of the Hough transform that finds the segments (each is then "
                                       "fitted to its pixels: a coarser step costs less, the fit stays)")

    def __post_init__(self) -> None:
        validate(self)

    def estimate(self, top: TopView, camera: Camera) -> tuple[float, float]:
        """``(Δtilt, Δroll)`` in degrees to add to ``camera``'s attitude; ``(0, 0)`` when
        the view has too few lines (or ``top`` carries no pixels).

        Parameters
        ----------
        top : TopView
            The frame's top view under ``camera`` (its ``uv`` are used).
        camera : Camera
            The nominal camera that made ``top``.

        Returns
        -------
        (float, float)
            Δtilt and Δroll, degrees, each within ±``span_deg``.
        """
        if top.uv is None or len(top.points) < 2:
            return 0.0, 0.0
        ends = self.pixel_segments(top)
        if len(ends) < self.min_segments:
            return 0.0, 0.0
        rays = camera_rays(camera, ends.reshape(-1, 2))  # the endpoints', (3, 2k)
        best = np.zeros(2)
        for offsets in self._lattices:
            cand = _lattice(best, offsets, self.span_deg)
            best = cand[int(np.argmin(self.costs(cand, rays, camera)))]
        if np.abs(best).max() < self.min_correction_deg:  # within the estimate's own noise
            return 0.0, 0.0
        return float(best[0]), float(best[1])

    @cached_property
    def _lattices(self) -> tuple[np.ndarray, np.ndarray]:
        """The coarse lattice's offsets, and the fine one's around the coarse best, (n, 2) each
        (the same every frame: built once)."""
        return (_lattice_offsets(self.span_deg, self.step_deg),
                _lattice_offsets(0.75 * self.step_deg, self.fine_step_deg))

    def pixel_segments(self, top: TopView) -> np.ndarray:
        """Straight segments of the top view, refined in the image: pixel endpoints
        ``(u0, v0, u1, v1)``, shape (k, 4)."""
        segs = self._hough(top.points)
        pts, uv = np.asarray(top.points, float), np.asarray(top.uv, float)
        step = -(-len(pts) // self.max_search_points)  # an even subset finds each segment's pixels
        pts, uv = pts[::step], uv[::step]
        pts, uv = np.ascontiguousarray(pts), np.ascontiguousarray(uv)
        out = [kernels.segment_fit(pts, uv, seg, self.inlier_m, self.cell_m, self.max_fit_points) for seg in segs]
        out = [o for o in out if np.isfinite(o[0])]  # NaN: fewer than 10 pixels near the segment
        return _distinct(np.array(out, float).reshape(-1, 4), self.same_line_px)

    def costs(self, corrections: np.ndarray, rays: np.ndarray, camera: Camera) -> np.ndarray:
        """Squareness cost of each correction ``(Δtilt, Δroll)`` (n, 2), shape (n,).

        ``rays`` are the endpoints' camera-frame rays, shape (3, 2k)
        (:func:`~mapmatch.attitude.camera_rays`).
        """
        c = np.ascontiguousarray(np.atleast_2d(np.asarray(corrections, float)))
        return kernels.squareness_costs(c, np.ascontiguousarray(rays, float), *camera.attitude_deg,
                                        camera.height_m, self.robust, self.prior_weight)

    def _hough(self, points: np.ndarray) -> np.ndarray:
        """Hough segments of the rasterised top view, metres ``(x0, y0, x1, y1)``, (s, 4)."""
        R = int(round(self.radius_m / self.cell_m))
        img, _ = point_raster(points, cell_m=self.cell_m, radius_cells=R)
        min_len = max(2, int(round(self.min_length_m / self.cell_m)))
        segs = cv2.HoughLinesP(img, 1, math.radians(self.hough_theta_deg), 20, minLineLength=min_len, maxLineGap=4)
        if segs is None:
            return np.zeros((0, 4))
        return (np.asarray(segs, float).reshape(-1, 4) - R) * self.cell_m


def _distinct(segs: np.ndarray, tol_px: float) -> np.ndarray:
    """Segments (k, 4) without repeats of one painted line, longest first: Hough often
    finds both edges of a thick line, and their refined fits coincide (they share the
    pixels). A segment repeats a kept one when it is parallel to it within 2° and its
    midpoint lies within ``tol_px`` of it."""
    d = segs[:, 2:] - segs[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    kept: list[int] = []
    for i in np.argsort(-length, kind="stable"):
        mid = (segs[i, :2] + segs[i, 2:]) / 2
        same = False
        for j in kept:
            cross = abs(d[i, 0] * d[j, 1] - d[i, 1] * d[j, 0]) / (length[i] * length[j])
            off = abs((mid[0] - segs[j, 0]) * d[j, 1] - (mid[1] - segs[j, 1]) * d[j, 0]) / length[j]
            if cross < math.sin(math.radians(2.0)) and off < tol_px:
                same = True
                break
        if not same and length[i] > 0:
            kept.append(int(i))
    return segs[sorted(kept)]


def _lattice_offsets(span: float, step: float) -> np.ndarray:
    """A square lattice's offsets from its centre, ±``span`` at ``step``, shape (n, 2), read-only."""
    g = np.arange(-span, span + 1e-9, step)
    a, b = np.meshgrid(g, g, indexing="ij")
    out = np.column_stack([a.ravel(), b.ravel()])
    out.setflags(write=False)
    return out


def _lattice(centre: np.ndarray, offsets: np.ndarray, limit: float) -> np.ndarray:
    """The lattice ``offsets`` around ``centre``, within ±``limit``, shape (n, 2)."""
    cand = centre + offsets
    return cand[(np.abs(cand) <= limit + 1e-9).all(axis=1)]
