"""The matcher: one camera, one map, the pipeline of §3 run on an image.

image → :class:`FeatureExtractor` → :class:`PerspectiveRectifier` → heading →
:class:`~mapmatch.fitness.Fitness` on the :class:`MapSource`'s grid → :class:`Optimiser`
→ :class:`~mapmatch.result.LocateResult`.
"""

from __future__ import annotations

import copy
import inspect
import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Callable

import numpy as np

from ..cache import MapCache
from ..contracts import (CacheableMapSource, Capabilities, FeatureExtractor, FeaturePixels, HeadingEstimate,
                         HeadingEstimator, Levelling, MapSource, MultiResolutionMapSource, Optimiser,
                         PerspectiveRectifier, TopView)
from ..errors import MapmatchError, NoFeaturesError
from ..features import view_extent_m
from ..fitness import AttitudePrior, Coverage, Fitness, Footprint, Penalised
from ..geometry import Camera, angle_diff_deg, finite_heading
from ..grid import MapGrid
from ..heading import GatedHeading
from ..imageio import check_image
from ..polish import padding_cells, tilt_sensitivity_m_per_deg
from ..result import AttitudeCorrection, Hypothesis, LocateResult
from ..search import OptimiseResult, ParticleSwarm, clip_box, heading_lattice, separated_peaks
from ..sensors import attitude_reading as attitude_reading_checked
from ..uncertainty import Calibration, Uncertainty, peak_covariance, protection_radius, within_probability
from ..uncertainty.integrity import Evidence
from .assemble import assemble_result, confidence_of_hypotheses, second_of
from .compassless import candidate_headings, with_twins
from .observation import Look, Observation, Trace, checked_attitude, tilted
from .evidence import gather_evidence, map_points
from .refine import Polished, Refiner, with_position_prior
from .settings import MatchSettings, with_told_sigmas

__all__ = ["Matcher"]


@dataclass
class Matcher:
    """Composes a map source, feature extractor, rectifier, heading estimator and optimiser.

    The map grid is built once, at construction; :meth:`locate` keeps no state between
    calls, so one matcher may serve many threads. With a ``levelling`` estimator
    (:class:`~mapmatch.levelling.LineLevelling`), each frame is rectified with the camera
    tilt and roll that square up its lines, and the polish starts from them. A
    ``tracking_extractor`` (e.g. :class:`~mapmatch.downsampling.Downsampled`) is what
    :meth:`observe` uses for frames whose pose a tracker predicts (``tracking=True``).

    A polished answer's ``extra`` holds ``attitude_deg``, the camera's ``(tilt, roll)`` in
    degrees the answer found (camera.json's plus the polish's correction), ``looks``, the
    looks taken at the frame, and ``looks_spread_m``, how far from the answer (metres) the
    farthest look's best pose lies that ranks within 0.02 of it.
    """

    camera: Camera
    map_source: MapSource
    extractor: FeatureExtractor
    rectifier: PerspectiveRectifier
    heading: HeadingEstimator
    optimiser: Optimiser
    settings: MatchSettings = field(default_factory=MatchSettings)
    finish: Callable[[LocateResult], dict[str, Any]] | None = None
    levelling: Levelling | None = None
    tracking_extractor: FeatureExtractor | None = None
    calibration: Calibration = field(default_factory=Calibration)
    cache: MapCache | None = None

    def __post_init__(self) -> None:
        # a camera.json that states its uncertainty gives the polish its priors, and every
        # polished answer's covariance then carries that uncertainty (_uncertainty)
        told = with_told_sigmas(self.settings, self.camera)
        self._told_sigmas = told is not self.settings
        self.settings = s = told
        polished = s.refine and s.refine_method == "least_squares"
        fine = s.refine_cell_m and isinstance(self.map_source, MultiResolutionMapSource)
        self.grid: MapGrid = self._grid_of(self.map_source, polished and not fine)
        self.fine_grid: MapGrid = self._grid_of(self.map_source.at_resolution(s.refine_cell_m), polished) \
            if fine else self.grid
        self.footprint = (Footprint.of(self.camera, range_m=s.coverage_range_m, spacing_m=s.coverage_spacing_m)
                          if s.coverage_weight > 0 else None)
        self.refiner = Refiner(self.camera, self.grid, self.fine_grid, s)
        ext = self.grid.extent
        self._diagonal = float(np.hypot(ext[0, 1] - ext[0, 0], ext[1, 1] - ext[1, 0]))
        self._mapped = map_points(self.grid)  # what the recall projects into a view
        self.capabilities = Capabilities(search_box=True, seeds=True, position_prior=True, attitude_reading=True,
                                         observe=True, tracking_look=True, carry_attitude=True, polish=s.refine,
                                         polish_alone=s.refine, second_look=True)
        if polished:
            # built now, not on the first call: the polish's distance field (read-only, shared)
            self.fine_grid.distance_padded(padding_cells(self.fine_grid, s.radius_m + 1.5))

    def _grid_of(self, source: MapSource, polished: bool) -> MapGrid:
        """``source``'s grid, from the on-disk cache when the source can be cached (with the
        polish's distance field, when this grid is the one the polish reads)."""
        if self.cache is None or not isinstance(source, CacheableMapSource):
            return source.grid()
        reach = self.settings.radius_m + 1.5
        key = {"source": type(source).__qualname__, **source.cache_key()}
        files = [*source.cache_files(), inspect.getfile(MapGrid)]
        return self.cache.grid(key, source.grid, code=files,
                               distance_pads=(lambda g: [padding_cells(g, reach)]) if polished else None)

    def for_tracking(self, *, heading_gate_deg: float, prior_weight: float | None = None,
                     wide: bool = False) -> "Matcher":
        """A copy for a tracker's predicted frames (the same grids and caches, no rebuild).

        Its heading estimator trusts a line only within ``heading_gate_deg`` of the
        prediction (:class:`~mapmatch.heading.GatedHeading`), and it searches one
        hypothesis with a short polish and no heading sweep: the prediction already is a
        good start. ``prior_weight`` replaces the settings' (None: kept); ``wide`` keeps the
        polish's whole ladder of loss scales instead of the narrowest only.
        """
        view = copy.copy(self)
        view.heading = GatedHeading(self.heading, heading_gate_deg)
        s = self.settings
        view.settings = replace(s, hypotheses=1, small_view_m=None, refine_swarm=None, refine_rounds=4,
                                heading_sweep_deg=0.0,
                                refine_scales_m=s.refine_scales_m if wide else s.refine_scales_m[-1:])
        if prior_weight is not None:
            view.settings = replace(view.settings, prior_weight=float(prior_weight))
        view.refiner = Refiner(self.camera, self.grid, self.fine_grid, view.settings)
        return view

    def locate(self, image: np.ndarray, *, heading_deg: float | None, rng: Any = None,
               attitude_reading: tuple[float, float, float] | None = None) -> LocateResult:
        """Locate the camera in one image; see :meth:`run`."""
        return self.run(image, heading_deg=heading_deg, rng=rng, attitude_reading=attitude_reading)[0]

    def run(
        self,
        image: np.ndarray,
        *,
        heading_deg: float | None,
        rng: Any = None,
        record: bool = False,
        box: np.ndarray | None = None,
        optimiser: Optimiser | None = None,
        seeds: np.ndarray | None = None,
        position_prior: tuple[float, ...] | None = None,
        observed: Observation | None = None,
        second_look: bool = True,
        attitude_reading: tuple[float, float, float] | None = None,
    ) -> tuple[LocateResult, Trace]:
        """Locate the camera in one image and return what each stage produced.

        Parameters
        ----------
        image : ndarray, shape (height, width[, 3])
            The camera image (BGR uint8, or as :func:`~mapmatch.imageio.check_image` accepts).
        heading_deg : float or None, keyword-only
            Compass prior, degrees counter-clockwise from +x; None (no compass): every
            heading the view's lines allow is searched (half a turn of them on a map that is
            its own image under a half turn), and the answer's twins under the map's
            symmetries come back as equal ``hypotheses`` with ``ambiguous`` set
            (:func:`~mapmatch.matcher.compassless.with_twins`).
        rng : seed or Generator, keyword-only
            Randomness of the optimiser.
        record : bool, keyword-only
            Keep the optimiser's per-iteration history in the trace.
        box : ndarray, shape (2, 2), optional, keyword-only
            ``[[xmin, xmax], [ymin, ymax]]`` to search instead of the whole map (tracking:
            a small box around the predicted pose); clipped to the map's search bounds.
        optimiser : Optimiser, optional, keyword-only
            Use this optimiser for this call instead of the matcher's (e.g. a small swarm).
        seeds : ndarray, shape (k, 2), optional, keyword-only
            Positions to start some particles at (optimisers that accept ``x0``).
        position_prior : (x, y, sigma_m) or (x, y, sigma_m, heading_deg, sigma_deg), optional, keyword-only
            A predicted position and its 1-σ (metres), optionally a predicted heading and
            its 1-σ (degrees): the search and the polish maximise the fit minus a Gaussian
            penalty for leaving them (tracking); reported scores stay the plain fit.
        observed : Observation, optional, keyword-only
            The frame as :meth:`observe` saw it (then ``image`` is not looked at again).
        second_look : bool, keyword-only
            Allow the settings' second look (``MatchSettings.retry_below``) on an unsure
            global search; False: one look (a tracker, which keeps its own rivals). A look
            that gets no second look (this, or a ``box``, ``seeds`` or ``position_prior``)
            also polishes from the compass's heading where the line heading lies farther than
            ``refine_prior_heading_deg`` from it.
        attitude_reading : (tilt_deg, roll_deg, sigma_deg), optional, keyword-only
            As in :meth:`observe` (ignored when ``observed`` is given: it has its own).

        Raises
        ------
        ImageError, NoFeaturesError
            On a bad image or one without usable features.
        MapmatchError
            On a bad ``attitude_reading``.
        """
        prior = None if heading_deg is None else finite_heading(heading_deg)
        obs = observed if observed is not None else self.observe(image, attitude_reading=attitude_reading)
        search = {"box": box, "seeds": seeds, "position_prior": position_prior}
        opti = optimiser if optimiser is not None else self.optimiser
        alone = not second_look or any(v is not None for v in search.values())
        if prior is None:  # no compass: every heading the lines allow, over half a turn on a symmetric map
            passes = self._compassless(obs, rng=rng, record=record, optimiser=opti, **search)
            best = max(passes, key=lambda p: p.hyps[0].order)
            prior = float(best.hyps[0].heading_deg)
            passes.remove(best)
            passes.insert(0, best)
        else:
            # a look that gets no second look (a tracker's, a boxed one): its polish also starts
            # from the compass's heading
            passes = [self._pass(obs, obs.top, obs.attitude, prior, rng=rng, record=record, optimiser=opti,
                                 compass_polish=alone, widen_small=not alone, **search)]
        if second_look and self._retry_wanted(passes[0], **search):
            for ring in self._retry_offsets(obs):
                if len(passes) > 1 and self._fits(passes):  # the inner rings found a good fit
                    break
                for offset in ring:
                    try:
                        passes.append(self._second_look(obs, prior, offset, rng=rng, record=record,
                                                        optimiser=opti))
                    except NoFeaturesError:  # re-tilted, the points left the range: the first look stands
                        pass
        searched = None  # the search's own answer, when a start around it polished to a better pose
        if heading_deg is not None and not alone and self.settings.refine_neighbour_m is not None:
            k = max(range(len(passes)), key=lambda i: passes[i].hyps[0].order)
            look, won = self._with_neighbours(passes[k], obs)
            if won:
                searched = self._finish(passes, obs)[0]
            passes[k] = look
        result, trace = self._finish(passes, obs)
        if searched is not None and result.confidence > searched.confidence:
            # the searched rivals do not back a pose the search never reached: no surer than its own
            result = self._capped(result, float(searched.confidence))
        result = self._ridge_checked(result, obs, passes[0].coverage, passes[0].polish)
        result = self._camera_checked(result, obs, passes[0].coverage, passes[0].polish)
        if heading_deg is None:
            result = with_twins(result, self.symmetries)
        return result, trace

    def _ridge_checked(self, result: LocateResult, obs: Observation, coverage: Coverage | None = None,
                       polish: Polished | None = None) -> LocateResult:
        """A confident answer whose held covariance would not put the truth within
        ``confident_within_m`` surely enough to stay confident (``within_held``): polished
        again from that far either way along the covariance's longer axis. A view of one
        straight line holds its pose wherever it starts along the line, as well as at the
        answer: then the confidence is multiplied by that chance (:func:`within_probability`).
        A fit that pulls both starts back has a flat curvature only at the finite
        differences' scale, and keeps its confidence. What the check found is in
        ``extra["ridge_check"]``."""
        cal, s = self.calibration, self.settings
        r = cal.confident_within_m
        if (not cal.within_held or r is None or not result.confident or not s.refine or result.attitude is None
                or result.covariance is None or obs.top.uv is None or self._free_scale > 0):
            return result  # a covariance with the camera's σ in it already bounded the confidence
        cov = np.asarray(result.covariance, float)
        chance = within_probability(cov, r)
        if float(result.confidence) * chance >= cal.confident_from():
            return result
        t0 = time.perf_counter()
        w, v = np.linalg.eigh(0.5 * (cov[:2, :2] + cov[:2, :2].T))
        ax = v[:, int(np.argmax(w))]
        starts = [Hypothesis(float(result.x + k * r * ax[0]), float(result.y + k * r * ax[1]),
                             float(result.heading_deg), -np.inf, rank=-np.inf) for k in (-1.0, 1.0)]
        if coverage is None:
            coverage = self._coverage(obs.top, obs.features, obs.attitude)
        a = result.attitude
        hyps, _, _ = self.refiner.refine_all(obs.top, starts, coverage, None, (a.tilt_deg, a.roll_deg),
                                             refined=len(starts), reading=obs.reading,
                                             fitness=None if polish is None else polish.fitness)
        # a start that stays away and fits as well: the view does not say where along that axis
        stayed = [h for h in hyps if h.polished and math.hypot(h.x - result.x, h.y - result.y) > 0.5 * r
                  and float(h.score) >= float(result.score) - cal.ridge_tolerance]
        check = {"ridge": bool(stayed), "within": float(chance),
                 "shift_m": max(float(math.hypot(h.x - result.x, h.y - result.y)) for h in hyps),
                 "score_drop": float(result.score) - max(float(h.score) for h in hyps)}
        result = replace(result, extra={**result.extra, "ridge_check": check},
                         timings_ms=_refine_ms_added(result.timings_ms, t0))
        if not stayed:
            return result
        return self._capped(result, float(result.confidence) * chance)

    def _camera_checked(self, result: LocateResult, obs: Observation, coverage: Coverage | None = None,
                        polish: Polished | None = None) -> LocateResult:
        """A confident answer polished again with the loose camera priors of
        ``camera_check_sigma``: a camera that is not what camera.json says (tilted or
        mounted otherwise) fits the view clearly better with other angles or another
        height, and the told camera's answer then lies where that error put it. Such an
        answer keeps its pose and loses its confidence (``camera_check_cap``); what the
        check found is in ``extra["camera_check"]``. An answer the check moves farther than
        ``camera_check_shift_m`` without fitting worse, to a camera beyond
        ``camera_check_shift_sigmas`` of the polish's priors, fails it too: it holds only for
        the told camera, and the view prefers one camera.json's σ does not allow (a camera
        the priors allow only corrects the answer). Frames with an attitude reading are
        not checked (their priors are the reading's). ``coverage`` and ``polish``: the negative
        evidence of ``obs``'s top view and attitude, and what a polish of that top view worked
        on, when a look already built them (None: built here)."""
        s = self.settings
        if (s.camera_check_sigma is None or not result.confident or obs.reading is not None
                or not s.refine or result.attitude is None):
            return result
        a = result.attitude
        t0 = time.perf_counter()
        top = obs.top
        if top.uv is None:
            return result
        # only the freed polish's score and camera are wanted: no covariance, no evidence
        start = Hypothesis(float(result.x), float(result.y), float(result.heading_deg), -np.inf, rank=-np.inf)
        if coverage is None:
            coverage = self._coverage(top, obs.features, obs.attitude)
        # the check's polish reads the same pixels as the look's (only its priors and ranges differ)
        hyps, _, _ = self._camera_check_view.refiner.refine_all(
            top, [start], coverage, None, (a.tilt_deg, a.roll_deg),
            fitness=None if polish is None else polish.fitness)
        p = hyps[0]
        timings = _refine_ms_added(result.timings_ms, t0)
        gain = float(p.score) - float(result.score)
        pa = p.attitude if p.attitude is not None else AttitudeCorrection()
        check = {"gain": gain, "shift_m": float(math.hypot(p.x - result.x, p.y - result.y)),
                 "tilt_deg": float(pa.tilt_deg), "roll_deg": float(pa.roll_deg),
                 "height_scale": float(pa.height_scale)}
        extra = {**result.extra, "camera_check": check}
        moved = (s.camera_check_shift_m is not None and gain >= 0 and check["shift_m"] > s.camera_check_shift_m
                 and _beyond(pa, s.attitude_sigma, s.camera_check_shift_sigmas))
        if gain <= s.camera_check_gain and not moved:
            return replace(result, extra=extra, timings_ms=timings)
        return replace(self._capped(result, s.camera_check_cap), extra=extra, timings_ms=timings)

    @property
    def _free_scale(self) -> float:
        """The share of the camera priors' σ a polished answer's covariance frees the camera
        by: the camera's own uncertainty as told (1), or the calibration's share (0: the
        camera held)."""
        return 1.0 if self._told_sigmas else self.calibration.camera_sigma_scale

    @cached_property
    def _camera_check_view(self) -> "Matcher":
        """A copy whose polish frees the camera as ``camera_check_sigma`` says."""
        s = self.settings
        st, sr, sh = s.camera_check_sigma  # type: ignore[misc]
        view = copy.copy(self)
        view.settings = replace(s, attitude_sigma=(st, sr, sh), refine_tilt_deg=min(30.0, 2 * st),
                                refine_roll_deg=min(30.0, 2 * sr), refine_scale=min(0.9, 4 * sh / 3),
                                refine_position_m=max(s.refine_position_m, 1.0), camera_check_sigma=None)
        view.refiner = Refiner(self.camera, self.grid, self.fine_grid, view.settings)
        return view

    @cached_property
    def symmetries(self) -> tuple[Any, ...]:
        """The map's rotations onto itself (:func:`~mapmatch.tracking.map_symmetries`: a soccer
        field's half turn), found once."""
        from ..tracking.symmetry import map_symmetries  # the tracker's module; it imports no matcher

        return map_symmetries(self.grid)

    def _compassless(self, obs: Observation, *, rng: Any, record: bool, optimiser: Optimiser,
                     **search: Any) -> list[Look]:
        """One look per heading the view's lines allow (:func:`candidate_headings`), or a sweep
        of headings over half a turn (a whole one on a map without a half-turn symmetry)."""
        half = any(abs(abs(s.angle_deg) - 180.0) < 1e-6 for s in self.symmetries)
        cands = candidate_headings(self.heading, obs.top, half_turn=half)
        if len(cands) == 0:
            return [self._pass(obs, obs.top, obs.attitude, 0.0, rng=rng, record=record, optimiser=optimiser,
                               sweep_deg=90.0 if half else 180.0, **search)]
        return [self._pass(obs, obs.top, obs.attitude, float(h), rng=rng, record=record, optimiser=optimiser,
                           head=HeadingEstimate(float(h), "hough"), **search) for h in cands]

    def observe(self, image: np.ndarray, *, attitude: tuple[float, float] | None = None,
                tracking: bool = False,
                attitude_reading: tuple[float, float, float] | None = None) -> Observation:
        """Check ``image``, extract its feature pixels and project them to the top view.

        Parameters
        ----------
        image : ndarray, shape (height, width[, 3])
            The camera image.
        attitude : (float, float) or None, keyword-only
            ``(Δtilt, Δroll)`` in degrees to rectify with instead of the levelling's
            estimate (a tracker's last fix: the camera's wobble is slow next to the frame
            rate). None: the matcher's levelling, if it has one.
        tracking : bool, keyword-only
            The pose is predicted (a tracker's frame): extract with ``tracking_extractor``
            when the matcher has one.
        attitude_reading : (tilt_deg, roll_deg, sigma_deg), optional, keyword-only
            The camera's tilt and roll as an attitude sensor measures them (an IMU and the
            head's joint angles), in ``camera.json``'s convention, and the reading's 1-σ
            error, degrees. The frame is rectified with it (instead of ``attitude`` or the
            levelling), and each polish starts there with Gaussian priors of that σ around
            it: a view of one or two lines leaves tilt and distance, roll and heading
            nearly interchangeable, and the reading settles them.

        Raises
        ------
        ImageError, NoFeaturesError
            On a bad image or one without usable features.
        MapmatchError
            On an ``attitude`` that is not two finite numbers of degrees, or a bad
            ``attitude_reading``.
        """
        given = None if attitude is None else checked_attitude(attitude)
        reading = None if attitude_reading is None else self._reading(attitude_reading)
        if reading is not None:
            given = reading[:2]
        t0 = time.perf_counter()
        img = check_image(image, self.camera)
        extractor = self.tracking_extractor if (tracking and self.tracking_extractor is not None) else self.extractor
        feats = self._thinned(extractor.extract(img))
        t1 = time.perf_counter()
        if given is not None:
            attitude = given
            top = self._top_view(feats, tilted(self.camera, given))
        else:
            top = self._top_view(feats, self.camera)
            attitude = (0.0, 0.0)
            if self.levelling is not None:
                attitude = tuple(float(a) for a in self.levelling.estimate(top, self.camera))
                if attitude != (0.0, 0.0):  # the whole frame again, with the levelled camera
                    top = self._top_view(feats, tilted(self.camera, attitude))
        t2 = time.perf_counter()  # "ipm" includes the levelling
        return Observation(feats, top, 1000.0 * (t1 - t0), 1000.0 * (t2 - t1), attitude, reading)

    def _reading(self, attitude_reading: Any) -> tuple[float, float, float]:
        """``(Δtilt, Δroll, σ)`` of an absolute ``(tilt_deg, roll_deg, sigma_deg)`` reading."""
        try:
            t, r, sig = attitude_reading
        except (TypeError, ValueError):
            raise MapmatchError(f"attitude_reading must be (tilt_deg, roll_deg, sigma_deg), "
                                f"got {attitude_reading!r}") from None
        t, r, sig = attitude_reading_checked((t, r), sig)
        return t - self.camera.tilt_deg, r - self.camera.roll_deg, sig

    def polish(
        self,
        image: np.ndarray,
        *,
        pose: tuple[float, float, float],
        attitude: tuple[float, float] | None = None,
        position_prior: tuple[float, ...] | None = None,
        observed: Observation | None = None,
        alone: bool = True,
    ) -> LocateResult:
        """Polish a given pose on one image: no heading estimate, no search (tracking).

        A tracker's odometry prediction already lies in the basin of the true pose, a few
        centimetres off; the polish of :meth:`run` (least squares on the line distances,
        with the frame's attitude) pulls it in by itself, and its score (eq. 11 with the
        negative evidence) tells whether the track still holds.

        Parameters
        ----------
        image : ndarray, shape (height, width[, 3])
            The camera image (not looked at when ``observed`` is given).
        pose : (x, y, heading_deg), keyword-only
            Start of the polish: metres and degrees, map frame.
        attitude : (float, float) or None, keyword-only
            Start ``(Δtilt, Δroll)`` of the polish, degrees (e.g. what this hypothesis's
            last fix found); None: the attitude the frame was rectified with. An
            observation with an attitude reading starts at the reading instead.
        position_prior : tuple, optional, keyword-only
            As in :meth:`run`: the polish pays for leaving the prediction.
        observed : Observation, optional, keyword-only
            The frame as :meth:`observe` saw it.
        alone : bool, keyword-only
            Whether to say how sure the fix would be as a single frame's answer (below);
            False saves that work (about 1 ms with ``alone_camera_sigma_scale``).

        Returns
        -------
        LocateResult
            ``heading_source`` is ``"prior"``; ``evaluations`` counts the polish's poses.
            Where the calibration uses the integrity model, ``extra["confidence_alone"]``
            and ``extra["confident_alone"]`` say how sure the fix would be as a single
            frame's answer, its rival unknown, and (with ``alone_camera_sigma_scale``)
            ``extra["covariance_alone"]`` is its covariance with the camera known to its
            priors alone: what a tracker without odometry reports at most.

        Raises
        ------
        MapmatchError
            When the settings do not refine, ``pose`` is not three finite numbers, or it
            lies farther off the map than the camera sees.
        ImageError, NoFeaturesError
            On a bad image or one without usable features.
        """
        if not self.settings.refine:
            raise MapmatchError("polish needs settings that refine (MatchSettings(refine=True))")
        try:
            start = np.asarray(pose, float) if np.ndim(pose) == 1 else np.full(0, np.nan)
        except (TypeError, ValueError):
            start = np.full(0, np.nan)
        if start.shape != (3,) or not np.isfinite(start).all():
            raise MapmatchError(f"pose must be three finite numbers (x, y, heading_deg), got {pose!r}")
        # a camera farther off the map than it can see sees nothing of it (and far-off
        # numbers would overflow the cell arithmetic)
        reach = self.settings.radius_m + self.settings.refine_position_m + 1.5
        ext = self.grid.extent
        if not (ext[0, 0] - reach <= start[0] <= ext[0, 1] + reach and ext[1, 0] - reach <= start[1] <= ext[1, 1] + reach):
            raise MapmatchError(f"pose ({start[0]:.6g}, {start[1]:.6g}) is farther off the map than the camera sees")
        obs = observed if observed is not None else self.observe(image)
        top = obs.top
        if top.uv is None:
            raise MapmatchError("polish needs a rectifier that keeps the pixels of the top view (TopView.uv)")
        t0 = time.perf_counter()
        coverage = self._coverage(top, obs.features, obs.attitude)
        t1 = time.perf_counter()
        first = obs.attitude if attitude is None else checked_attitude(attitude)
        if obs.reading is not None:
            first = obs.reading[:2]  # a sensor's reading beats last frame's fix
        start_hyp = Hypothesis(float(start[0]), float(start[1]), float(start[2]), -np.inf, rank=-np.inf)
        hyps, evals, fit = self.refiner.refine_all(top, [start_hyp], coverage, position_prior, first,
                                                   reading=obs.reading)
        # a polish starts from a pose the caller (a tracker) already trusts and checks by its
        # own gate: judged by the calibration's confidence model, not the global integrity test
        unc = self._uncertainty(top, hyps, fit, features=obs.features, integrity=False)
        ms = {"heading": 0.0, "optimise": 1000.0 * (t1 - t0), "refine": 1000.0 * (time.perf_counter() - t1)}
        extent = view_extent_m(top)
        result = self._result(hyps, evals, "prior", len(top.points), obs, ms, unc, extent_m=extent)
        extra = dict(result.extra)
        verdict = self._alone(unc, extent) if alone else None
        if verdict is not None:
            extra["confidence_alone"], extra["confident_alone"] = verdict
            scale = self.calibration.alone_camera_sigma_scale
            prior = self._camera_free_covariance(top, hyps[0], fit, scale, from_view=False) if scale > 0 else None
            if prior is not None:
                extra["covariance_alone"] = prior if unc.focal is None else prior + unc.focal
        return replace(result, extra=extra)

    def _alone(self, unc: Uncertainty, extent_m: float) -> tuple[float, bool] | None:
        """How sure a polished fix would be as a single frame's answer whose rival is
        unknown: ``(confidence, confident)``, the integrity model's verdict on its evidence,
        capped as a global answer of so small a view would be; None when the calibration
        does not use the integrity model."""
        cal = self.calibration
        if not cal.use_integrity or unc.evidence is None or not unc.found:
            return None
        conf = self._integrity_confidence(unc.evidence, extent_m)
        return float(conf), bool(conf >= cal.confident_from())

    def _integrity_confidence(self, ev: Evidence, extent_m: float | None) -> float:
        """The integrity model's confidence in evidence ``ev``, at most ``small_view_confidence``
        for a view spanning under ``min_view_extent_m`` (``extent_m`` None: not capped)."""
        cal = self.calibration
        conf = cal.integrity.confidence(ev)
        if cal.min_view_extent_m is not None and extent_m is not None and extent_m < cal.min_view_extent_m:
            conf = min(conf, cal.small_view_confidence)
        return conf

    # ------------------------------------------------------------ stages
    def _thinned(self, feats: FeaturePixels) -> FeaturePixels:
        """The feature pixels on every ``pixel_stride``-th image diagonal."""
        k = self.settings.pixel_stride
        if k == 1:
            return feats
        uv = np.asarray(feats.uv, float).reshape(-1, 2)
        on = (np.rint(uv[:, 0]).astype(np.int64) + np.rint(uv[:, 1]).astype(np.int64)) % k == 0
        return replace(feats, uv=uv[on])

    def _top_view(self, feats: FeaturePixels, camera: Camera) -> TopView:
        top = self.rectifier.rectify(feats, camera)
        pts = top.points
        if len(pts) == 0:
            raise NoFeaturesError("no feature pixel projects onto the ground within range")
        cap = self.settings.max_points
        if cap is not None and len(pts) > cap:
            keep = np.linspace(0, len(pts) - 1, cap).astype(np.int64)  # even, deterministic
            top = TopView(pts[keep], None if top.weights is None else top.weights[keep],
                          None if top.uv is None else top.uv[keep])
        return top

    def _headings(self, head: HeadingEstimate, prior: float, sweep_deg: float | None = None) -> np.ndarray:
        s = self.settings
        sweep = s.heading_sweep_deg if sweep_deg is None else sweep_deg
        if head.source != "prior" or sweep <= 0:
            return np.array([head.heading_deg])
        return heading_lattice(prior, sweep, s.heading_step_deg)

    def _pass(self, obs: Observation, top: TopView, attitude: tuple[float, float], prior: float, *, rng: Any,
              record: bool, optimiser: Optimiser, box: np.ndarray | None = None, seeds: np.ndarray | None = None,
              position_prior: tuple[float, ...] | None = None, hypotheses: int | None = None,
              ipm_ms: float = 0.0, head: HeadingEstimate | None = None, sweep_deg: float | None = None,
              compass_polish: bool = False, widen_small: bool = False) -> Look:
        """One look at the frame: heading (``head``, when the caller has it), global search and
        polish of ``top`` (rectified with ``attitude``); a heading from no line is swept over
        ``± sweep_deg`` (default: the settings'). ``compass_polish``: a hypothesis whose line
        heading lies farther than ``refine_prior_heading_deg`` from ``prior`` is also polished
        from ``prior`` (a look that gets no second look). ``widen_small``: a view spanning under
        ``small_view_m`` is searched by the ``small_view_swarm`` and polishes ``small_view_hypotheses``
        peaks (a look that may get a second look; a tracker keeps its own rivals)."""
        t = [time.perf_counter()]
        s = self.settings
        small = widen_small and s.small_view_m is not None and view_extent_m(top) < s.small_view_m
        if small and s.small_view_swarm is not None:
            optimiser = _resized(optimiser, s.small_view_swarm)
        head = self.heading.estimate(top, prior) if head is None else head
        headings = self._headings(head, prior, sweep_deg)
        t.append(time.perf_counter())
        fit, opt, coverage = self._global(top, headings, rng, record, box, optimiser, seeds, position_prior,
                                          features=obs.features, attitude=attitude)
        if hypotheses is None and small:
            hypotheses = s.small_view_hypotheses
        hyps = self._hypotheses(opt, head.heading_deg, hypotheses)
        compass_polish = compass_polish and head.source != "prior"  # a swept heading started at the prior
        evals = opt.evaluations
        t.append(time.perf_counter())
        polish = None
        if self.settings.refine:
            refined = None if hypotheses is None else hypotheses + 1
            hyps, extra, polish = self.refiner.refine_all(top, hyps, coverage, position_prior, attitude,
                                                          refined=refined, reading=obs.reading,
                                                          heading_prior=prior if compass_polish else None)
            evals += extra
        t.append(time.perf_counter())
        ms = {"ipm": ipm_ms, "heading": 1000.0 * (t[1] - t[0]), "optimise": 1000.0 * (t[2] - t[1]),
              "refine": 1000.0 * (t[3] - t[2])}
        source = head.source if len(headings) == 1 else "search"
        return Look(hyps, evals, polish, source, ms, Trace(obs.features, top, head, fit, opt), self._bounds(box),
                    len(headings), coverage)

    def _with_neighbours(self, look: Look, obs: Observation) -> tuple[Look, bool]:
        """``look`` (that of the best polished pose of all looks) with the polished poses, from
        ``refine_neighbour_m`` ahead of, behind, left and right of its best (at its heading and
        attitude), that beat it by ``refine_neighbour_gain`` and rank above it, among its
        polished hypotheses by rank; and whether one did. Only for a view of ``small_view_m``
        or more whose best scores under ``refine_neighbour_below``: the swarm's best peak may
        be a junction of the same shape as the true one a metre away, whose narrower peak it
        never sampled."""
        s, best, top = self.settings, look.hyps[0], look.trace.top
        if (not best.polished or best.attitude is None or look.polish is None or top is None
                or best.score >= s.refine_neighbour_below
                or (s.small_view_m is not None and view_extent_m(top) < s.small_view_m)):
            return look, False
        t0 = time.perf_counter()
        d, h = float(s.refine_neighbour_m), math.radians(best.heading_deg)  # type: ignore[arg-type]
        ahead, left = (math.cos(h), math.sin(h)), (-math.sin(h), math.cos(h))
        starts = [Hypothesis(best.x + k * d * u[0], best.y + k * d * u[1], best.heading_deg, -np.inf, rank=-np.inf)
                  for u in (ahead, left) for k in (1.0, -1.0)]
        near, evals, _ = self.refiner.refine_all(top, starts, look.coverage, None,
                                                 (best.attitude.tilt_deg, best.attitude.roll_deg),
                                                 refined=len(starts), reading=obs.reading,
                                                 fitness=look.polish.fitness)
        near = [q for q in near if q.score > best.score + s.refine_neighbour_gain and q.order > best.order]
        hyps = sorted([q for q in look.hyps if q.polished] + near, key=lambda q: -q.order)
        ms = {**look.ms, "refine": look.ms.get("refine", 0.0) + 1000.0 * (time.perf_counter() - t0)}
        return (replace(look, hyps=hyps + [q for q in look.hyps if not q.polished], evals=look.evals + evals, ms=ms),
                bool(near))

    def _retry_wanted(self, first: Look, *, box: np.ndarray | None, seeds: np.ndarray | None,
                      position_prior: tuple[float, ...] | None) -> bool:
        """A second look is for a global search (no box, seeds or prior) that is not sure, or
        whose best polished score is below ``retry_score_below`` (its hypotheses may agree on
        one place whatever the camera's attitude)."""
        s = self.settings
        if s.retry_below is None or box is not None or seeds is not None or position_prior is not None:
            return False
        best = first.hyps[0]
        if s.retry_score_below is not None and best.polished and best.score < s.retry_score_below:
            return True
        return self._confidence(first.hyps) < s.retry_below

    def _fits(self, passes: list[Look]) -> bool:
        """Whether some look's best polished pose scores ``retry_score_below`` or more."""
        at = self.settings.retry_score_below
        return at is not None and any(p.hyps[0].polished and p.hyps[0].score >= at for p in passes)

    def _retry_offsets(self, obs: Observation) -> list[list[tuple[float, float]]]:
        """The ``(Δtilt, Δroll)`` each second look adds to the frame's attitude, degrees, ring
        by ring (inner first).

        ``retry_attitude_deg``; or with ``retry_attitude_lattice_deg`` those that take it to
        the attitudes of a lattice of that spacing around camera.json's (where the polish's
        prior is centred; ``retry_attitude_rings`` rings), but for one within half a step of
        the frame's own attitude (the first look's: a levelling misled by a few far lines is
        no centre). With an attitude reading the lattice's one ring surrounds the reading
        instead, at most two of its σ apart (the polish's prior is the reading's).
        """
        s = self.settings
        step = s.retry_attitude_lattice_deg
        if step is None:
            return [[tuple(s.retry_attitude_deg)]]
        if obs.reading is not None:
            d = min(step, 2.0 * obs.reading[2])
            return [[(a * d, b * d) for a in (0, 1, -1) for b in (0, 1, -1) if (a, b) != (0, 0)]]
        t0, r0 = obs.attitude
        rings: list[list[tuple[float, float]]] = [[] for _ in range(s.retry_attitude_rings)]
        ks = [0] + [j for k in range(1, s.retry_attitude_rings + 1) for j in (k, -k)]
        for a in ks:
            for b in ks:
                t, r = a * step, b * step
                if max(abs(t - t0), abs(r - r0)) >= 0.5 * step:
                    rings[max(abs(a), abs(b), 1) - 1].append((t - t0, r - r0))  # camera.json's: the inner
        return [ring for ring in rings if ring]

    def _second_look(self, obs: Observation, prior: float, offset: tuple[float, float], *, rng: Any,
                     record: bool, optimiser: Optimiser) -> Look:
        """The frame rectified with ``offset`` (Δtilt, Δroll; degrees) more, searched by a small swarm."""
        s = self.settings
        att = (obs.attitude[0] + offset[0], obs.attitude[1] + offset[1])
        t0 = time.perf_counter()
        top = self._top_view(obs.features, tilted(self.camera, att))
        ipm = 1000.0 * (time.perf_counter() - t0)
        return self._pass(obs, top, att, prior, rng=rng, record=record, optimiser=_resized(optimiser, s.retry_swarm),
                          hypotheses=s.retry_hypotheses, ipm_ms=ipm)

    def _finish(self, passes: list[Look], obs: Observation) -> tuple[LocateResult, Trace]:
        """The best polished pose of all looks, with every look's hypotheses as its rivals
        (the trace is the first look's: the search of the paper)."""
        if len(passes) == 1:
            hyps, win = passes[0].hyps, passes[0]
        else:
            polished = sorted((h for p in passes for h in p.hyps if h.polished), key=lambda h: -h.order)
            rest = [h for p in passes for h in p.hyps if not h.polished]
            hyps = polished + rest if polished else sorted(rest, key=lambda h: -h.order)
            win = next(p for p in passes if any(h is hyps[0] for h in p.hyps))
        t0 = time.perf_counter()
        extent = view_extent_m(obs.top)
        unc = self._uncertainty(win.trace.top, hyps, win.polish, search=win.trace.fitness, bounds=win.bounds,
                                headings=win.headings, features=obs.features, extent_m=extent)
        ms = {k: sum(p.ms[k] for p in passes) for k in passes[0].ms}
        ms["refine"] += 1000.0 * (time.perf_counter() - t0)
        result = self._result(hyps, sum(p.evals for p in passes), win.source, win.trace.fitness.n_points, obs, ms, unc,
                              extent_m=extent)
        if result.attitude is not None:  # the camera's attitude the answer found, absolute, for users
            a, cam = result.attitude, self.camera
            spread = _spread_m(passes, hyps[0])
            result = replace(result, extra={**result.extra, "attitude_deg": (float(cam.tilt_deg + a.tilt_deg),
                                                                              float(cam.roll_deg + a.roll_deg)),
                                            "looks": len(passes), "looks_spread_m": spread})
            cal = self.calibration
            if cal.max_looks_spread_m is not None and spread > cal.max_looks_spread_m and result.found:
                result = self._capped(result, cal.spread_confidence)
        return result, passes[0].trace

    def _capped(self, result: LocateResult, cap: float) -> LocateResult:
        """``result`` at most ``cap`` confident: its flag and protection radius follow."""
        cal = self.calibration
        conf = min(float(result.confidence), cap)
        confident = bool(conf >= cal.confident_from())
        radius = protection_radius(result.covariance, confident=confident, k=cal.protection_k,
                                   unbounded_m=self._diagonal, systematic=result.extra.get("focal_covariance"))
        return replace(result, confidence=conf, confident=confident, protection_radius_m=radius)

    def _global(self, top: TopView, headings: np.ndarray, rng: Any, record: bool, box: np.ndarray | None,
                optimiser: Optimiser, seeds: np.ndarray | None, position_prior: tuple[float, ...] | None,
                *, features: FeaturePixels | None = None, attitude: tuple[float, float] = (0.0, 0.0)):
        s = self.settings
        weights = top.weights
        if s.attitude_tolerance_m:
            sens = tilt_sensitivity_m_per_deg(top.points, self.camera.height_m)
            weights = 1.0 / (1.0 + (sens / s.attitude_tolerance_m) ** 2)
        fit = Fitness(self.grid, top.points, heading_deg=headings if len(headings) > 1 else float(headings[0]),
                      mode=s.mode if len(headings) == 1 else "nearest", radius_m=s.radius_m,
                      point_weights=weights, max_cells=s.max_cells)
        if s.coarse_max_d:
            fit.coarse = fit.on(self.grid.reweighted(max_d=s.coarse_max_d))
        coverage = self._coverage(top, features, attitude, pad=getattr(fit, "pad", None))
        if coverage is not None:
            fit = Penalised(fit, coverage, s.coverage_weight, float(headings[0]) if len(headings) == 1 else None)
        if position_prior is not None:
            fit = with_position_prior(fit, position_prior, s.prior_weight)
        bounds = self._bounds(box)
        steps = [self.grid.cell_m, self.grid.cell_m]
        if len(headings) > 1:
            bounds = np.vstack([bounds, [headings.min(), headings.max()]])
            steps.append(self.settings.heading_step_deg)
        kw: dict[str, Any] = {}
        if seeds is not None:
            x0 = np.atleast_2d(np.asarray(seeds, float))
            if len(headings) > 1:
                x0 = np.column_stack([x0[:, :2], np.full(len(x0), float(np.mean(headings)))])
            kw["x0"] = x0[:, : len(bounds)]
        opt = optimiser.maximise(fit, bounds, rng=rng, steps=np.array(steps), record=record, **kw)
        return fit, opt, coverage

    def _coverage(self, top: TopView, features: FeaturePixels | None, attitude: tuple[float, float], *,
                  pad: int | None = None) -> Coverage | None:
        """The frame's negative evidence (None when the settings give it no weight).

        The footprint is laid out as the camera levelled by ``attitude`` sees it, in the
        frame of the top view ``top`` (rectified with that attitude); full poses of the
        polish re-project it through their own attitude.
        """
        if self.footprint is None or self.settings.coverage_weight <= 0:
            return None
        foot = self.footprint.seen_by(tilted(self.camera, attitude))
        seen = foot.visible(None) if features is None else foot.visible(features.visible, scale=features.scale)
        return Coverage(self.grid, foot, top.points, pad=pad, visible=seen, camera=self.camera)

    def _bounds(self, box: np.ndarray | None) -> np.ndarray:
        return self.grid.search_bounds if box is None else clip_box(box, self.grid.search_bounds)

    def _hypotheses(self, opt: OptimiseResult, heading: float, k: int | None = None) -> list[Hypothesis]:
        """The best pose and the next-best separated peaks of the global search."""
        best = np.array([opt.x[0], opt.x[1], opt.x[2] if len(opt.x) > 2 else heading, opt.value])
        first = Hypothesis(float(best[0]), float(best[1]), float(best[2]), float(best[3]), rank=float(best[3]))
        if opt.samples is None:
            return [first]
        X, f = opt.samples
        h = X[:, 2] if X.shape[1] > 2 else np.full(len(X), heading)
        rows = np.column_stack([X[:, 0], X[:, 1], h, f])
        s = self.settings
        sep = s.separation_m if s.hypothesis_separation_m is None else s.hypothesis_separation_m
        peaks = separated_peaks(rows, best, s.hypotheses if k is None else k, sep)
        return [first] + [Hypothesis(float(r[0]), float(r[1]), float(r[2]), float(r[3]), rank=float(r[3]))
                          for r in peaks]

    def _uncertainty(self, top: TopView, hyps: list[Hypothesis], polish: Polished | None, *, search: Any = None,
                     bounds: np.ndarray | None = None, headings: int = 1,
                     features: FeaturePixels | None = None, integrity: bool = True,
                     extent_m: float | None = None) -> Uncertainty:
        """Covariance from the curvature of the polish objective (or a sub-cell eq. 11); the
        evidence behind the answer, and the confidence the calibration gives it (with
        ``integrity`` False, the calibration's confidence model, and always found), capped
        for a view spanning ``extent_m`` (:func:`~mapmatch.features.view_extent_m`) under the
        calibration's ``min_view_extent_m`` (not found under its ``found_extent_m``)."""
        best = hyps[0]
        if polish is not None and best.polished:
            a = best.attitude
            f, n = polish.objective, min(len(top.points), self.settings.refine_points)
            pose = np.array([best.x, best.y, best.heading_deg, a.tilt_deg, a.roll_deg, a.height_scale])
        else:
            f = Fitness(self.grid, top.points, heading_deg=None, mode="linear", radius_m=self.settings.radius_m)
            pose, n = np.array([best.x, best.y, best.heading_deg], float), f.n_points
        cal = self.calibration
        cov = None
        if polish is not None and best.polished and self._free_scale > 0:
            cov = self._camera_free_covariance(top, best, polish, self._free_scale)
        marginal = cov is not None
        if cov is None:
            cov = peak_covariance(f, pose, n_points=n, kappa=cal.kappa)
        ev = gather_evidence(hyps, separation_m=self.settings.separation_m, model=cal.integrity, grid=self.grid,
                             points=top.points, polished=polish, search=search, bounds=bounds, headings=headings,
                             camera=self.camera, features=features, mapped=self._mapped)
        held = 1.0
        if not marginal and integrity:
            held = cal.held_factor(ev.attitude_sigmas)
            cov = cov * held
        focal = self._focal_covariance(polish, best)
        if focal is not None:
            cov = cov + focal
        if cal.use_integrity and integrity:
            found = cal.found(ev, extent_m=extent_m)
            conf, at = self._integrity_confidence(ev, extent_m), cal.confident_from()
        else:
            found, conf, at = True, self._confidence(hyps), cal.confident_from(integrity=False)
        if marginal and cal.confident_within_m is not None:
            # a view that the camera's uncertainty leaves unsure is not sure, however well it fits
            conf = float(conf) * within_probability(cov, cal.confident_within_m)
        return Uncertainty(cov, conf, conf >= at, found=found, evidence=ev, confident_at=at, held_factor=held,
                           focal=focal)

    def _focal_covariance(self, polish: Polished | None, best: Hypothesis) -> np.ndarray | None:
        """The covariance (3, 3) a focal length known to camera.json's ``focal_sigma_px``
        adds to ``best``'s: ``½ (Δ₊Δ₊ᵀ + Δ₋Δ₋ᵀ)`` with ``Δ±`` how far the least-squares
        polish from ``best`` ends at ``fx ± σ`` from where it ends at ``fx``
        (:meth:`~mapmatch.matcher.refine.Refiner.refocused`). None without a stated σ or a
        polish."""
        sigma = self.camera.focal_sigma_px
        if not sigma or polish is None or not best.polished:
            return None
        k = sigma / self.camera.fx
        at, up, down = self.refiner.refocused(polish, best, (1.0, 1.0 + k, 1.0 - k))
        D = np.array([[p[0] - at[0], p[1] - at[1], float(angle_diff_deg(p[2], at[2]))] for p in (up, down)])
        return 0.5 * D.T @ D

    def _camera_free_covariance(self, top: TopView, best: Hypothesis, polish: Polished | None,
                                scale: float, *, from_view: bool = True) -> np.ndarray | None:
        """The polished ``best``'s covariance with the camera's corrections (Δtilt, Δroll,
        height scale) marginalised under the polish's priors' σ times ``scale``: the fit's own
        curvature over the full pose, the prior entering as its σ (``from_view`` False: the
        prior alone bounding the camera, :func:`~mapmatch.uncertainty.marginal_covariance`).
        None without a polish."""
        if scale <= 0 or polish is None or not best.polished or best.attitude is None:
            return None
        a = best.attitude
        f = polish.objective.objective if isinstance(polish.objective, AttitudePrior) else polish.objective
        pose = np.array([best.x, best.y, best.heading_deg, a.tilt_deg, a.roll_deg, a.height_scale])
        n = min(len(top.points), self.settings.refine_points)
        sig = polish.sigma
        nuisance = [(3, 0.25, sig[0] * scale), (4, 0.25, sig[1] * scale), (5, 0.005, sig[2] * scale)]
        return peak_covariance(f, pose, n_points=n, kappa=self.calibration.kappa, nuisance=nuisance,
                               camera_from_view=from_view)

    def _confidence(self, hyps: list[Hypothesis]) -> float:
        """Confidence of the best hypothesis against the best separated rival."""
        return confidence_of_hypotheses(hyps, self.settings.separation_m, self.calibration.confidence)

    def _result(self, hyps: list[Hypothesis], evals: int, source: str, n_points: int, obs: Observation,
                ms: dict[str, float], unc: Uncertainty, *, extent_m: float) -> LocateResult:
        # milliseconds; the observation's stages as measured when it was made, plus a
        # second look's re-projection
        timings = {"extract": obs.extract_ms, "ipm": obs.ipm_ms + ms.get("ipm", 0.0), "heading": ms["heading"],
                   "optimise": ms["optimise"], "refine": ms["refine"]}
        timings["total"] = sum(timings.values())
        return assemble_result(hyps[0], evaluations=evals, source=source, n_points=n_points,
                               optimiser=getattr(self.optimiser, "name", ""), timings_ms=timings,
                               extra={"view_extent_m": float(extent_m),
                                      **({} if unc.held_factor == 1.0 else {"held_factor": float(unc.held_factor)}),
                                      **({} if unc.focal is None else {"focal_covariance": unc.focal})},
                               second=second_of(hyps, self.settings.separation_m), confidence=unc.confidence,
                               covariance=unc.covariance, finish=self.finish, found=unc.found,
                               evidence=unc.evidence, confident_at=unc.confident_at,
                               protection_k=self.calibration.protection_k, unbounded_m=self._diagonal,
                               systematic=unc.focal)


# a look whose best polished pose ranks within this of the answer's fits as well (eq. 11 units)
_AS_WELL = 0.02


def _spread_m(passes: list[Look], best: Hypothesis) -> float:
    """How far from ``best`` the farthest look's best polished pose lies that ranks within
    ``_AS_WELL`` of it, metres (0 for one look): looks at other attitudes that fit as well
    elsewhere say the view trades the camera's attitude for its place."""
    far = [math.hypot(p.hyps[0].x - best.x, p.hyps[0].y - best.y) for p in passes
           if p.hyps[0].polished and p.hyps[0].order >= best.order - _AS_WELL]
    return float(max(far, default=0.0))


def _refine_ms_added(timings: dict[str, float], t0: float) -> dict[str, float]:
    """``timings`` with the time since ``t0`` (``time.perf_counter``) added to ``refine`` and
    ``total``: a check after the polish is part of the polish stage's time."""
    ms = 1000.0 * (time.perf_counter() - t0)
    return {**timings, "refine": timings.get("refine", 0.0) + ms, "total": timings.get("total", 0.0) + ms}


def _resized(optimiser: Optimiser, swarm: tuple[int, int]) -> Optimiser:
    """``optimiser`` with ``swarm`` (particles, iterations) when it is a swarm (its coarse
    rounds scaled alike); any other optimiser as it is."""
    if not isinstance(optimiser, ParticleSwarm):
        return optimiser
    n, k = int(swarm[0]), int(swarm[1])
    return replace(optimiser, particles=n, iterations=k,
                   coarse_iterations=optimiser.coarse_iterations * k // optimiser.iterations)


def _beyond(a: AttitudeCorrection, sigma: tuple[float, float, float], k: float) -> bool:
    """Whether the correction ``a`` lies more than ``k`` σ from camera.json's in Δtilt, Δroll
    or height scale (``sigma``: degrees, degrees, scale)."""
    return (abs(a.tilt_deg) > k * sigma[0] or abs(a.roll_deg) > k * sigma[1]
            or abs(a.height_scale - 1.0) > k * sigma[2])
