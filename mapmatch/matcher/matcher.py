"""The matcher: one camera, one map, the pipeline of §3 run on an image.

image → :class:`FeatureExtractor` → :class:`PerspectiveRectifier` → heading →
:class:`~mapmatch.fitness.Fitness` on the :class:`MapSource`'s grid → :class:`Optimiser`
→ :class:`~mapmatch.result.LocateResult`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from ..contracts import FeatureExtractor, FeaturePixels, HeadingEstimate, MapSource, Optimiser, PerspectiveRectifier, TopView
from ..errors import MapmatchError, NoFeaturesError
from ..fitness import AttitudePrior, Coverage, Fitness, Footprint, Penalised, PositionPrior
from ..geometry import Camera, finite_heading, wrap_deg
from ..grid import MapGrid
from ..imageio import check_image
from ..polish import AttitudeFitness, padding_cells, refine_least_squares, tilt_sensitivity_m_per_deg
from ..result import Hypothesis, LocateResult
from ..search import OptimiseResult, ParticleSwarm, pattern_search
from ..sensors import attitude_reading as attitude_reading_checked
from ..uncertainty import Uncertainty, confidence_of, peak_covariance

__all__ = ["MatchSettings", "Matcher", "Observation", "Trace"]


@dataclass(frozen=True)
class MatchSettings:
    """How the matcher searches (the defaults are the paper's method).

    Parameters
    ----------
    mode : {"nearest", "linear"}
        Fitness of the global search: the paper's cell-rounded ``p`` or sub-cell ``w``.
    radius_m : float
        Feature points farther than this from the camera are ignored (paper: 4.5 m).
    max_points : int or None
        Evenly subsample the top view to at most this many points (speed; None = all).
    pixel_stride : int
        Keep the feature pixels on every ``k``-th image diagonal (``(u + v) mod k = 0``)
        before the inverse perspective map: a line's cells are still hit, at 1/k of the
        cost of every per-point stage (1: all pixels, the paper).
    max_cells : int or None
        The global search reads at most this many cells of its search matrix ``p``
        (evenly thinned: an evaluation costs one read per cell; None = all, the paper).
    heading_sweep_deg : float
        When no line gives the heading, search headings within ± this of the prior
        (0: trust the prior, as the paper does).
    heading_step_deg : float
        Spacing of the swept headings.
    attitude_tolerance_m : float or None
        Weight the global search's points by ``1 / (1 + (s / tol)²)``, with ``s`` the
        ground displacement per degree of tilt error, so that far points (which an
        unannounced tilt moves most) count less. None: all points weigh the same (paper).
    hypotheses : int
        How many separated peaks of the global search go on to the polish.
    refine : bool
        Polish each hypothesis by a pattern search over (x, y, heading, Δtilt, Δroll,
        height scale) on the sub-cell fitness of the re-projected pixels.
    refine_heading_deg, refine_tilt_deg, refine_roll_deg, refine_scale : float
        Ranges of that polish (±).
    refine_rounds : int
        Pattern-search rounds of the polish.
    refine_position_m : float
        Position range of the polish (±, metres).
    refine_swarm : (int, int) or None
        If set, ``(particles, iterations)`` of a local swarm run before the pattern search.
    refine_points : int
        Pixels used by the polish (evenly subsampled).
    separation_m : float
        The reported second-best hypothesis is at least this far from the best (and so
        are the polished hypotheses, unless ``hypothesis_separation_m`` is set).
    hypothesis_separation_m : float or None
        Polished hypotheses are at least this far apart: closer than ``separation_m``, a
        second start near the swarm's best covers a true peak it just missed.
    coverage_weight : float
        λ of the negative evidence (:mod:`mapmatch.coverage`): subtract λ × the share of
        map features within ``coverage_range_m`` that the pose predicts but the frame
        lacks (0: off, the paper).
    coverage_range_m, coverage_spacing_m : float
        Reach and lattice spacing of the footprint samples, metres.
    coarse_max_d : float or None
        Offer optimisers a smoother objective (eq. 8 with this ``max_d``, in cells) as
        ``fitness.coarse`` for graduated optimisation (None: none).
    refine_cell_m : float or None
        Cell size of the map used by the polish, when the map source can rasterise at
        another resolution (``at_resolution``): finer cells resolve the paint's true
        width. None: the global search's grid.
    refine_tolerance_m : float or None
        Like ``attitude_tolerance_m``, for the polish's points.
    refine_method : {"pattern", "least_squares"}
        The polish's last stage: a compass pattern search on eq. (11), or robust
        Gauss–Newton on the points' distances to the lines
        (:func:`~mapmatch.attitude.refine_least_squares`), then scored by eq. (11).
    refine_scales_m : tuple of float
        Scales of the least-squares polish's robust loss, metres, widest first.
    prior_weight : float
        Weight of a call's ``position_prior`` (:class:`~mapmatch.prior.PositionPrior`):
        a 1-σ offset from it costs half this (eq. 11 units).
    refine_drop : float
        Least-squares polish: after each loss scale, hypotheses scoring more than this
        below the best are not polished further (inf: all are).
    retry_below : float or None
        A global search whose confidence is below this gets a second look: the frame
        rectified with ``retry_attitude_deg`` added to its levelled attitude, searched by
        a small swarm (``retry_swarm``) and polished (``retry_hypotheses``); the better
        polished pose wins. The levelling needs lines at right angles; a view of one near
        line and far, unsquared lines leaves an unannounced tilt that stretches the top
        view. None: never (the paper).
    retry_attitude_deg : (float, float)
        ``(Δtilt, Δroll)`` degrees of the second look, added to the levelled attitude.
    retry_swarm : (int, int)
        ``(particles, iterations)`` of the second look's swarm (a
        :class:`~mapmatch.optimisers.ParticleSwarm` matcher optimiser is resized; any other
        optimiser runs as it is).
    retry_hypotheses : int
        Separated peaks of the second look polished besides its best.
    attitude_sigma : (float, float, float)
        1-σ priors of the polish's Δtilt (°), Δroll (°) and height scale around the
        nominal camera (the least-squares polish's Gaussian priors).
    attitude_weight : float
        Polished poses are ranked, and the confidence is computed, by their score less
        ``attitude_weight · ½ Σ (correction / σ)²`` (eq. 11 units;
        :class:`~mapmatch.prior.AttitudePrior`): maxima a posteriori of the camera's
        wobble, where a view of two far lines leaves the attitude free to slide. Reported
        scores stay eq. (11) with the negative evidence. 0: eq. (11) alone.
    """

    mode: str = "nearest"
    radius_m: float = 4.5
    max_points: int | None = None
    pixel_stride: int = 1
    max_cells: int | None = None
    heading_sweep_deg: float = 0.0
    heading_step_deg: float = 2.0
    attitude_tolerance_m: float | None = None
    hypotheses: int = 1
    refine: bool = False
    refine_heading_deg: float = 4.0
    refine_tilt_deg: float = 3.0
    refine_roll_deg: float = 3.0
    refine_scale: float = 0.06
    refine_rounds: int = 14
    refine_points: int = 400
    refine_position_m: float = 0.6
    refine_swarm: tuple[int, int] | None = None
    separation_m: float = 1.0
    hypothesis_separation_m: float | None = None
    coverage_weight: float = 0.0
    coverage_range_m: float = 3.5
    coverage_spacing_m: float = 0.1
    coarse_max_d: float | None = None
    refine_cell_m: float | None = None
    refine_tolerance_m: float | None = None
    refine_method: str = "pattern"
    refine_scales_m: tuple[float, ...] = (0.04,)
    prior_weight: float = 0.05
    refine_drop: float = float("inf")
    retry_below: float | None = None
    retry_attitude_deg: tuple[float, float] = (1.5, 0.0)
    retry_swarm: tuple[int, int] = (25, 12)
    retry_hypotheses: int = 0
    attitude_sigma: tuple[float, float, float] = (1.5, 1.5, 0.03)
    attitude_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.refine_method not in ("pattern", "least_squares"):
            raise MapmatchError(f"refine_method must be 'pattern' or 'least_squares', got {self.refine_method!r}")
        scales = tuple(self.refine_scales_m)
        if not scales or not all(np.isfinite(v) and v > 0 for v in scales):
            raise MapmatchError(f"refine_scales_m must be positive metres, got {self.refine_scales_m!r}")
        if not (np.isfinite(self.prior_weight) and self.prior_weight >= 0):
            raise MapmatchError(f"prior_weight must be a non-negative number, got {self.prior_weight!r}")
        sep = self.hypothesis_separation_m
        if sep is not None and not (np.isfinite(sep) and sep > 0):
            raise MapmatchError(f"hypothesis_separation_m must be None or positive metres, got {sep!r}")
        if not (isinstance(self.pixel_stride, (int, np.integer)) and self.pixel_stride >= 1):
            raise MapmatchError(f"pixel_stride must be a positive integer, got {self.pixel_stride!r}")
        if self.max_cells is not None and not (isinstance(self.max_cells, (int, np.integer)) and self.max_cells >= 1):
            raise MapmatchError(f"max_cells must be None or a positive integer, got {self.max_cells!r}")
        if not self.refine_drop >= 0:  # NaN fails too
            raise MapmatchError(f"refine_drop must be a non-negative number, got {self.refine_drop!r}")
        if self.retry_below is not None and not np.isfinite(self.retry_below):
            raise MapmatchError(f"retry_below must be None or a finite confidence, got {self.retry_below!r}")
        _attitude(self.retry_attitude_deg)
        sw = tuple(self.retry_swarm)
        if len(sw) != 2 or not all(isinstance(v, (int, np.integer)) and v >= 1 for v in sw):
            raise MapmatchError(f"retry_swarm must be two positive integers (particles, iterations), got {self.retry_swarm!r}")
        if not (isinstance(self.retry_hypotheses, (int, np.integer)) and self.retry_hypotheses >= 0):
            raise MapmatchError(f"retry_hypotheses must be a non-negative integer, got {self.retry_hypotheses!r}")
        sig = tuple(self.attitude_sigma)
        if len(sig) != 3 or not all(np.isfinite(v) and v > 0 for v in sig):
            raise MapmatchError(f"attitude_sigma must be three positive numbers (tilt °, roll °, height scale), "
                                f"got {self.attitude_sigma!r}")
        if not (np.isfinite(self.attitude_weight) and self.attitude_weight >= 0):
            raise MapmatchError(f"attitude_weight must be a non-negative number, got {self.attitude_weight!r}")


@dataclass(frozen=True)
class Observation:
    """What one image shows, before any search: its feature pixels and their top view.

    :meth:`Matcher.observe` makes it; :meth:`Matcher.run` takes it instead of the image
    when several searches look at the same frame (a tracker's hypotheses). ``attitude`` is
    the ``(Δtilt, Δroll)`` (degrees) the matcher's levelling found and ``top`` was
    rectified with (``(0, 0)`` without levelling). ``reading`` is an attitude sensor's
    ``(Δtilt, Δroll, σ)`` (degrees, from the camera's nominal attitude) when the caller
    gave one: then ``attitude`` is its ``(Δtilt, Δroll)``, and every polish of the frame
    starts there and pays for leaving it.
    """

    features: FeaturePixels
    top: TopView
    extract_ms: float
    ipm_ms: float
    attitude: tuple[float, float] = (0.0, 0.0)
    reading: tuple[float, float, float] | None = None


@dataclass
class Trace:
    """What one locate call saw and did (for figures and debugging)."""

    features: FeaturePixels | None = None
    top: TopView | None = None
    heading: HeadingEstimate | None = None
    fitness: Fitness | None = None
    optimised: OptimiseResult | None = None


@dataclass(frozen=True)
class _Pass:
    """One look at a frame: its hypotheses (best first), evaluations, polish objective,
    heading source, stage milliseconds and trace (with the look's top view)."""

    hyps: list
    evals: int
    polish: Any
    source: str
    ms: dict
    trace: Trace


@dataclass
class Matcher:
    """Composes a map source, feature extractor, rectifier, heading estimator and optimiser.

    The map grid is built once, at construction; :meth:`locate` keeps no state between
    calls, so one matcher may serve many threads. With a ``levelling`` estimator
    (:class:`~mapmatch.levelling.LineLevelling`), each frame is rectified with the camera
    tilt and roll that square up its lines, and the polish starts from them. A
    ``tracking_extractor`` (e.g. :class:`~mapmatch.downsampling.Downsampled`) is what
    :meth:`observe` uses for frames whose pose a tracker predicts (``tracking=True``).
    """

    camera: Camera
    map_source: MapSource
    extractor: FeatureExtractor
    rectifier: PerspectiveRectifier
    heading: Any  # has .estimate(top, prior_deg) -> HeadingEstimate
    optimiser: Optimiser
    settings: MatchSettings = field(default_factory=MatchSettings)
    finish: Callable[[LocateResult], dict[str, Any]] | None = None
    levelling: Any = None  # has .estimate(top, camera) -> (dtilt_deg, droll_deg), e.g. LineLevelling
    tracking_extractor: FeatureExtractor | None = None  # cheaper look at tracked frames, e.g. Downsampled

    def __post_init__(self) -> None:
        self.grid: MapGrid = self.map_source.grid()
        s = self.settings
        fine = getattr(self.map_source, "at_resolution", None)
        self.fine_grid: MapGrid = fine(s.refine_cell_m).grid() if (s.refine_cell_m and fine) else self.grid
        self.footprint = (Footprint.of(self.camera, range_m=s.coverage_range_m, spacing_m=s.coverage_spacing_m)
                          if s.coverage_weight > 0 else None)
        if s.refine and s.refine_method == "least_squares":
            # built now, not on the first call: the polish's distance field (read-only, shared)
            self.fine_grid.distance_padded(padding_cells(self.fine_grid, s.radius_m + 1.5))

    def locate(self, image: np.ndarray, *, heading_deg: float, rng: Any = None,
               attitude_reading: tuple[float, float, float] | None = None) -> LocateResult:
        """Locate the camera in one image; see :meth:`run`."""
        return self.run(image, heading_deg=heading_deg, rng=rng, attitude_reading=attitude_reading)[0]

    def run(
        self,
        image: np.ndarray,
        *,
        heading_deg: float,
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
        heading_deg : float, keyword-only
            Compass prior, degrees counter-clockwise from +x.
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
            global search; False: one look (a tracker, which keeps its own rivals).
        attitude_reading : (tilt_deg, roll_deg, sigma_deg), optional, keyword-only
            As in :meth:`observe` (ignored when ``observed`` is given: it has its own).

        Raises
        ------
        ImageError, NoFeaturesError
            On a bad image or one without usable features.
        MapmatchError
            On a bad ``attitude_reading``.
        """
        prior = finite_heading(heading_deg)
        obs = observed if observed is not None else self.observe(image, attitude_reading=attitude_reading)
        search = {"box": box, "seeds": seeds, "position_prior": position_prior}
        opti = optimiser if optimiser is not None else self.optimiser
        passes = [self._pass(obs, obs.top, obs.attitude, prior, rng=rng, record=record, optimiser=opti, **search)]
        if second_look and self._retry_wanted(passes[0], **search):
            try:
                passes.append(self._second_look(obs, prior, rng=rng, record=record, optimiser=opti))
            except NoFeaturesError:  # re-tilted, the points left the range: the first look stands
                pass
        return self._finish(passes, obs)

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
        given = None if attitude is None else _attitude(attitude)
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
            top = self._top_view(feats, _tilted(self.camera, given))
        else:
            top = self._top_view(feats, self.camera)
            attitude = (0.0, 0.0)
            if self.levelling is not None:
                attitude = tuple(float(a) for a in self.levelling.estimate(top, self.camera))
                if attitude != (0.0, 0.0):  # the whole frame again, with the levelled camera
                    top = self._top_view(feats, _tilted(self.camera, attitude))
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

        Returns
        -------
        LocateResult
            ``heading_source`` is ``"prior"``; ``evaluations`` counts the polish's poses.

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
        first = obs.attitude if attitude is None else _attitude(attitude)
        if obs.reading is not None:
            first = obs.reading[:2]  # a sensor's reading beats last frame's fix
        hyps, evals, fit = self._refine_all(top, [np.array([*start, -np.inf])], coverage, position_prior, first,
                                            reading=obs.reading)
        unc = self._uncertainty(top, hyps, fit)
        ms = {"heading": 0.0, "optimise": 1000.0 * (t1 - t0), "refine": 1000.0 * (time.perf_counter() - t1)}
        return self._result(hyps, evals, "prior", len(top.points), obs, ms, unc)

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

    def _headings(self, head: HeadingEstimate, prior: float) -> np.ndarray:
        s = self.settings
        if head.source != "prior" or s.heading_sweep_deg <= 0:
            return np.array([head.heading_deg])
        n = int(np.floor(s.heading_sweep_deg / s.heading_step_deg))
        return prior + s.heading_step_deg * np.arange(-n, n + 1)

    def _pass(self, obs: Observation, top: TopView, attitude: tuple[float, float], prior: float, *, rng: Any,
              record: bool, optimiser: Optimiser, box: np.ndarray | None = None, seeds: np.ndarray | None = None,
              position_prior: tuple[float, ...] | None = None, hypotheses: int | None = None,
              ipm_ms: float = 0.0) -> "_Pass":
        """One look at the frame: heading, global search and polish of ``top`` (rectified
        with ``attitude``)."""
        t = [time.perf_counter()]
        head = self.heading.estimate(top, prior)
        headings = self._headings(head, prior)
        t.append(time.perf_counter())
        fit, opt, coverage = self._global(top, headings, rng, record, box, optimiser, seeds, position_prior,
                                          features=obs.features, attitude=attitude)
        hyps = self._hypotheses(opt, head.heading_deg, hypotheses)
        evals = opt.evaluations
        t.append(time.perf_counter())
        polish = None
        if self.settings.refine:
            refined = None if hypotheses is None else hypotheses + 1
            hyps, extra, polish = self._refine_all(top, hyps, coverage, position_prior, attitude, refined=refined,
                                                   reading=obs.reading)
            evals += extra
        t.append(time.perf_counter())
        ms = {"ipm": ipm_ms, "heading": 1000.0 * (t[1] - t[0]), "optimise": 1000.0 * (t[2] - t[1]),
              "refine": 1000.0 * (t[3] - t[2])}
        source = head.source if len(headings) == 1 else "search"
        return _Pass(hyps, evals, polish, source, ms, Trace(obs.features, top, head, fit, opt))

    def _retry_wanted(self, first: "_Pass", *, box: np.ndarray | None, seeds: np.ndarray | None,
                      position_prior: tuple[float, ...] | None) -> bool:
        """A second look is for a global search (no box, seeds or prior) that is not sure."""
        s = self.settings
        if s.retry_below is None or box is not None or seeds is not None or position_prior is not None:
            return False
        return self._confidence(first.hyps) < s.retry_below

    def _second_look(self, obs: Observation, prior: float, *, rng: Any, record: bool,
                     optimiser: Optimiser) -> "_Pass":
        """The frame rectified with ``retry_attitude_deg`` more, searched by a small swarm."""
        s = self.settings
        att = (obs.attitude[0] + s.retry_attitude_deg[0], obs.attitude[1] + s.retry_attitude_deg[1])
        t0 = time.perf_counter()
        top = self._top_view(obs.features, _tilted(self.camera, att))
        ipm = 1000.0 * (time.perf_counter() - t0)
        if isinstance(optimiser, ParticleSwarm):
            n, k = s.retry_swarm
            optimiser = replace(optimiser, particles=int(n), iterations=int(k),
                                coarse_iterations=optimiser.coarse_iterations * int(k) // optimiser.iterations)
        return self._pass(obs, top, att, prior, rng=rng, record=record, optimiser=optimiser,
                          hypotheses=s.retry_hypotheses, ipm_ms=ipm)

    def _finish(self, passes: list["_Pass"], obs: Observation) -> tuple[LocateResult, Trace]:
        """The best polished pose of all looks, with every look's hypotheses as its rivals
        (the trace is the first look's: the search of the paper)."""
        if len(passes) == 1:
            hyps, win = passes[0].hyps, passes[0]
        else:
            polished = sorted((h for p in passes for h in p.hyps if len(h) > 4), key=lambda r: -r[3])
            rest = [h for p in passes for h in p.hyps if len(h) <= 4]
            hyps = polished + rest if polished else sorted(rest, key=lambda r: -r[3])
            win = next(p for p in passes if any(h is hyps[0] for h in p.hyps))
        t0 = time.perf_counter()
        unc = self._uncertainty(win.trace.top, hyps, win.polish)
        ms = {k: sum(p.ms[k] for p in passes) for k in passes[0].ms}
        ms["refine"] += 1000.0 * (time.perf_counter() - t0)
        result = self._result(hyps, sum(p.evals for p in passes), win.source, win.trace.fitness.n_points, obs, ms, unc)
        return result, passes[0].trace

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
            fit = _prior(fit, position_prior, s.prior_weight)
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
        foot = self.footprint.seen_by(_tilted(self.camera, attitude))
        seen = foot.visible(None) if features is None else foot.visible(features.visible, scale=features.scale)
        return Coverage(self.grid, foot, top.points, pad=pad, visible=seen, camera=self.camera)

    def _bounds(self, box: np.ndarray | None) -> np.ndarray:
        full = self.grid.search_bounds
        if box is None:
            return full
        b = np.asarray(box, float).reshape(2, 2)
        lo, hi = np.maximum(b[:, 0], full[:, 0]), np.minimum(b[:, 1], full[:, 1])
        if not (np.isfinite(b).all() and (lo <= hi).all()):
            raise MapmatchError(f"search box {b.tolist()} does not overlap the map's search bounds")
        return np.column_stack([lo, hi])

    def _hypotheses(self, opt: OptimiseResult, heading: float, k: int | None = None) -> list[np.ndarray]:
        """The best pose and the next-best separated peaks, as (x, y, heading, score) rows."""
        best = np.array([opt.x[0], opt.x[1], opt.x[2] if len(opt.x) > 2 else heading, opt.value])
        if opt.samples is None:
            return [best]
        X, f = opt.samples
        h = X[:, 2] if X.shape[1] > 2 else np.full(len(X), heading)
        rows = np.column_stack([X[:, 0], X[:, 1], h, f])
        s = self.settings
        sep = s.separation_m if s.hypothesis_separation_m is None else s.hypothesis_separation_m
        return [best] + separated_peaks(rows, best, s.hypotheses if k is None else k, sep)

    def _refine_all(self, top: TopView, hyps: list[np.ndarray], coverage: Coverage | None,
                    prior: tuple[float, ...] | None = None,
                    attitude: tuple[float, float] = (0.0, 0.0), *,
                    refined: int | None = None,
                    reading: tuple[float, float, float] | None = None) -> tuple[list[np.ndarray], int, Any]:
        """Polish every hypothesis from the frame's levelled ``attitude``, best refined score
        first; the attitude priors are centred on the ``reading``, when there is one."""
        s = self.settings
        sigma, mean = tuple(s.attitude_sigma), (0.0, 0.0)
        if reading is not None:
            sigma, mean = (reading[2], reading[2], s.attitude_sigma[2]), (reading[0], reading[1])
        uv = top.uv
        if uv is None:
            return hyps, 0, None
        keep = np.linspace(0, len(uv) - 1, min(len(uv), s.refine_points)).astype(np.int64)
        weights = None
        if s.refine_tolerance_m:
            sens = tilt_sensitivity_m_per_deg(top.points[keep], self.camera.height_m)
            weights = 1.0 / (1.0 + (sens / s.refine_tolerance_m) ** 2)
        att = AttitudeFitness(self.fine_grid, self.camera, uv[keep], max_range_m=s.radius_m + 1.5,
                              point_weights=weights)
        fit: Any = att
        if coverage is not None:
            fit = Penalised(fit, coverage, s.coverage_weight, None)
        if s.attitude_weight > 0:
            fit = AttitudePrior(fit, sigma, s.attitude_weight, centre=mean)
        search = fit if prior is None else _prior(fit, prior, s.prior_weight)
        n_refined = max(1, s.hypotheses if refined is None else refined)
        X0 = np.array([[h[0], h[1], h[2], attitude[0], attitude[1], 1.0] for h in hyps[:n_refined]])
        if s.refine_method == "least_squares" and not s.refine_swarm:
            poses, scores, evals = self._refine_batch(fit, X0, att, None if prior is None else search.penalty,
                                                      sigma=sigma, mean=mean)
        else:
            done = [self._refine(search, x0, att, sigma=sigma, mean=mean) for x0 in X0]
            poses, scores = np.array([d[0] for d in done]), np.array([d[1] for d in done])
            evals = sum(d[2] for d in done)
            if prior is not None:
                scores, evals = np.asarray(fit(poses), float), evals + len(poses)  # the fit, not the posterior
        out = [np.array([*pose[:3], score, *pose[3:]]) for pose, score in zip(poses, scores)]
        if isinstance(fit, AttitudePrior):  # rank by the posterior, report the fit: [..., fit score]
            cost = fit.penalty(np.asarray(poses, float).reshape(-1, 6))
            out = [np.append(r, r[3] + c) for r, c in zip(out, cost)]
        out.sort(key=lambda r: -r[3])
        return out + hyps[n_refined:], evals, fit

    def _polish_box(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.settings
        span = np.array([s.refine_position_m, s.refine_position_m, s.refine_heading_deg, s.refine_tilt_deg,
                         s.refine_roll_deg, s.refine_scale])
        return x0 - span, x0 + span

    def _refine_batch(self, fit: Any, X0: np.ndarray, att: AttitudeFitness,
                      penalty: Callable[[np.ndarray], np.ndarray] | None = None, *,
                      sigma: tuple[float, float, float], mean: tuple[float, float]
                      ) -> tuple[np.ndarray, np.ndarray, int]:
        """Least-squares polish of all hypotheses at once; each keeps its start if that scores better.

        The polish maximises ``fit − penalty`` (a position prior, when given); the scores
        returned are ``fit``'s. Each pose is scored once: the starts with the first scale's
        results, in one call.
        """
        s = self.settings
        lo, hi = self._polish_box(X0)

        def scored(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            plain = np.asarray(fit(X), float)
            return plain, plain if penalty is None else plain - np.asarray(penalty(X), float)

        best, X, evals = X0.copy(), X0.copy(), 0
        fbest = pbest = np.full(len(X0), -np.inf)  # posterior and plain scores of ``best``
        live = np.arange(len(X0))
        for k, scale in enumerate(s.refine_scales_m):
            if k > 0:  # hypotheses far behind the best after a scale are not worth another
                live = live[fbest[live] >= fbest.max() - s.refine_drop]
            Xl, m = refine_least_squares(att, X[live], lo[live], hi[live], iterations=s.refine_rounds,
                                         scale_m=scale, attitude_sigma=sigma, attitude_mean=mean)
            X[live] = Xl
            if k == 0:
                p, f = scored(np.vstack([X0, Xl]))
                pbest, fbest = p[: len(X0)].copy(), f[: len(X0)].copy()
                p, f, evals = p[len(X0):], f[len(X0):], evals + len(X0)
            else:
                p, f = scored(Xl)
            # the distances know nothing of unseen lines: a narrower loss may slide a pose
            # along a line to where eq. (11) with the negative evidence is worse; keep the best
            better = f > fbest[live]
            up = live[better]
            best[up], fbest[up], pbest[up] = Xl[better], f[better], p[better]
            evals += m + len(live)
        return best, pbest, evals

    def _refine(self, fit: Any, x0: np.ndarray, att: AttitudeFitness, *, sigma: tuple[float, float, float],
                mean: tuple[float, float]) -> tuple[np.ndarray, float, int]:
        s = self.settings
        lo, hi = self._polish_box(x0)
        steps = np.array([self.grid.cell_m, self.grid.cell_m, 1.0, 0.5, 0.5, 0.01])
        n = 0
        if s.refine_swarm:
            local = ParticleSwarm(particles=s.refine_swarm[0], iterations=s.refine_swarm[1], inertia=0.6,
                                  c1=1.5, c2=1.5, boundary="reflect")
            r = local.maximise(fit, np.column_stack([lo, hi]), rng=0, x0=x0[None, :])
            x0, f0, n = r.x, r.value, r.evaluations
        else:
            f0, n = float(fit(x0[None, :])[0]), 1
        if s.refine_method == "least_squares":
            x, m = refine_least_squares(att, x0, lo, hi, iterations=s.refine_rounds, scale_m=s.refine_scales_m,
                                         attitude_sigma=sigma, attitude_mean=mean)
            fx = float(fit(x[None, :])[0])
            if fx < f0:  # the distances' optimum scores worse on eq. (11): keep the swarm's
                x, fx = x0, f0
            return x, fx, n + m + 1
        x, fx, m = pattern_search(fit, x0, f0, lo, hi, steps, s.refine_rounds)
        return x, fx, n + m

    def _uncertainty(self, top: TopView, hyps: list[np.ndarray], polish: Any) -> Uncertainty:
        """Covariance from the curvature of the polish objective (or a sub-cell eq. 11)."""
        best = hyps[0]
        if polish is not None and len(best) > 4:
            f, pose, n = polish, np.array([*best[:3], *best[4:7]]), min(len(top.points), self.settings.refine_points)
        else:
            f = Fitness(self.grid, top.points, heading_deg=None, mode="linear", radius_m=self.settings.radius_m)
            pose, n = np.asarray(best[:3], float), f.n_points
        cov = peak_covariance(f, pose, n_points=n)
        conf = self._confidence(hyps)
        return Uncertainty(cov, conf, conf >= 0.5)

    def _confidence(self, hyps: list[np.ndarray]) -> float:
        """Confidence of the best hypothesis against the best separated rival."""
        second = self._second(hyps)
        return confidence_of(float(hyps[0][3]), None if second is None else float(second[3]))

    def _second(self, hyps: list[np.ndarray]) -> np.ndarray | None:
        best = hyps[0]
        return next((h for h in hyps[1:] if np.hypot(h[0] - best[0], h[1] - best[1]) >= self.settings.separation_m),
                    None)

    def _result(self, hyps: list[np.ndarray], evals: int, source: str, n_points: int, obs: Observation,
                ms: dict[str, float], unc: Uncertainty) -> LocateResult:
        best = hyps[0]
        # milliseconds; the observation's stages as measured when it was made, plus a
        # second look's re-projection
        timings = {"extract": obs.extract_ms, "ipm": obs.ipm_ms + ms.get("ipm", 0.0), "heading": ms["heading"],
                   "optimise": ms["optimise"], "refine": ms["refine"]}
        timings["total"] = sum(timings.values())
        second = self._second(hyps)
        extra = {}
        if len(best) > 4:
            extra = {"tilt_correction_deg": float(best[4]), "roll_correction_deg": float(best[5]),
                     "height_scale": float(best[6])}
        res = LocateResult(
            x=float(best[0]), y=float(best[1]), heading_deg=float(wrap_deg(best[2])),
            score=_reported(best), evaluations=int(evals), heading_source=source,
            n_points=int(n_points), optimiser=getattr(self.optimiser, "name", ""),
            timings_ms=timings,
            second=None if second is None else Hypothesis(float(second[0]), float(second[1]),
                                                          float(wrap_deg(second[2])), _reported(second)),
            confidence=unc.confidence, confident=bool(unc.confident), covariance=unc.covariance,
            extra=extra,
        )
        if self.finish is not None:
            res = LocateResult(**{**res.__dict__, "extra": {**extra, **self.finish(res)}})
        return res


def _reported(row: np.ndarray) -> float:
    """The score a hypothesis row reports: eq. (11) with the negative evidence, without the
    attitude prior it was ranked by (a polished row's 8th number, when it has one)."""
    return float(row[7] if len(row) > 7 else row[3])


def _tilted(camera: Camera, attitude: tuple[float, float]) -> Camera:
    """``camera`` with ``(Δtilt, Δroll)`` degrees added (itself for no correction)."""
    if attitude == (0.0, 0.0):
        return camera
    return camera.with_(tilt_deg=camera.tilt_deg + attitude[0], roll_deg=camera.roll_deg + attitude[1])


def _attitude(attitude: Any) -> tuple[float, float]:
    try:
        a = tuple(float(v) for v in attitude)
    except (TypeError, ValueError):
        a = ()
    if len(a) != 2 or not all(np.isfinite(a)):
        raise MapmatchError(f"attitude must be (dtilt_deg, droll_deg), two finite numbers, got {attitude!r}")
    return a  # type: ignore[return-value]


def _prior(fit: Any, prior: tuple[float, ...], weight: float) -> PositionPrior:
    """``fit`` with a call's ``position_prior`` (3 or 5 numbers, see :meth:`Matcher.run`)."""
    heading = (prior[3], prior[4]) if len(prior) >= 5 else (None, None)
    return PositionPrior(fit, prior[:2], prior[2], weight, heading_deg=heading[0], sigma_deg=heading[1])


def separated_peaks(rows: np.ndarray, best: np.ndarray, k: int, separation_m: float) -> list[np.ndarray]:
    """Up to ``k`` rows of ``(x, y, heading, score)``, best score first, each ``separation_m``
    away from ``best`` and from each other (greedy non-maximum suppression)."""
    if k <= 0 or len(rows) == 0:
        return []
    neg = -rows[:, 3]
    # the peaks live among the best samples: sort only the best 4096
    top = np.argpartition(neg, 4095)[:4096] if len(rows) > 4096 else np.arange(len(rows))
    order = top[np.argsort(neg[top])]
    cand = rows[order]
    # greedy in score order, vectorised: after each pick, drop what lies near it
    ok = np.hypot(cand[:, 0] - best[0], cand[:, 1] - best[1]) >= separation_m
    picked: list[np.ndarray] = []
    while len(picked) < k and ok.any():
        r = cand[int(np.argmax(ok))]  # the best candidate still allowed
        picked.append(r)
        ok &= np.hypot(cand[:, 0] - r[0], cand[:, 1] - r[1]) >= separation_m
    return picked
