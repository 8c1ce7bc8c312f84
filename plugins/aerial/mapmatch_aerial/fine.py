"""The fine stage on local features: SIFT matches of the top view against the map, a robust
ground transform, then the camera's full pose from the matched pixels (PnP).

The coarse scan (edge correlation, :mod:`.matcher`) says *where* to look; this stage says
exactly where the camera is, from what both images share — corners of roofs, cars, road
markings, rocks — which real photos keep under another sensor, shadows and relief:

1. **regions**: the whole search area grown by the camera's reach when it is small (a few
   footprints: the answer then does not depend on the coarse scan at all), else the footprint
   of each coarse peak grown by a margin;
2. **tentative matches**: SIFT descriptors of the top view against the map's keypoints in the
   region (Lowe's ratio test);
3. **consensus** (RANSAC with the caller's ``rng``): a similarity of the ground plane from two
   matches (rotation = heading, scale = altitude error, both bounded by the priors), then a
   homography fitted to its inliers and the inliers collected again (a wrong attitude makes the
   top view projectively distorted, which a homography absorbs);
4. **pose**: the camera's position and full rotation fitted to the image pixels of the inliers
   and their map points (elevations from the DEM when there is one) by robust Gauss–Newton,
   with weak priors on the camera's lean and height (a narrow lens cannot tell a lean from a
   shift); inliers are collected once more under that model and the pose refitted.

The answer keeps the caller's camera: ``x, y`` is the fitted camera centre's ground point,
``heading_deg`` the heading that turns the nominal camera closest to the fitted rotation;
the fitted lean and height are evidence (:class:`FineFit`), not a new camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable

import cv2
import numpy as np

from mapmatch.geometry import Camera, wrap_deg
from mapmatch.params import param, validate

from .keypoints import Keypoints, KeypointSettings, MapKeypoints, detect
from .footprint import outline
from .topview import GroundWarp, TopViewRaster

__all__ = ["FineSettings", "FineFit", "FeatureStage", "HeadingPrior", "ViewKeypoints", "yaw_alignment"]

# SIFT orientations of one ground feature on the map and on the view differ by the heading;
# this much more is the orientation's own noise (measured: 99 % within 14° on real photos)
ORIENTATION_SLACK_DEG = 20.0


@dataclass(frozen=True)
class FineSettings:
    """How the fine stage matches local features and fits the pose (``-O fine_*`` options)."""

    enabled: bool = param(True, bool, doc="run the local-feature fine stage (false: the edge fine search only)")
    ratio: float = param(0.85, float, low=0.5, high=1.0, doc="Lowe's ratio test on descriptor distances")
    ransac_iterations: int = param(600, int, low=10, high=100000, doc="RANSAC samples of the ground similarity")
    ransac_cells: float = param(4.0, float, "cells", low=0.5, high=100.0,
                                doc="RANSAC tolerance on the ground, working cells (at least 1 % of the footprint)")
    reproj_frac: float = param(0.012, float, "fraction", low=0.001, high=0.2,
                               doc="inlier tolerance of the pose, fraction of the image diagonal")
    min_inliers: int = param(12, int, low=6, doc="a pose needs at least this many inlier matches")
    confident_inliers: int = param(25, int, low=6,
                                   doc="an answer from this stage is confident only with at least this many inliers")
    confident_ratio: float = param(0.15, float, "fraction", low=0.0, high=1.0,
                                   doc="... and at least this share of the tentative matches as inliers")
    attitude_sigma_deg: float = param(2.0, float, "deg", low=0.0, low_open=True, high=90.0,
                                      doc="prior σ of the camera's lean from the nominal tilt and roll (a gimbal's "
                                          "or an IMU's attitude error)")
    height_sigma: float = param(0.2, float, "fraction", low=0.0, low_open=True, high=10.0,
                                doc="prior σ of the camera's height, fraction of the nominal height")
    max_lean_deg: float = param(20.0, float, "deg", low=0.0, low_open=True, high=90.0,
                                doc="a fitted pose leaning more than this from the nominal camera is refused")
    max_scale_error: float = param(0.35, float, "fraction", low=0.0, low_open=True, high=0.9,
                                   doc="a ground scale (altitude) more than this far from 1 is refused")
    window_footprints: float = param(6.0, float, low=0.0, high=1000.0,
                                     doc="match against the whole search area when it spans at most this many "
                                         "footprint areas (else around each coarse peak)")
    margin: float = param(0.3, float, "fraction", low=0.0, high=5.0,
                          doc="a coarse peak's region: its footprint grown by this share of the footprint's size")
    skip_confidence: float = param(0.9, float, low=0.0, high=1.0,
                                   doc="around coarse peaks, run only when the coarse scan's confidence is below "
                                       "this (1: always)")
    unverified_confidence: float | None = param(None, float, low=0.0, high=1.0, nullable=True,
                                                doc="cap on the confidence of an edge answer the local features "
                                                    "could not find (None: no cap)")
    keypoints: KeypointSettings = KeypointSettings()

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class HeadingPrior:
    """Which headings agree with the prior.

    Attributes
    ----------
    centres : tuple of float
        Prior headings, degrees CCW from +x (two with a prior that may be half a turn off).
    reach_deg : float
        Headings within this of a centre agree; 180 or more: every heading.
    """

    centres: tuple[float, ...]
    reach_deg: float

    @property
    def any(self) -> bool:
        """Whether every heading agrees."""
        return self.reach_deg >= 180.0 or not self.centres

    def accepts(self, headings_deg: np.ndarray) -> np.ndarray:
        """Which of ``headings_deg`` (an array) agree, bool array of the same shape."""
        h = np.asarray(headings_deg, float)
        if self.any:
            return np.ones(h.shape, bool)
        return np.any([np.abs(wrap_deg(h - c)) <= self.reach_deg for c in self.centres], axis=0)


@dataclass(frozen=True)
class ViewKeypoints:
    """A view's keypoints with where they lie on the ground and in the image.

    Attributes
    ----------
    kp : Keypoints
        Positions are ground offsets from the camera's ground point, camera ground frame
        (+x forward, +y left), metres.
    uv : ndarray, shape (n, 2)
        The image pixels they come from (distorted, as seen).
    """

    kp: Keypoints
    uv: np.ndarray

    def __len__(self) -> int:
        return len(self.kp)


@dataclass(frozen=True)
class FineFit:
    """A pose from local features, with the evidence behind it.

    Attributes
    ----------
    x, y : float
        Ground point below the fitted camera centre, map metres.
    heading_deg : float
        Heading of the nominal camera closest to the fitted rotation, degrees CCW from +x.
    height_m : float
        Fitted camera height above the ground plane (the DEM's plane when there is one), metres.
    lean_deg : float
        Angle between the fitted camera and the nominal one turned to ``heading_deg``, degrees.
    rotation : ndarray, shape (3, 3)
        Fitted world-from-camera rotation.
    inliers : int
        Matches the pose explains within the tolerance.
    tentative : int
        Matches that passed the ratio test in the region.
    rms_px : float
        Root-mean-square reprojection error of the inliers, pixels.
    spread : float
        Share of the image's area inside the inliers' convex hull, in [0, 1].
    homography : ndarray, shape (3, 3)
        Ground offsets of the top view (camera frame, metres) → map metres.
    region : str
        ``"window"`` (the whole search area) or ``"peak"`` (around a coarse peak).
    covariance : ndarray, shape (3, 3)
        Of ``(x, y, heading_deg)`` (m², m·deg, deg²), from the fit's normal equations and
        its residuals.
    """

    x: float
    y: float
    heading_deg: float
    height_m: float
    lean_deg: float
    rotation: np.ndarray
    inliers: int
    tentative: int
    rms_px: float
    spread: float
    homography: np.ndarray
    region: str
    covariance: np.ndarray

    @property
    def inlier_ratio(self) -> float:
        """Inliers per tentative match."""
        return self.inliers / max(self.tentative, 1)

    def evidence(self) -> dict[str, Any]:
        """The numbers a result reports (``LocateResult.extra["fine"]``)."""
        return {"inliers": int(self.inliers), "tentative": int(self.tentative),
                "inlier_ratio": float(self.inlier_ratio), "rms_px": float(self.rms_px),
                "spread": float(self.spread), "height_m": float(self.height_m), "lean_deg": float(self.lean_deg),
                "region": self.region}


def yaw_alignment(R: np.ndarray, A: np.ndarray) -> float:
    """The heading ψ (degrees) that makes ``Rz(ψ) · A`` closest to ``R`` (Frobenius norm).

    Parameters
    ----------
    R, A : ndarray, shape (3, 3)
        World-from-camera rotations: the fitted one and the nominal camera's at heading 0.
    """
    M = R @ A.T
    return math.degrees(math.atan2(M[1, 0] - M[0, 1], M[0, 0] + M[1, 1]))


def _rz(deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class FeatureStage:
    """The local-feature fine stage of one camera on one map (see the module docstring).

    Parameters
    ----------
    camera : Camera
        The nominal camera (``camera.json``).
    map_keypoints : MapKeypoints
        The map's keypoints at ``cell_m``.
    cell_m : float
        The stage's cell, metres (its top view's and the map keypoints').
    settings : FineSettings
    heights : callable or None
        ``heights(x, y) -> z``: ground elevation at map points (NaN where unknown), metres;
        None: flat ground.
    max_range_m : float or None
        Ground farther than this from the camera's ground point is left out of the top view
        (None: three times the height).
    """

    def __init__(self, camera: Camera, map_keypoints: MapKeypoints, *, cell_m: float,
                 settings: FineSettings = FineSettings(),
                 heights: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                 max_range_m: float | None = None) -> None:
        self.camera = camera
        self.map = map_keypoints
        self.cell_m = float(cell_m)
        self.settings = settings
        self.heights = heights
        self.max_range_m = 3.0 * camera.height_m if max_range_m is None else float(max_range_m)
        self._A = camera.rotation(0.0)
        self._K = camera.K
        self._dist = np.zeros(5) if camera.dist is None else np.asarray(camera.dist, float)
        self._diag = math.hypot(camera.width, camera.height)
        fp = outline(camera, max_range_m=self.max_range_m)
        self.footprint = fp
        self.footprint_area_m2 = float(cv2.contourArea(fp.astype(np.float32))) if len(fp) >= 3 else 0.0
        self.span_m = float((fp.max(axis=0) - fp.min(axis=0)).max()) if len(fp) >= 3 else self.max_range_m
        self.reach_m = float(np.hypot(fp[:, 0], fp[:, 1]).max()) if len(fp) else self.max_range_m

    @cached_property
    def warp(self) -> GroundWarp:
        """The image's top view at the stage's cell (made on first use: a tracker's matcher
        for each attitude reading may never search with the stage)."""
        return GroundWarp(self.camera, self.cell_m, max_range_m=self.max_range_m)

    def with_camera(self, camera: Camera) -> "FeatureStage":
        """The same stage (map keypoints, settings, heights) for another camera."""
        return FeatureStage(camera, self.map, cell_m=self.cell_m, settings=self.settings, heights=self.heights)

    def prepare(self, bounds: np.ndarray, *, max_tiles: int = 16) -> None:
        """Find the map's keypoints a search of ``bounds`` may need now (not in the first locate),
        when that is at most ``max_tiles`` tiles (a large map is left to be found tile by tile)."""
        self.map.prepare(self.window_region(bounds), max_tiles=max_tiles)

    # ------------------------------------------------------------------ search
    def covers(self, bounds: np.ndarray) -> bool:
        """Whether a search of ``bounds`` (the camera's ground point) matches the whole area at
        once: the area the view may see spans at most ``window_footprints`` footprints."""
        b = np.asarray(bounds, float) + np.array([[-self.reach_m, self.reach_m], [-self.reach_m, self.reach_m]])
        m = self.map.bounds
        w = min(b[0, 1], m[0, 1]) - max(b[0, 0], m[0, 0])
        h = min(b[1, 1], m[1, 1]) - max(b[1, 0], m[1, 0])
        area = max(w, 0.0) * max(h, 0.0)
        return area <= self.settings.window_footprints * max(self.footprint_area_m2, 1e-9)

    def window_region(self, bounds: np.ndarray) -> np.ndarray:
        """The map box a camera with its ground point in ``bounds`` may see, metres."""
        r = self.reach_m
        return np.asarray(bounds, float) + np.array([[-r, r], [-r, r]])

    def peak_region(self, x: float, y: float, heading_deg: float) -> np.ndarray:
        """The map box around the footprint at a coarse peak, grown by ``margin``, metres."""
        c, s_ = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
        fp = self.footprint @ np.array([[c, s_], [-s_, c]]) + [x, y]
        g = self.settings.margin * self.span_m
        return np.array([[fp[:, 0].min() - g, fp[:, 0].max() + g], [fp[:, 1].min() - g, fp[:, 1].max() + g]])

    def search(self, image: np.ndarray, regions: list[tuple[np.ndarray, str]], *, heading: HeadingPrior,
               bounds: np.ndarray, rng: np.random.Generator) -> tuple[FineFit | None, TopViewRaster]:
        """The best pose of ``image`` over ``regions``, or None; and the stage's top view.

        Parameters
        ----------
        image : ndarray of uint8, shape (height, width, 3)
            BGR image of the camera.
        regions : list of (ndarray (2, 2), str)
            Map boxes to match in (:meth:`window_region`, :meth:`peak_region`) and their kind.
        heading : HeadingPrior
            Which headings agree with the prior.
        bounds : ndarray, shape (2, 2)
            Where the camera's ground point may be; a pose outside (by more than a tenth of
            the footprint) is refused.
        rng : Generator
        """
        tv = self.warp.warp(image)
        view = self.view_keypoints(tv.data, tv.valid, tv.origin)
        fit = self.locate(view, regions, heading=heading, rng=rng)
        if fit is not None:
            tol = 0.1 * self.span_m
            b = np.asarray(bounds, float)
            if not (b[0, 0] - tol <= fit.x <= b[0, 1] + tol and b[1, 0] - tol <= fit.y <= b[1, 1] + tol):
                fit = None
        return fit, tv

    def strong(self, fit: FineFit) -> bool:
        """Whether a pose is the answer (its :meth:`confidence` is at least 0.5); a weaker one
        leaves the answer to the edge search."""
        return self.confidence(fit) >= 0.5

    def confidence(self, fit: FineFit) -> float:
        """How sure an answer of this stage is, in [0, 1]: ≥ 0.5 exactly when it has at least
        ``confident_inliers`` inliers, ``confident_ratio`` of its tentative matches."""
        s = self.settings
        n0 = float(s.confident_inliers)
        c = 1.0 / (1.0 + math.exp(-(fit.inliers - n0 + 0.5) / max(0.2 * n0, 1.0)))
        if fit.inlier_ratio < s.confident_ratio:
            c = min(c, 0.49)
        return float(c)

    # ------------------------------------------------------------------ view
    def view_keypoints(self, data: np.ndarray, valid: np.ndarray, origin: tuple[float, float]) -> ViewKeypoints:
        """Keypoints of a top view (:class:`~mapmatch_aerial.topview.TopViewRaster` arrays at
        this stage's cell), placed on the ground and in the image.

        Rows of the top view grow with +y (to the left): they are flipped before detection, so
        that the raster is a rotation of the north-up map, not its mirror image.
        """
        rows = valid.shape[0]
        kp = detect(data[::-1], valid[::-1], self.settings.keypoints, limit=self.settings.keypoints.view_features)
        if not len(kp):
            return ViewKeypoints(kp, np.zeros((0, 2)))
        col, row = kp.xy[:, 0], rows - 1 - kp.xy[:, 1]
        g = np.column_stack([(col + 0.5) * self.cell_m + origin[0], (row + 0.5) * self.cell_m + origin[1]])
        uv, front = self.camera.project(g)
        ok = front & np.isfinite(uv).all(axis=1)
        return ViewKeypoints(kp.placed(g).take(ok), uv[ok])

    # ------------------------------------------------------------------ fit
    def locate(self, view: ViewKeypoints, regions: list[tuple[np.ndarray, str]], *, heading: HeadingPrior,
               rng: np.random.Generator) -> FineFit | None:
        """The best pose over ``regions`` (the one with most inliers), or None.

        Parameters
        ----------
        view : ViewKeypoints
        regions : list of (ndarray (2, 2), str)
            Map boxes ``[[xmin, xmax], [ymin, ymax]]`` (metres) to match in, with their kind.
        heading : HeadingPrior
            Which headings agree with the prior.
        rng : Generator
            RANSAC's samples.
        """
        best: FineFit | None = None
        if len(view) < self.settings.min_inliers:
            return None
        for box, kind in regions:
            fit = self._fit_region(view, box, kind, heading, rng)
            if fit is not None and (best is None or fit.inliers > best.inliers):
                best = fit
        return best

    def _fit_region(self, view: ViewKeypoints, box: np.ndarray, kind: str, heading: HeadingPrior,
                    rng: np.random.Generator) -> FineFit | None:
        s = self.settings
        mk = self.map.in_box(box)
        if len(mk) < s.min_inliers:
            return None
        qi, ti = _ratio_matches(view.kp, mk, s.ratio, heading)
        if len(qi) < s.min_inliers:
            return None
        src, dst = view.kp.xy[qi], mk.xy[ti]
        span = float(np.ptp(view.kp.xy, axis=0).max())
        tol = max(s.ransac_cells * self.cell_m, 0.01 * span)
        inl = _similarity_ransac(src, dst, tol=tol, iterations=s.ransac_iterations, max_scale=s.max_scale_error,
                                 heading=heading, rng=rng)
        if inl is None or inl.sum() < s.min_inliers:
            return None
        H = None
        for _ in range(3):  # a homography on the consensus, then its own inliers again
            Hn, _ = cv2.findHomography(src[inl], dst[inl], 0)
            if Hn is None or not np.isfinite(Hn).all():
                break
            H = Hn
            err = np.linalg.norm(_apply_h(H, src) - dst, axis=1)
            new = err <= tol
            if new.sum() < s.min_inliers or np.array_equal(new, inl):
                break
            inl = new
        if H is None:
            return None
        return self._pose(view, qi, dst, inl, H, len(qi), kind, heading)

    def _pose(self, view: ViewKeypoints, qi: np.ndarray, dst: np.ndarray, inl: np.ndarray, H: np.ndarray,
              tentative: int, kind: str, prior: HeadingPrior) -> FineFit | None:
        s = self.settings
        sim = _similarity_of(H)
        if sim is None:
            return None
        (tx, ty), psi, k = sim
        if abs(k - 1.0) > s.max_scale_error or not bool(prior.accepts(np.array([psi]))[0]):
            return None
        origin = np.array([tx, ty])
        uv = view.uv[qi]
        C0 = np.array([0.0, 0.0, k * self.camera.height_m])
        R0 = _rz(psi) @ self._A
        thr = s.reproj_frac * self._diag
        # flat ground; with a DEM also its heights, which must then explain the pixels better
        # (a DEM that disagrees with the photo, e.g. misaligned, is not trusted blindly)
        best = None
        for P, lean in [(self._points(dst, origin, flat=True), False)] + (
                [(self._points(dst, origin), True)] if self.heights is not None else []):
            got = self._model(P, uv, inl, C0, R0, thr, lean=lean)
            if got is not None and (best is None or got[0] < best[0]):
                best = got
        if best is None:
            return None
        _, C, R, inl, P, lean = best
        n = int(inl.sum())
        err = self._reproj(P, uv, C, R)
        heading = yaw_alignment(R, self._A)
        lean_deg = _angle_deg(R @ (_rz(heading) @ self._A).T)
        height_ratio = C[2] / self.camera.height_m
        if (lean_deg > s.max_lean_deg or abs(height_ratio - 1.0) > s.max_scale_error
                or not bool(prior.accepts(np.array([heading]))[0])):
            return None
        rms = float(np.sqrt(np.mean(err[inl] ** 2)))
        cov = self._covariance(P[inl], uv[inl], C, R, thr, lean=lean)
        if not lean:
            # the camera's lean was not fitted (no DEM: a lean cannot be told from a slope): its
            # prior uncertainty moves the camera's ground point by height × tan(lean)
            shift = C[2] * math.tan(math.radians(s.attitude_sigma_deg))
            cov[:2, :2] += np.eye(2) * shift ** 2
        return FineFit(x=float(C[0] + origin[0]), y=float(C[1] + origin[1]), heading_deg=float(wrap_deg(heading)),
                       height_m=float(C[2]), lean_deg=float(lean_deg), rotation=R, inliers=n,
                       tentative=int(tentative), rms_px=rms, spread=self._spread(uv[inl]), homography=H, region=kind,
                       covariance=cov)

    # ------------------------------------------------------------ pose
    def _model(self, P: np.ndarray, uv: np.ndarray, inl: np.ndarray, C: np.ndarray, R: np.ndarray, thr: float, *,
               lean: bool) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool] | None:
        """Fit one model of the map points ``P`` from the consensus ``inl``, collecting inliers
        again under it; ``(cost, C, R, inliers, P, leaned)`` or None. The cost is the Cauchy cost
        of every match (each bounded at the tolerance), plus the BIC price of a fitted lean."""
        s = self.settings
        finite = np.isfinite(P).all(axis=1)
        inl = inl & finite
        leaned = False
        for _ in range(3):
            if inl.sum() < s.min_inliers:
                return None
            C, R, leaned = self._fit(P[inl], uv[inl], C, R, thr, lean=lean)
            err = self._reproj(P, uv, C, R)
            new = np.isfinite(err) & (err <= thr) & finite
            if np.array_equal(new, inl):
                break
            inl = new
        err = self._reproj(P, uv, C, R)
        inl = np.isfinite(err) & (err <= thr) & finite
        if inl.sum() < s.min_inliers:
            return None
        delta = thr / 3.0
        e = np.minimum(np.where(np.isfinite(err), err, thr), thr)
        cost = float(np.sum(delta ** 2 * np.log1p((e / delta) ** 2)))
        if leaned:
            cost += self._lean_price(int(inl.sum()), thr)
        return cost, C, R, inl, P, leaned

    def _fit(self, P: np.ndarray, uv: np.ndarray, C: np.ndarray, R: np.ndarray, thr: float, *,
             lean: bool) -> tuple[np.ndarray, np.ndarray, bool]:
        """The pose with the nominal tilt and roll; with ``lean``, also with its own lean when that
        explains the pixels better by more than the model's extra freedom costs (BIC)."""
        C4, R4, cost4 = self._refine(P, uv, C, R, thr, lean=False)
        if not lean:
            return C4, R4, False
        C6, R6, cost6 = self._refine(P, uv, C4, R4, thr, lean=True)
        if cost4 - cost6 > self._lean_price(len(P), thr):
            return C6, R6, True
        return C4, R4, False

    @staticmethod
    def _lean_price(n: int, thr: float) -> float:
        """BIC's price of two more parameters (the lean), pixels²: the tolerance spans about
        three σ of the reprojection noise each side."""
        return 2 * math.log(max(n, 2)) * (thr / 6.0) ** 2

    def _points(self, xy: np.ndarray, origin: np.ndarray, *, flat: bool = False) -> np.ndarray:
        """Map points relative to ``origin`` with their height above the ground plane (the DEM's
        median under them; 0 when ``flat`` or without a DEM), shape (n, 3)."""
        z = np.zeros(len(xy))
        if self.heights is not None and not flat:
            h = np.asarray(self.heights(xy[:, 0], xy[:, 1]), float)
            ref = np.nanmedian(h) if np.isfinite(h).any() else 0.0
            z = np.where(np.isfinite(h), h - ref, np.nan)
        return np.column_stack([xy - origin, z])

    def _project(self, P: np.ndarray, C: np.ndarray, R: np.ndarray) -> np.ndarray:
        Rcw = R.T
        rvec, _ = cv2.Rodrigues(Rcw)
        tvec = -Rcw @ C
        uv, _ = cv2.projectPoints(P.reshape(-1, 1, 3), rvec, tvec, self._K, self._dist)
        uv = uv.reshape(-1, 2)
        behind = (P - C) @ R[:, 2] <= 1e-6
        uv[behind] = np.nan
        return uv

    def _reproj(self, P: np.ndarray, uv: np.ndarray, C: np.ndarray, R: np.ndarray) -> np.ndarray:
        good = np.isfinite(P).all(axis=1)
        out = np.full(len(P), np.inf)
        if good.any():
            e = np.linalg.norm(self._project(P[good], C, R) - uv[good], axis=1)
            out[good] = np.where(np.isfinite(e), e, np.inf)
        return out

    def _residuals(self, p: np.ndarray, P: np.ndarray, uv: np.ndarray, C0: np.ndarray, R0: np.ndarray,
                   w: np.ndarray) -> np.ndarray:
        s = self.settings
        C = C0 + p[:3]
        R = cv2.Rodrigues(p[3:])[0] @ R0
        e = (self._project(P, C, R) - uv) * w[:, None]
        e = np.where(np.isfinite(e), e, 0.0).ravel()
        heading = yaw_alignment(R, self._A)
        lean = cv2.Rodrigues(R @ (_rz(heading) @ self._A).T)[0].ravel()
        prior = np.concatenate([np.degrees(lean[:2]) / s.attitude_sigma_deg,
                                [(C[2] - self.camera.height_m) / (s.height_sigma * self.camera.height_m)]])
        return np.concatenate([e, prior])

    def _refine(self, P: np.ndarray, uv: np.ndarray, C: np.ndarray, R: np.ndarray, thr: float, *,
                lean: bool) -> tuple[np.ndarray, np.ndarray, float]:
        """Robust Gauss–Newton (Cauchy weights, Levenberg damping) of the camera centre and a
        rotation increment — about the vertical only unless ``lean`` — with the lean and height
        priors as extra residuals; returns the pose and its robust cost (pixels²)."""
        scale = max(self.camera.height_m, 1e-3)
        free = np.array([0, 1, 2, 3, 4, 5] if lean else [0, 1, 2, 5])
        steps = np.array([1e-4 * scale] * 3 + [1e-5] * 3)[free]
        lam = 1e-3
        delta = thr / 3.0

        def full(q: np.ndarray) -> np.ndarray:
            p = np.zeros(6)
            p[free] = q
            return p

        for _ in range(15):
            w = self._weights(P, uv, C, R, delta)
            zero = np.zeros(len(free))
            r0 = self._residuals(full(zero), P, uv, C, R, w)
            J = np.empty((len(r0), len(free)))
            for k in range(len(free)):
                d = zero.copy()
                d[k] = steps[k]
                J[:, k] = (self._residuals(full(d), P, uv, C, R, w) - r0) / steps[k]
            A = J.T @ J
            g = J.T @ r0
            cost = float(r0 @ r0)
            improved, dp = False, zero
            for _ in range(6):
                try:
                    dp = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-9), g)
                except np.linalg.LinAlgError:
                    lam *= 10.0
                    continue
                r1 = self._residuals(full(dp), P, uv, C, R, w)
                if float(r1 @ r1) < cost:
                    p = full(dp)
                    C, R = C + p[:3], cv2.Rodrigues(p[3:])[0] @ R
                    lam = max(lam / 3.0, 1e-7)
                    improved = True
                    break
                lam *= 10.0
            p = full(dp)
            if not improved or (np.abs(p[:3]).max() < 1e-5 * scale and np.abs(p[3:]).max() < 1e-8):
                break
        return C, R, self._cost(P, uv, C, R, delta)

    def _weights(self, P: np.ndarray, uv: np.ndarray, C: np.ndarray, R: np.ndarray, delta: float) -> np.ndarray:
        e = np.linalg.norm(self._project(P, C, R) - uv, axis=1)
        return 1.0 / np.sqrt(1.0 + (np.where(np.isfinite(e), e, 1e6) / delta) ** 2)

    def _cost(self, P: np.ndarray, uv: np.ndarray, C: np.ndarray, R: np.ndarray, delta: float) -> float:
        """Cauchy cost of the reprojection errors, pixels² (a point's cost is bounded by its log)."""
        e = np.linalg.norm(self._project(P, C, R) - uv, axis=1)
        e = np.where(np.isfinite(e), e, 1e6)
        return float(np.sum(delta ** 2 * np.log1p((e / delta) ** 2)))

    def _covariance(self, P: np.ndarray, uv: np.ndarray, C: np.ndarray, R: np.ndarray, thr: float, *,
                    lean: bool) -> np.ndarray:
        """Covariance of ``(x, y, heading_deg)`` from the robust normal equations at the fit."""
        free = np.array([0, 1, 2, 3, 4, 5] if lean else [0, 1, 2, 5])
        scale = max(self.camera.height_m, 1e-3)
        steps = np.array([1e-4 * scale] * 3 + [1e-5] * 3)[free]
        w = self._weights(P, uv, C, R, thr / 3.0)
        r0 = self._residuals(np.zeros(6), P, uv, C, R, w)
        J = np.empty((len(r0), len(free)))
        for k in range(len(free)):
            d = np.zeros(6)
            d[free[k]] = steps[k]
            J[:, k] = (self._residuals(d, P, uv, C, R, w) - r0) / steps[k]
        dof = max(2 * len(P) - len(free), 1)
        s2 = float(r0[:2 * len(P)] @ r0[:2 * len(P)]) / dof
        try:
            inv = np.linalg.inv(J.T @ J) * max(s2, 1e-12)
        except np.linalg.LinAlgError:
            return np.diag([self.cell_m ** 2, self.cell_m ** 2, 1.0])
        k_yaw = int(np.nonzero(free == 5)[0][0])
        idx = [0, 1, k_yaw]
        cov = inv[np.ix_(idx, idx)]
        conv = np.diag([1.0, 1.0, math.degrees(1.0)])
        return conv @ cov @ conv

    def _spread(self, uv: np.ndarray) -> float:
        if len(uv) < 3:
            return 0.0
        hull = cv2.convexHull(uv.astype(np.float32))
        return float(min(1.0, cv2.contourArea(hull) / (self.camera.width * self.camera.height)))


# ------------------------------------------------------------------ helpers
def _ratio_matches(view: Keypoints, map_kp: Keypoints, ratio: float,
                   heading: HeadingPrior) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(view, map)`` of the matches passing Lowe's ratio test (exact search).

    With a heading prior, a view keypoint is compared only with the map keypoints whose SIFT
    orientation the prior allows (orientation on the map = on the view − heading, within the
    prior's reach and :data:`ORIENTATION_SLACK_DEG`): fewer comparisons, and fewer look-alikes
    for the ratio test to trip on.
    """
    if len(map_kp) < 2 or len(view) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    pairs: list[tuple[int, int, float]] = []
    if heading.any:
        groups = [(np.arange(len(view)), np.arange(len(map_kp)))]
    else:
        groups = _orientation_groups(view.angle, map_kp.angle, heading)
    for q, t in groups:
        if len(q) == 0 or len(t) < 2:
            continue
        for m in bf.knnMatch(view.desc[q], map_kp.desc[t], k=2):
            if len(m) == 2 and m[0].distance < ratio * m[1].distance:
                pairs.append((int(q[m[0].queryIdx]), int(t[m[0].trainIdx]), float(m[0].distance)))
    if not pairs:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a = np.array(pairs)
    order = np.lexsort((a[:, 2], a[:, 0]))
    a = a[order]
    # one answer per view keypoint (its best over the prior's windows), one per map keypoint
    _, first = np.unique(a[:, 0], return_index=True)
    a = a[first]
    a = a[np.argsort(a[:, 2], kind="stable")]
    _, first = np.unique(a[:, 1], return_index=True)
    a = a[np.sort(first)]
    return a[:, 0].astype(np.int64), a[:, 1].astype(np.int64)


def _orientation_groups(view_angle: np.ndarray, map_angle: np.ndarray,
                        heading: HeadingPrior) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(view indices, map indices)`` to compare: view keypoints grouped by their expected map
    orientation in 10° bins, each with the map keypoints near that orientation."""
    width = 10.0
    nb = 36
    mbin = np.floor((map_angle % 360.0) / width).astype(np.int64) % nb
    by_bin = [np.nonzero(mbin == b)[0] for b in range(nb)]
    half = int(math.ceil((heading.reach_deg + ORIENTATION_SLACK_DEG) / width))
    out = []
    for c in heading.centres:
        expected = (view_angle - c) % 360.0
        vbin = np.floor(expected / width).astype(np.int64) % nb
        for b in range(nb):
            q = np.nonzero(vbin == b)[0]
            if len(q) == 0:
                continue
            t = np.concatenate([by_bin[(b + d) % nb] for d in range(-half, half + 1)])
            out.append((q, t))
    return out


def _similarity_ransac(src: np.ndarray, dst: np.ndarray, *, tol: float, iterations: int, max_scale: float,
                       heading: HeadingPrior, rng: np.random.Generator) -> np.ndarray | None:
    """Inlier mask of the best ground similarity ``dst ≈ a·src + b`` (complex ``a``: rotation and
    scale) from two-match samples; samples whose scale or heading the priors refuse are skipped."""
    n = len(src)
    if n < 2:
        return None
    p = src[:, 0] + 1j * src[:, 1]
    q = dst[:, 0] + 1j * dst[:, 1]
    i = rng.integers(0, n, iterations)
    j = rng.integers(0, n, iterations)
    keep = i != j
    i, j = i[keep], j[keep]
    dp = p[j] - p[i]
    ok = np.abs(dp) > 4 * tol
    i, j, dp = i[ok], j[ok], dp[ok]
    if len(i) == 0:
        return None
    a = (q[j] - q[i]) / dp
    scale = np.abs(a)
    good = (np.abs(scale - 1.0) <= max_scale) & np.asarray(heading.accepts(np.degrees(np.angle(a))), bool)
    if not good.any():
        return None
    a, i = a[good], i[good]
    b = q[i] - a * p[i]
    best, best_n = None, 0
    for k in range(0, len(a), 256):  # chunks bound the memory: samples × matches
        res = np.abs(a[k:k + 256, None] * p[None, :] + b[k:k + 256, None] - q[None, :])
        counts = (res <= tol).sum(axis=1)
        m = int(np.argmax(counts))
        if counts[m] > best_n:
            best_n, best = int(counts[m]), res[m] <= tol
    return best


def _apply_h(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.column_stack([xy, np.ones(len(xy))]) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return p[:, :2] / p[:, 2:3]


def _similarity_of(H: np.ndarray) -> tuple[tuple[float, float], float, float] | None:
    """Translation (the image of the origin), heading (deg) and scale of a ground homography near
    the origin, or None when it mirrors or degenerates there."""
    o = _apply_h(H, np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
    if not np.isfinite(o).all():
        return None
    J = np.column_stack([o[1] - o[0], o[2] - o[0]])
    det = float(np.linalg.det(J))
    if not det > 0:
        return None
    psi = math.degrees(math.atan2(J[1, 0] - J[0, 1], J[0, 0] + J[1, 1]))
    return (float(o[0, 0]), float(o[0, 1])), psi, math.sqrt(det)


def _angle_deg(R: np.ndarray) -> float:
    c = (np.trace(R) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))
