"""The aerial matcher: camera image → pose on an orthophoto, coarse to fine.

1. The image is warped onto the ground at the fine cell (IPM, :class:`GroundWarp`) and
   its edges found by the map's own extractor.
2. **Coarse level** (fine edges pooled ×2–4): every cell of the search box (whole map or
   prior window) for every heading of the prior's range (and every scale), by dense
   correlation — the exhaustive scan; with ``optimiser="exhaustive"`` it goes through
   the core :class:`~mapmatch.optimisers.Exhaustive` per heading. The best few distinct
   peaks are kept.
3. **Fine level**: around each peak the chosen optimiser (PSO by default, eq. 6–7)
   searches ``(x, y, heading[, scale])`` on the sub-cell fitness, then a pattern search
   polishes; the best fine score wins.

With a :class:`~mapmatch_aerial.fine.FeatureStage` (the default of the plugin), local
features decide the answer whenever they find it (:mod:`.fine`): over the whole search area
before the coarse scan when that area is a few footprints (a prior window, a small map, a
tracker's box), else around the coarse peaks; the edge fine level answers only when they do
not. Views larger than the map and maps with holes are searched on what overlaps; the
result says how much did (``extra["overlap"]``, :mod:`.overlap`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Callable, Sequence

import cv2
import numpy as np

from mapmatch.contracts import Capabilities, FeaturePixels, HeadingEstimate, TopView
from mapmatch.errors import CameraError, MapError, NoFeaturesError
from mapmatch.geometry import Camera, finite_heading, wrap_deg
from mapmatch.imageio import check_image
from mapmatch.matcher import assemble_result
from mapmatch.result import AttitudeCorrection, Hypothesis, LocateResult
from mapmatch.search import (OptimiseResult, clip_box, grid_peaks, heading_lattice, pattern_search, scale_lattice,
                             separated_peaks)
from mapmatch.uncertainty import Calibration, peak_covariance, within_probability

from .camerafit import CameraPolish, CameraPrior, typical_sigmas
from .coarse import Lattice, SweepSearch, pooled
from .fine import FeatureStage, FineFit, HeadingPrior
from .fitness import LevelMap, OrientedFitness, ViewPoints
from .mapsource import OrthoMap
from .overlap import overlap_share, similarity_to_map
from .posecov import camera_steps, marginal_covariance, pose_hessian
from .tuning import CALIBRATION, POLISH
from .footprint import footprint
from .outputs import feature
from .topview import GroundWarp

__all__ = ["SearchSettings", "AerialMatcher", "AerialTrace", "MIN_MAP_SHARE"]

# a view larger than the map is searched on what overlaps, down to a map this share of the
# view's area (below it a few map edges could be placed anywhere in the view)
MIN_MAP_SHARE = 0.05


@dataclass(frozen=True)
class SearchSettings:
    """How the aerial matcher searches.

    Parameters
    ----------
    heading_range_deg : float
        Headings within ± this of the prior are searched (180 = all).
    heading_step_deg : float
        Heading lattice of the coarse scan.
    scale_range : float or None
        Relative altitude error searched, e.g. 0.2 for ±20 % (0 = altitude trusted; None:
        two σ of the camera's height, :class:`~mapmatch_aerial.camerafit.CameraPrior`).
    scale_step : float
        Scale lattice of the coarse scan.
    candidates : int
        Distinct coarse peaks refined at the fine level.
    candidate_ratio : float
        Only peaks scoring at least this fraction of the best coarse score are refined.
    separation_m : float
        Coarse peaks closer than this are one peak.
    max_points : int
        Fine-level edge points used (evenly subsampled).
    min_points : int
        Fewer fine edge points than this is an image with no usable edges.
    max_range_m : float or None
        Ground seen farther than this is ignored (None: 3 × altitude).
    bounds : ndarray or None
        ``[[xmin, xmax], [ymin, ymax]]`` of the camera's ground point (a prior window),
        metres; None = the whole map.
    refine_rounds : int
        Pattern-search rounds after the fine optimiser.
    straight : float
        Weight camera edge points by ``straight_floor + straightness ** straight``
        (0 = all equal): straight roads and field boundaries outlast winding shorelines.
    straight_floor : float
        The weight of the least straight points.
    sweep : int
        Without a compass, or with an uncertain height (scales to search), the global search
        sweeps a level this many times coarser than the coarse one, with lattices this many
        times coarser, and checks its peaks at the coarse level (:mod:`~mapmatch_aerial.coarse`);
        1: the coarse level's scan alone (as always with a compass and a trusted height).
    sweep_peaks : int
        Distinct sweep peaks checked at the coarse level (twice as many without a compass).
    free_heading_step_deg : float
        Without a compass, the heading lattice of the coarse level in place of
        ``heading_step_deg`` (the sweep's is ``sweep`` times it): the whole circle at 9° a
        step at the sweep level still moves the view's rim by under a sweep cell.
    polish : bool
        When the camera is not exact (its prior, :class:`~mapmatch_aerial.camerafit.CameraPrior`),
        the fine search is the camera polish from each coarse peak: the pose with the
        camera's tilt, roll and height (:class:`~mapmatch_aerial.camerafit.CameraPolish`).
        False: the fine swarm with the told camera.
    heading_flip : bool
        The heading prior may be half a turn off (a drone's recorded yaw on a strip flown
        backwards): the headings around ``prior + 180°`` are searched and accepted too.
    camera_covariance : bool
        The covariance of a camera polish's answer marginalises the camera's height, tilt and
        roll under the camera prior (:mod:`~mapmatch_aerial.posecov`): against a map of another
        year a shift that a tilt explains as well shows in it. False: the curvature in ``(x, y,
        heading)`` with the camera held at the polished values.
    """

    heading_range_deg: float = 15.0
    heading_step_deg: float = 3.0
    scale_range: float | None = None
    scale_step: float = 0.05
    candidates: int = 2
    candidate_ratio: float = 0.85
    separation_m: float = 150.0
    max_points: int = 1000
    min_points: int = 30
    max_range_m: float | None = None
    bounds: np.ndarray | None = None
    refine_rounds: int = 8
    straight: float = 2.0
    straight_floor: float = 0.2
    sweep: int = 2
    sweep_peaks: int = 4
    free_heading_step_deg: float = 4.5
    polish: bool = True
    heading_flip: bool = False
    camera_check_m: float | None = 15.0
    camera_covariance: bool = True


@dataclass
class AerialTrace:
    """What one locate call saw and did."""

    features: FeaturePixels | None = None
    top: TopView | None = None
    heading: HeadingEstimate | None = None
    fitness: OrientedFitness | None = None
    optimised: OptimiseResult | None = None
    coarse: list[Hypothesis] = field(default_factory=list)


@dataclass
class AerialMatcher:
    """Locates one camera on one orthophoto; see the module docstring.

    Parameters
    ----------
    camera : Camera
        ``height_m`` = altitude above ground, ``tilt_deg`` from the attitude (90 = nadir).
    ortho : OrthoMap
        The map (may be shared by several matchers).
    optimiser : Optimiser
        Fine-level optimiser (``ParticleSwarm``, ``Exhaustive``, ...).
    settings : SearchSettings
    coarse_factor : int or None
        Coarse cell in fine cells (None: from the camera's footprint).
    finish : callable or None
        Adds plugin extras (lat, lon, ...) to the result.
    calibration : Calibration
        Covariance scale and confidence model (:data:`~mapmatch_aerial.tuning.CALIBRATION`).
    prior : CameraPrior or None
        How well the camera's height, tilt and roll are known (None: from ``camera.json``'s
        σ keys and the defaults, :meth:`CameraPrior.of`).
    features : FeatureStage or None
        The local-feature fine stage (:mod:`.fine`); None: the edge fine level only.
    """

    camera: Camera
    ortho: OrthoMap
    optimiser: Any
    settings: SearchSettings = field(default_factory=SearchSettings)
    coarse_factor: int | None = None
    finish: Callable[[LocateResult], dict[str, Any]] | None = None
    calibration: Calibration = CALIBRATION
    features: FeatureStage | None = None
    prior: CameraPrior | None = None
    tracking: bool = False

    def __post_init__(self) -> None:
        s = self.settings
        rng_m = s.max_range_m if s.max_range_m is not None else 3.0 * self.camera.height_m
        fp = footprint(self.camera, max_range_m=rng_m)
        if len(fp) < 3:
            raise CameraError("the camera looks above the horizon: its image border sees no ground")
        size = fp.max(axis=0) - fp.min(axis=0)
        ext = self.ortho.raster.bounds
        share = float(np.prod(ext[:, 1] - ext[:, 0])) / max(float(cv2.contourArea(fp.astype(np.float32))), 1e-9)
        if share < MIN_MAP_SHARE:
            raise MapError(f"the map ({ext[0, 1] - ext[0, 0]:.0f} × {ext[1, 1] - ext[1, 0]:.0f} m) would cover at most "
                           f"{100 * share:.1f} % of the camera's view ({size[0]:.0f} × {size[1]:.0f} m): too little to "
                           f"locate on (at least {100 * MIN_MAP_SHARE:.0f} %); check the camera's height_m")
        self._reach = float(np.hypot(fp[:, 0], fp[:, 1]).max())
        self._outside = outside_m(size, self._reach, self.ortho.raster.bounds)
        self._diagonal = float(np.hypot(*np.diff(self.ortho.raster.bounds, axis=1).ravel()))  # m
        self.warp = GroundWarp(self.camera, self.ortho.cell_m, max_range_m=rng_m)
        if self.coarse_factor is None:
            self.coarse_factor = self.ortho.coarse_factor(float(min(size)))
        if self.prior is None:
            self.prior = CameraPrior.of(self.camera)
        self.scale_range = s.scale_range if s.scale_range is not None else self.prior.scale_range
        # the exhaustive optimiser scans the coarse level itself (the reference), no sweep
        self.sweep_factor = self.coarse_factor * s.sweep if s.sweep > 1 and not self._exhaustive else None
        # the fine stage's answers are scored on the level of its own cell
        self._fit_level = 1 if self.features is None else max(1, int(round(self.features.cell_m / self.ortho.cell_m)))
        # build the pyramid now, not in the first locate
        self.ortho.prepare([1, self.coarse_factor, self._fit_level] + ([self.sweep_factor] if self.sweep_factor else []))
        self.grid = self.ortho.grid()
        self.bounds = self._bounds()
        self.max_range_m = rng_m
        self.polisher = CameraPolish(self.ortho, self.camera, self.prior, max_range_m=rng_m) \
            if s.polish and not self.prior.exact else None
        # a camera told exact is checked: polished with typical σ's from the answer, does the
        # view fit better somewhere else? (a tilt a few degrees off fits as well as the truth,
        # 60-260 m away, on the integrity bench)
        self.checker = CameraPolish(self.ortho, self.camera, CameraPrior.of(self.camera, **typical_sigmas(self.camera)),
                                    max_range_m=rng_m, prior_gain=POLISH["check_prior_gain"]) \
            if s.polish and self.prior.exact and s.camera_check_m is not None else None

    @property
    def _exhaustive(self) -> bool:
        return getattr(self.optimiser, "name", "") == "exhaustive"

    @property
    def capabilities(self) -> Capabilities:
        """A box around a prediction, an attitude sensor's reading and a GeoJSON Feature: the
        coarse scan seeds its own fine stage."""
        return Capabilities(search_box=True, attitude_reading=True, geojson=True)

    def geojson(self, result: LocateResult) -> dict[str, Any]:
        """The RFC 7946 Feature of a result (:func:`~mapmatch_aerial.outputs.feature`; MapError
        for a map in a local frame)."""
        return feature(result, camera=self.camera, frame=self.ortho.raster.frame, max_range_m=self.max_range_m)

    def for_tracking(self, *, heading_gate_deg: float, prior_weight: float | None = None,
                     wide: bool = False) -> "AerialMatcher":
        """The matcher a tracker searches its box with. With a camera polish (a camera not
        told exactly) a box search is the polish alone, from the box's centre (the odometry's
        prediction) at the prior heading and the told height, with
        ``POLISH["tracking_points"]`` points and ``["tracking_rounds"]`` rounds: its basin is
        a few cells wide, as far as a prediction errs. Otherwise the box is scanned with
        headings within half the gate of the prediction and one coarse peak."""
        s = self.settings
        settings = replace(s, heading_range_deg=min(s.heading_range_deg, 0.5 * float(heading_gate_deg)),
                           candidates=1)
        return replace(self, settings=settings, tracking=True)

    def with_camera(self, camera: Camera, *, prior: CameraPrior | None = None) -> "AerialMatcher":
        """The same map and settings for another camera (altitude or attitude changed), with the
        same camera prior or ``prior``."""
        return AerialMatcher(camera, self.ortho, self.optimiser, self.settings, None, self.finish, self.calibration,
                             None if self.features is None else self.features.with_camera(camera),
                             self.prior if prior is None else prior, self.tracking)

    def with_reading(self, reading: tuple[float, float, float]) -> "AerialMatcher":
        """The same map and settings for the camera as an attitude sensor reads it this frame.

        Parameters
        ----------
        reading : (tilt_deg, roll_deg, sigma_deg)
            The gimbal's tilt (90 = nadir) and roll, degrees, and the reading's 1-σ, degrees
            (:func:`mapmatch.sensors.attitude_reading`).

        Returns
        -------
        AerialMatcher
            The told camera turned to the reading; the camera polish pays for leaving it with
            this σ (at most 30°, beyond which the attitude is unknown rather than uncertain)
            in place of the told tilt and roll σ; the height's σ stays as told.
        """
        tilt, roll, sigma = (float(v) for v in reading)
        sigma = min(sigma, 30.0)
        camera = self.camera.with_attitude(tilt, roll).with_(tilt_sigma_deg=sigma, roll_sigma_deg=sigma)
        return self.with_camera(camera, prior=replace(self.prior, tilt_deg=sigma, roll_deg=sigma))

    # ------------------------------------------------------------------ API
    def locate(self, image: np.ndarray, *, heading_deg: float | None, rng: Any = None,
               attitude_reading: tuple[float, float, float] | None = None) -> LocateResult:
        """Locate the camera in one image; see :meth:`run`."""
        return self.run(image, heading_deg=heading_deg, rng=rng, attitude_reading=attitude_reading)[0]

    def run(self, image: np.ndarray, *, heading_deg: float | None, rng: Any = None,
            record: bool = False, box: np.ndarray | None = None,
            attitude_reading: tuple[float, float, float] | None = None) -> tuple[LocateResult, AerialTrace]:
        """Locate the camera in one image.

        Parameters
        ----------
        image : ndarray, shape (height, width[, 3])
            BGR uint8 camera image (pure black pixels count as no data).
        heading_deg : float or None, keyword-only
            Compass prior, degrees counter-clockwise from east (+x); headings within
            ``heading_range_deg`` of it are searched. None: no compass, every heading.
        rng : seed or Generator, keyword-only
            Randomness of the optimiser.
        record : bool, keyword-only
            Keep the optimiser's history in the trace.
        box : ndarray, shape (2, 2), optional, keyword-only
            ``[[xmin, xmax], [ymin, ymax]]`` (map units) to search this call instead of the
            prior window / whole map (tracking); clipped to the map.
        attitude_reading : (tilt_deg, roll_deg, sigma_deg), optional, keyword-only
            The gimbal's attitude as its sensor reads it this frame, with the reading's 1-σ
            (degrees): the search runs on :meth:`with_reading`'s matcher.

        Returns
        -------
        (LocateResult, AerialTrace)

        Raises
        ------
        ImageError, NoFeaturesError
        """
        if attitude_reading is not None:
            return self.with_reading(attitude_reading).run(image, heading_deg=heading_deg, rng=rng, record=record,
                                                           box=box)
        prior = None if heading_deg is None else finite_heading(heading_deg)
        gen = np.random.default_rng(rng)
        t = [time.perf_counter()]
        img = check_image(image, self.camera)
        bounds = self.bounds if box is None else self._clip(box)
        # a tracked frame: the camera polish from the prediction (the box's centre) is the search
        start = self.tracking and box is not None and self.polisher is not None and prior is not None
        features = self.features if not start and prior is not None else None
        weak: FineFit | None = None  # a pose of the local features too weak to be the answer
        # a strong pose of the local features under a camera known only to its σ: it fits the
        # told camera, whose tilt error shifts it by height × tan(Δtilt); the camera polish
        # from it competes with the polish from the coarse peaks
        strong: FineFit | None = None
        strong_tv = None  # the features' top view of ``strong``, for its answer as it stands
        tried = False
        if features is not None and features.covers(bounds):
            # a few footprints: match the whole area at once, the coarse scan only if that fails
            fit, ftv = features.search(img, [(features.window_region(bounds), "window")],
                                       heading=self._accept(prior), bounds=bounds, rng=gen)
            tried = True
            t.append(time.perf_counter())
            if fit is not None and features.strong(fit):
                if not self._polishes(features):
                    # equation (11) on the stage's own top view: the fine edges are not needed
                    return self._fit_answer(fit, self._edge_points(ftv, "the fine stage's view"), self._fit_level,
                                            [], ftv, 0, t + [t[-1]] * 3)
                strong, strong_tv = fit, ftv
            else:
                weak = fit
        else:
            t.append(time.perf_counter())
        try:
            top, every, coarse_pts = self._view_points(img, coarse=not start and strong is None)
        except NoFeaturesError:
            if strong is None:
                raise
            # no edges to polish with: the features' pose as it stands
            return self._fit_answer(strong, self._edge_points(strong_tv, "the fine stage's view"), self._fit_level,
                                    [], strong_tv, 0, t + [t[-1]] * 3)
        fine = every.subsample(self.settings.max_points)
        t.append(time.perf_counter())
        if start:
            c = bounds.mean(axis=1)
            coarse, coarse_evals = [Hypothesis(float(c[0]), float(c[1]), prior, 0.0)], 0
        elif strong is not None:  # the local features' pose is the one hypothesis
            coarse, coarse_evals = [], 0
        elif self.sweep_factor is None or (prior is not None and self.scale_range == 0):
            # a compass and a trusted height leave few headings and one scale: the coarse scan
            # of them (a map with holes keeps its small patches, which the sweep's cell loses)
            coarse, coarse_evals = self._coarse(coarse_pts, prior, bounds)
        else:
            coarse, coarse_evals = self._sweep(coarse_pts, prior, bounds)
        t.append(time.perf_counter())
        if features is not None and not tried and self._coarse_confidence(coarse) < features.settings.skip_confidence:
            regions = [(features.peak_region(p.x, p.y, p.heading_deg), "peak") for p in coarse]
            fit, ftv = features.search(img, regions, heading=self._accept(prior), bounds=bounds, rng=gen)
            tried = True
            if fit is not None and features.strong(fit):
                if not self._polishes(features):
                    t.append(time.perf_counter())
                    return self._fit_answer(fit, fine, 1, coarse, ftv, coarse_evals, t)
                strong, strong_tv = fit, ftv
            else:
                weak = fit if fit is not None else weak
        t.append(time.perf_counter())
        correction, opt, check = None, None, None
        told = None  # the view the camera polish re-projected (its covariance marginalises that camera)
        if start:
            told = every.subsample(POLISH["tracking_points"])
            best, fitness, correction, evals, _ = self._polished(told, coarse, rounds=POLISH["tracking_rounds"],
                                                                 within=bounds,
                                                                 wide_cells=POLISH["tracking_wide_cells"])
            # no coarse scan to rank rivals: the polished fit's own score stands for it
            coarse = [Hypothesis(best[0], best[1], best[2], best[-1])]
        elif self.polisher is None:
            best, fitness, opt, evals = self._fine(fine, coarse, prior, gen, record)
            if self.checker is not None and not self.tracking:
                check = self._camera_check(every, best)
                evals += check.pop("evaluations")
        else:  # the camera polish does the fine search's work (it is cheap per point: more of them)
            seeds = [] if strong is None else [_fit_hypothesis(strong, self.camera.height_m)]
            told = every.subsample(POLISH["points"])
            try:
                best, fitness, correction, evals, seeded = self._polished(told, coarse, rounds=POLISH["rounds"],
                                                                          seeds=seeds)
            except NoFeaturesError:
                if strong is None:
                    raise
                # every polished camera lost the view's edges: the features' pose as it stands
                return self._fit_answer(strong, self._edge_points(strong_tv, "the fine stage's view"),
                                        self._fit_level, coarse, strong_tv, coarse_evals, t)
            if strong is not None and seeded:  # the local features found it; the polish fitted the camera
                t.append(time.perf_counter())
                res = self._result(best, evals + coarse_evals, fitness.view, coarse, t, fitness, top,
                                   correction=correction, found_by=strong, told=told)
                head = HeadingEstimate(float(wrap_deg(best[2])), "features")
                return res, AerialTrace(FeaturePixels(np.zeros((0, 2))), TopView(fine.xy, fine.weight), head, fitness,
                                        None, coarse)
            weak = strong if strong is not None else weak
        t.append(time.perf_counter())
        res = self._result(best, evals + coarse_evals, fitness.view, coarse, t, fitness, top, unverified=tried,
                           weak=weak, correction=correction, check=check, outscored=strong is not None, told=told)
        head = HeadingEstimate(float(wrap_deg(best[2])), "search")
        tv = TopView(fine.xy, fine.weight)
        return res, AerialTrace(FeaturePixels(np.zeros((0, 2))), tv, head, fitness, opt, coarse)

    def _polishes(self, features: FeatureStage) -> bool:
        """Whether a strong pose of ``features`` starts the camera polish rather than being the
        answer: the camera is known only to its σ, and without a DEM the stage fitted it with
        the told tilt and roll (with a DEM it fits the camera's lean itself)."""
        return self.polisher is not None and features.heights is None

    def _camera_check(self, every: ViewPoints, best: tuple[float, ...]) -> dict[str, float]:
        """How far the answer moves when the told camera may be off by typical σ's: the
        polished pose's shift (m) and the camera it found (Δtilt, Δroll in degrees, height
        scale), and the evaluations spent."""
        k = best[3] if len(best) == 5 else 1.0
        pose, n = self.checker.polish(every.subsample(POLISH["points"]), np.array([best[0], best[1], best[2], k]),
                                      rounds=POLISH["rounds"])
        return {"shift_m": float(np.hypot(pose[0] - best[0], pose[1] - best[1])), "tilt_deg": float(pose[3]),
                "roll_deg": float(pose[4]), "height_scale": float(pose[5]), "evaluations": int(n)}

    def _coarse_confidence(self, coarse: list[Hypothesis]) -> float:
        """The calibrated confidence of the coarse scan's best peak over its rival."""
        rival = coarse[1].score if len(coarse) > 1 else None
        return float(self.calibration.confidence(float(coarse[0].score), None if rival is None else float(rival)))

    def _accept(self, prior: float) -> HeadingPrior:
        """Which headings agree with the prior: within the searched range (plus one lattice
        step) of it, or of ``prior + 180°`` with ``heading_flip``."""
        s = self.settings
        centres = (prior,) + ((prior + 180.0,) if s.heading_flip else ())
        return HeadingPrior(centres, s.heading_range_deg + s.heading_step_deg)

    def _bounds(self) -> np.ndarray:
        """Where the camera's ground point may be: the map (grown by :func:`outside_m` when the
        view is larger than the map), or the prior window on the map grown by the camera's
        reach (a camera off the map may still see it)."""
        ext = self.ortho.raster.bounds
        g = self._outside
        area = ext + np.array([[-g, g], [-g, g]])
        if self.settings.bounds is None:
            return area
        r = max(g, self._reach)
        try:
            return clip_box(self.settings.bounds, ext + np.array([[-r, r], [-r, r]]), error=MapError)
        except MapError:
            raise MapError("the prior window lies outside the map") from None

    def _view_points(self, img: np.ndarray, *, coarse: bool = True) -> tuple[Any, ViewPoints, ViewPoints | None]:
        """The view's top view, every fine edge point of it, and the points pooled to the
        coarse cell (``coarse`` False: None, for a search without a coarse stage)."""
        tv = self.warp.warp(img)
        e = self.ortho.extractor.extract(tv.data, tv.valid)
        pts, th, st = e.points()
        if len(pts) < self.settings.min_points:
            raise NoFeaturesError(f"the image has no usable edges ({len(pts)} edge cells on the ground; "
                                  f"need {self.settings.min_points})")
        xy = tv.cell_to_ground(pts)
        wt = np.ones(len(xy))
        if self.settings.straight > 0:
            r, c = pts[:, 1].astype(int), pts[:, 0].astype(int)
            wt = self.settings.straight_floor + e.straightness()[r, c].astype(np.float64) ** self.settings.straight
        fine = ViewPoints(xy, th.astype(np.float64), wt)
        if not coarse:
            return tv, fine, None
        if not self.ortho.pool:
            return tv, fine, self._unpooled(img)
        # pool to the coarse cell: one point per coarse cell, the strongest (as the map)
        cell = self.ortho.cell_m * self.coarse_factor
        key = np.floor(xy / cell).astype(np.int64)
        order = np.argsort(-st, kind="stable")
        _, first = np.unique(key[order], axis=0, return_index=True)
        sel = order[np.sort(first)]
        return tv, fine, ViewPoints(xy[sel], fine.theta[sel], wt[sel])

    @cached_property
    def coarse_warp(self) -> GroundWarp:
        """The image's top view at the coarse cell, for a map that does not pool its coarse
        level (made on first use: a tracked frame searches no coarse level)."""
        return GroundWarp(self.camera, self.ortho.cell_m * self.coarse_factor, max_range_m=self.max_range_m)

    def _unpooled(self, img: np.ndarray) -> ViewPoints:
        """Coarse points from edges of the image warped at the coarse cell (no pooling)."""
        return self._edge_points(self.coarse_warp.warp(img), "the coarse level")

    def _edge_points(self, tv: Any, where: str) -> ViewPoints:
        """Edge points of a top view at a level's cell (not pooled)."""
        e = self.ortho.extractor.extract(tv.data, tv.valid)
        pts, th, _ = e.points()
        if len(pts) == 0:
            raise NoFeaturesError(f"the image has no usable edges at {where}")
        wt = np.ones(len(pts))
        if self.settings.straight > 0:
            r, c = pts[:, 1].astype(int), pts[:, 0].astype(int)
            wt = self.settings.straight_floor + e.straightness()[r, c].astype(np.float64) ** self.settings.straight
        return ViewPoints(tv.cell_to_ground(pts), th.astype(np.float64), wt)

    def _headings(self, prior: float | None, step: float | None = None) -> np.ndarray:
        s = self.settings
        step = s.heading_step_deg if step is None else step
        if prior is None:  # no compass: the whole circle
            return heading_lattice(0.0, 180.0, step)
        h = heading_lattice(prior, s.heading_range_deg, step)
        if s.heading_flip and s.heading_range_deg < 90.0:
            h = np.concatenate([h, heading_lattice(prior + 180.0, s.heading_range_deg, step)])
        return h

    def _scales(self, step: float | None = None) -> np.ndarray:
        return scale_lattice(self.scale_range, self.settings.scale_step if step is None else step)

    def _sweep(self, view: ViewPoints, prior: float | None, bounds: np.ndarray) -> tuple[list[Hypothesis], int]:
        """The global search through the sweep level (:class:`~mapmatch_aerial.coarse.SweepSearch`)."""
        s = self.settings
        k = s.sweep
        search = SweepSearch(self.ortho.level(self.sweep_factor), self.ortho.level(self.coarse_factor),
                             peaks=max(s.sweep_peaks * (2 if prior is None else 1), s.candidates), keep=s.candidates,
                             separation_m=s.separation_m,
                             scale_limits=(1.0 - self.scale_range, 1.0 + self.scale_range))
        searched = self.scale_range > 0
        hstep = s.heading_step_deg if prior is not None else s.free_heading_step_deg
        lattice = Lattice(self._headings(prior, k * hstep), self._scales(k * s.scale_step),
                          k * hstep, k * s.scale_step if searched else 0.0)
        fine = Lattice(lattice.headings[:0], lattice.scales[:0], hstep, s.scale_step if searched else 0.0)
        return search.run(pooled(view, self.ortho.level(self.sweep_factor).cell_m), view, lattice, fine, bounds)

    def _clip(self, box: np.ndarray) -> np.ndarray:
        return clip_box(box, self.bounds, error=MapError)

    def _coarse(self, view: ViewPoints, prior: float, bounds: np.ndarray) -> tuple[list[Hypothesis], int]:
        """Distinct best coarse peaks (best first; ``attitude.height_scale`` is the scale searched)
        and the evaluations spent."""
        level = self.ortho.level(self.coarse_factor)
        box = level.cell_box(bounds)
        rows: list[tuple[float, float, float, float, float]] = []  # (x, y, heading, score, scale)
        evals = 0
        for k in self._scales():
            for h in self._headings(prior):
                f = self._dense(level, view, float(h), box, float(k))
                evals += f.size
                rr, cc, vals = grid_peaks(f, self.settings.candidates)
                xy = level.cell_centre(cc + box[0], rr + box[2])
                rows.extend((float(p[0]), float(p[1]), float(h), float(v), float(k)) for v, p in zip(vals, xy))
        if not rows:
            raise NoFeaturesError("no placement of the view matches the map")
        keep = separated_peaks(np.array(rows), None, self.settings.candidates, self.settings.separation_m, strict=True)
        return [Hypothesis(float(r[0]), float(r[1]), float(r[2]), float(r[3]),
                           attitude=AttitudeCorrection(height_scale=float(r[4]))) for r in keep], evals

    def _dense(self, level: LevelMap, view: ViewPoints, heading: float, box, scale: float) -> np.ndarray:
        if not self._exhaustive:
            return level.dense(view, heading, box, scale)
        # the core exhaustive optimiser, one heading at a time, through its dense path
        obj = _DenseObjective(level, view, heading, box, scale)
        res = self.optimiser.maximise(obj, obj.box_bounds(), steps=np.array([level.cell_m] * 2))
        return obj.values if obj.values is not None else np.full((1, 1), res.value)

    def _fine(self, view: ViewPoints, coarse: list[Hypothesis], prior: float, gen: np.random.Generator,
              record: bool) -> tuple[tuple[float, ...], OrientedFitness, OptimiseResult, int]:
        s = self.settings
        level = self.ortho.level(1)
        search_scale = self.scale_range > 0
        fit = OrientedFitness(level, view, heading_deg=None, scale=search_scale)
        cc = self.ortho.cell_m * self.coarse_factor
        step = np.array([self.ortho.cell_m, self.ortho.cell_m, 0.25] + ([0.01] if search_scale else []))
        best, best_opt, evals = None, None, 0
        for peak in coarse:
            if peak.score < s.candidate_ratio * coarse[0].score:
                continue  # a clearly weaker peak is not worth a fine search
            k = peak.attitude.height_scale if peak.attitude is not None else 1.0
            centre = np.array([peak.x, peak.y, peak.heading_deg] + ([k] if search_scale else []))
            half = np.array([1.5 * cc, 1.5 * cc, s.heading_step_deg] + ([s.scale_step] if search_scale else []))
            lo, hi = centre - half, centre + half
            if search_scale:  # never beyond the altitude error the user allowed
                lo[3], hi[3] = max(lo[3], 1.0 - self.scale_range), min(hi[3], 1.0 + self.scale_range)
            box = np.column_stack([lo, hi])
            opt = self._optimise(fit, box, centre, gen, record, step)
            x1, f1, n = pattern_search(fit, opt.x, opt.value, lo, hi, step * 2, s.refine_rounds)
            evals += opt.evaluations + n
            if best is None or f1 > best[-1]:
                best, best_opt = (*x1, f1), opt
        return best, fit, best_opt, evals

    def _optimise(self, fit, box, centre, gen, record, step) -> OptimiseResult:
        name = getattr(self.optimiser, "name", "")
        if name == "exhaustive":
            # the reference: every lattice point of the local box (cell, 0.5°, 0.02)
            lattice = np.concatenate([step[:2], [0.5], [0.02] * (len(step) - 3)])
            return self.optimiser.maximise(fit, box, rng=gen, steps=lattice, record=record)
        try:
            return self.optimiser.maximise(fit, box, rng=gen, steps=step, record=record, x0=centre[None, :])
        except TypeError:  # an optimiser without seeding
            return self.optimiser.maximise(fit, box, rng=gen, steps=step, record=record)

    def _uncertainty(self, fit: Any, best: tuple[float, ...], coarse: list[Hypothesis]) -> tuple[np.ndarray, float]:
        """Covariance from the fine fitness's curvature; confidence from the coarse peaks' margin.

        Both coarse scores come from the same level, so their margin is comparable (the fine
        score of the best is not comparable to a rival's coarse score).
        """
        cal = self.calibration
        cov = self._covariance(fit, best)
        rival = coarse[1].score if len(coarse) > 1 else None
        conf = cal.confidence(float(coarse[0].score), None if rival is None else float(rival))
        return cov, conf

    def _covariance(self, fit: Any, best: tuple[float, ...]) -> np.ndarray:
        """Covariance of ``(x, y, heading)`` from the fine fitness's curvature at ``best``."""
        cell = self.ortho.cell_m
        return peak_covariance(fit, np.asarray(best[:-1], float), n_points=len(fit.view),
                               steps=(cell, cell, 0.5), floor=(cell / 2, cell / 2, 0.1), kappa=self.calibration.kappa)

    def _marginal_covariance(self, told: ViewPoints, best: tuple[float, ...], correction: np.ndarray) -> np.ndarray:
        """Covariance of ``(x, y, heading)`` of a camera polish's answer with its camera's height,
        tilt and roll marginalised under the camera prior (:func:`~.posecov.marginal_covariance`)."""
        cell = self.ortho.cell_m
        pose = np.array([best[0], best[1], best[2], *np.asarray(correction, float)])
        steps = np.array([cell, cell, 0.5, *camera_steps(self.camera, cell, self._reach)])
        H, n = pose_hessian(self.ortho.level(1), self.polisher, told, pose, steps[3:])
        prior = np.array([self.prior.tilt_deg, self.prior.roll_deg, self.prior.height])
        return marginal_covariance(H, n_points=n, steps=steps, kappa=self.calibration.kappa, prior_sigma=prior,
                                   floor=(cell / 2, cell / 2, 0.1))

    def _polished(self, view: ViewPoints, coarse: list[Hypothesis], *, rounds: int,
                  within: np.ndarray | None = None, wide_cells: tuple[float, ...] | None = None,
                  seeds: Sequence[Hypothesis] = ()
                  ) -> tuple[tuple[float, ...], OrientedFitness, np.ndarray, int, bool]:
        """The camera polish from each coarse hypothesis scoring at least ``candidate_ratio``
        of the best, and from every one of ``seeds`` (another stage's poses); the best by the
        fine score (eq. 11 with direction) of the view as its corrected camera sees it.

        Returns
        -------
        best : tuple
            ``(x, y, heading, score)``.
        fit : OrientedFitness
            The fitness of the answer's view.
        correction : ndarray, shape (3,)
            ``(Δtilt, Δroll, height scale)``.
        evaluations : int
        seeded : bool
            Whether the best came from one of ``seeds``.

        Raises
        ------
        NoFeaturesError
            When every corrected camera loses the view's points.
        """
        best, evals = None, 0
        starts = [(p, True) for p in seeds] + [(p, False) for p in coarse
                                               if p.score >= self.settings.candidate_ratio * coarse[0].score]
        for peak, seeded in starts:
            k = peak.attitude.height_scale if peak.attitude is not None else 1.0
            pose, n = self.polisher.polish(view, np.array([peak.x, peak.y, peak.heading_deg, k]), rounds=rounds,
                                           within=within, wide_cells=wide_cells)
            seen = self.polisher.corrected_view(view, pose[3:])
            evals += n + 1
            if len(seen) < self.settings.min_points:
                continue
            cfit = OrientedFitness(self.ortho.level(1), seen, heading_deg=None)
            score = float(cfit(pose[None, :3])[0])
            if best is None or score > best[0][-1]:
                best = ((float(pose[0]), float(pose[1]), float(pose[2]), score), cfit, pose[3:].copy(), seeded)
        if best is None:
            raise NoFeaturesError("the view's edges leave the ground under every camera the polish tried")
        return best[0], best[1], best[2], evals, best[3]

    def _result(self, best: tuple[float, ...], evals: int, view: ViewPoints, coarse: list[Hypothesis], t: list[float],
                fit: Any, top: Any, *, unverified: bool = False, weak: FineFit | None = None,
                correction: np.ndarray | None = None, check: dict[str, float] | None = None,
                found_by: FineFit | None = None, outscored: bool = False,
                told: ViewPoints | None = None) -> LocateResult:
        """The result of an edge answer ``best``. ``found_by``: the local features' pose the
        camera polish started from (it gives the confidence and the evidence); ``outscored``:
        the polish from the coarse peaks beat the polish from ``weak``, a strong pose;
        ``told``: the view in the told camera's frame that the camera polish fitted (with
        ``correction``: the covariance marginalises the camera, :mod:`.posecov`)."""
        x, y, h = best[0], best[1], best[2]
        k = best[3] if len(best) == 5 else 1.0
        factor = None  # the chance the camera's σ leaves for the plugin's "right" radius
        if found_by is None:
            cov, conf = self._uncertainty(fit, best, coarse)
        else:  # the covariance from the polished fitness, the confidence from the features' evidence
            cov = self._covariance(fit, best)
            conf = self.features.confidence(found_by)
        if (correction is not None and told is not None and self.polisher is not None
                and self.settings.camera_covariance):
            cov = self._marginal_covariance(told, best, correction)
            if self.calibration.confident_within_m is not None and not self.tracking:
                # a view whose place the camera's σ leaves unsure is not sure, however well it
                # fits (a tracked fix's is judged by the track, which fuses it with the odometry)
                factor = within_probability(cov, self.calibration.confident_within_m)
        if check is not None and check["shift_m"] > self.settings.camera_check_m:
            # the view fits as well or better under a camera a few degrees off the told one,
            # elsewhere: the answer rests on camera.json being exact
            conf = min(conf, 0.5)
        if unverified and self.features is not None and self.features.settings.unverified_confidence is not None:
            # the local features found nothing: the edge answer alone is not trusted beyond this
            conf = min(conf, self.features.settings.unverified_confidence)
        charge = None
        if factor is not None:
            charge = {"factor": float(factor), "confidence": float(conf),
                      "confident": bool(conf >= self.calibration.confident_at)}
            conf = float(conf) * factor
        tilt, roll = self.camera.attitude_deg
        att = None
        if correction is not None:  # the camera the polish estimated with the pose
            k = float(correction[2])
            att = AttitudeCorrection(float(correction[0]), float(correction[1]), k)
            tilt, roll = tilt + att.tilt_deg, roll + att.roll_deg
        overlap = overlap_share(top, self._on_map, similarity_to_map(x, y, h, k))
        if found_by is not None:  # how far the polish moved the features' pose: the told camera's error
            stage = "used"
            evidence = {**found_by.evidence(), "used": True,
                        "polish_shift_m": float(np.hypot(x - found_by.x, y - found_by.y))}
        else:
            stage = "outscored" if outscored else _stage(self.features, unverified, weak)
            evidence = None if weak is None else {**weak.evidence(), "used": False}
        return assemble_result(Hypothesis(float(x), float(y), float(h), float(best[-1]), attitude=att),
                               evaluations=evals, source="search" if found_by is None else "features",
                               n_points=len(view),
                               optimiser=getattr(self.optimiser, "name", ""), timings_ms=_timings(t),
                               second=coarse[1] if len(coarse) > 1 else None, confidence=conf, covariance=cov,
                               extra={"scale": float(k), "altitude_m": float(self.camera.height_m * k),
                                      "tilt_deg": float(tilt), "roll_deg": float(roll), "overlap": overlap,
                                      "fine_stage": stage, "camera_check": check, "fine": evidence,
                                      **({} if charge is None else {"camera_charge": charge})},
                               finish=self.finish, **self._trust())

    def _trust(self) -> dict[str, float]:
        """The calibration's flag threshold and protection radius (k σ of a confident answer's
        position covariance, the map's diagonal for any other)."""
        return {"confident_at": self.calibration.confident_at, "protection_k": self.calibration.protection_k,
                "unbounded_m": self._diagonal}

    def _fit_answer(self, fit: FineFit, view: ViewPoints, level: int, coarse: list[Hypothesis], top: Any,
                    evals: int, t: list[float]) -> tuple[LocateResult, AerialTrace]:
        res = self._fit_result(fit, view, level, coarse, top, evals, t)
        head = HeadingEstimate(float(wrap_deg(fit.heading_deg)), "features")
        return res, AerialTrace(FeaturePixels(np.zeros((0, 2))), TopView(view.xy, view.weight), head, None, None,
                                coarse)

    def _fit_result(self, fit: FineFit, view: ViewPoints, level: int, coarse: list[Hypothesis], top: Any,
                    evals: int, t: list[float]) -> LocateResult:
        """The answer of the local-feature stage: its pose, equation (11) there (on pyramid
        level ``level``, the cell of ``view``), its own confidence and covariance, and its
        evidence (``extra["fine"]``)."""
        k = fit.height_m / self.camera.height_m
        score = OrientedFitness(self.ortho.level(level), view.subsample(self.settings.max_points), heading_deg=None,
                                scale=True)
        value = float(score(np.array([[fit.x, fit.y, fit.heading_deg, k]]))[0])
        cell = self.ortho.cell_m
        cov = np.asarray(fit.covariance, float) + np.diag([(cell / 4) ** 2, (cell / 4) ** 2, 0.01 ** 2])
        conf = self.features.confidence(fit)
        to_map = lambda g: _apply_homography(fit.homography, g)  # noqa: E731
        overlap = overlap_share(top, self.features.map.is_valid, to_map)
        t = t + [time.perf_counter()]
        return assemble_result(Hypothesis(fit.x, fit.y, fit.heading_deg, value), evaluations=evals + 1,
                               source="features", n_points=len(view), optimiser=getattr(self.optimiser, "name", ""),
                               timings_ms=_timings(t), second=coarse[1] if len(coarse) > 1 else None, confidence=conf,
                               covariance=cov, extra={"scale": float(k), "altitude_m": float(fit.height_m),
                                                      "overlap": overlap, "fine_stage": "used",
                                                      "fine": {**fit.evidence(), "used": True}},
                               finish=self.finish, **self._trust())

    def _on_map(self, xy: np.ndarray) -> np.ndarray:
        r = self.ortho.raster
        c = np.floor((xy[:, 0] - r.left) / r.cell_m).astype(np.int64)
        rr = np.floor((r.top - xy[:, 1]) / r.cell_m).astype(np.int64)
        rows, cols = r.shape
        inside = (c >= 0) & (c < cols) & (rr >= 0) & (rr < rows)
        out = np.zeros(len(xy), bool)
        out[inside] = r.valid[rr[inside], c[inside]]
        return out


def outside_m(size: np.ndarray, reach_m: float, extent: np.ndarray) -> float:
    """How far off the map the camera's ground point may lie, metres: 0 while the footprint
    (``size``, its sides at heading 0) is smaller than the map's shorter side, else far enough
    that every placement seeing the map's centre is searched (``reach − side / 2``)."""
    side = float(np.min(extent[:, 1] - extent[:, 0]))
    if float(np.max(size)) < side:
        return 0.0
    return max(0.0, float(reach_m) - side / 2.0)


def _stage(features: Any, ran: bool, weak: FineFit | None) -> str:
    """What the local-feature stage did for an edge answer (``extra["fine_stage"]``): ``off``
    (no stage), ``skipped`` (the coarse scan was confident), ``none`` (it ran and found no pose)
    or ``weak`` (its pose was below its confidence); ``outscored`` (:meth:`AerialMatcher._result`)."""
    if features is None:
        return "off"
    if not ran:
        return "skipped"
    return "none" if weak is None else "weak"


def _fit_hypothesis(fit: FineFit, height_m: float) -> Hypothesis:
    """The local features' pose as a hypothesis of the camera polish: its place, heading and
    the height scale it fitted (told tilt and roll)."""
    return Hypothesis(fit.x, fit.y, fit.heading_deg, 0.0,
                      attitude=AttitudeCorrection(height_scale=fit.height_m / height_m))


def _timings(t: list[float]) -> dict[str, float]:
    """Milliseconds per stage from the marks of :meth:`AerialMatcher.run`: before the coarse
    scan (whole-area features), edges, coarse scan, features around its peaks, fine level."""
    t = list(t) + [t[-1]] * (6 - len(t))
    ms = {"features": (t[1] - t[0]) + (t[4] - t[3]), "extract": t[2] - t[1], "coarse": t[3] - t[2],
          "fine": t[5] - t[4], "ipm": 0.0, "heading": 0.0}
    ms["optimise"] = ms["coarse"] + ms["fine"]
    ms["total"] = t[5] - t[0]
    return {n: 1000.0 * v for n, v in ms.items()}


def _apply_homography(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    p = np.column_stack([np.asarray(g, float), np.ones(len(g))]) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return p[:, :2] / p[:, 2:3]


class _DenseObjective:
    """Adapter: one heading's coarse correlation as an objective with a ``dense()`` path."""

    mode = "nearest"

    def __init__(self, level: LevelMap, view: ViewPoints, heading: float, box, scale: float) -> None:
        self.level, self.view, self.heading, self.box, self.scale = level, view, heading, box, scale
        self.values: np.ndarray | None = None
        self.grid = self  # Exhaustive asks f.grid.cell_to_world

    def cell_to_world(self, cr: np.ndarray) -> np.ndarray:
        cr = np.asarray(cr, float)
        return self.level.cell_centre(cr[:, 0] + self.box[0], cr[:, 1] + self.box[2])

    def box_bounds(self) -> np.ndarray:
        c0, c1, r0, r1 = self.box
        lo = self.level.cell_centre(c0, r0)
        hi = self.level.cell_centre(c1, r1)
        return np.column_stack([lo, hi])

    def dense(self) -> np.ndarray:
        self.values = self.level.dense(self.view, self.heading, self.box, self.scale)
        return self.values.astype(np.float64)

    def __call__(self, X: np.ndarray) -> np.ndarray:  # pragma: no cover - the dense path is used
        return OrientedFitness(self.level, self.view, heading_deg=self.heading)(X)


