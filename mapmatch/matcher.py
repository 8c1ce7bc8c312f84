"""The matcher: one camera, one map, the pipeline of §3 run on an image.

image → :class:`FeatureExtractor` → :class:`PerspectiveRectifier` → heading →
:class:`~mapmatch.fitness.Fitness` on the :class:`MapSource`'s grid → :class:`Optimiser`
→ :class:`~mapmatch.result.LocateResult`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .camera import Camera
from .errors import NoFeaturesError
from .fitness import Fitness
from .grid import MapGrid
from .heading import HeadingEstimate, wrap_deg
from .imageio import check_image
from .interfaces import FeatureExtractor, FeaturePixels, MapSource, PerspectiveRectifier, TopView
from .optimisers import OptimiseResult, Optimiser, pattern_search
from .result import Hypothesis, LocateResult

__all__ = ["MatchSettings", "Matcher", "Trace"]


@dataclass(frozen=True)
class MatchSettings:
    """How the matcher searches.

    Parameters
    ----------
    mode : {"nearest", "linear"}
        Fitness evaluation: the paper's cell-rounded ``p`` or sub-cell bilinear ``w``.
    radius_m : float
        Feature points farther than this from the camera are ignored (paper: 4.5 m).
    max_points : int or None
        Evenly subsample the top view to at most this many points (speed; None = all).
    refine : bool
        After the optimiser, polish ``(x, y, heading)`` by a local pattern search on the
        sub-cell fitness (heading within ±``refine_heading_deg``).
    refine_heading_deg : float
        Heading range of the polish, degrees.
    refine_rounds : int
        Pattern-search rounds of the polish.
    separation_m : float
        A second hypothesis must be at least this far from the best one.
    """

    mode: str = "nearest"
    radius_m: float = 4.5
    max_points: int | None = None
    refine: bool = False
    refine_heading_deg: float = 3.0
    refine_rounds: int = 10
    separation_m: float = 1.0


@dataclass
class Trace:
    """What one locate call saw and did (for figures and debugging)."""

    features: FeaturePixels | None = None
    top: TopView | None = None
    heading: HeadingEstimate | None = None
    fitness: Fitness | None = None
    optimised: OptimiseResult | None = None


HeadingFn = Callable[[TopView, float], HeadingEstimate]


@dataclass
class Matcher:
    """Composes a map source, feature extractor, rectifier, heading estimator and optimiser.

    The map grid is built once, at construction; :meth:`locate` keeps no state between
    calls, so one matcher may serve many threads.
    """

    camera: Camera
    map_source: MapSource
    extractor: FeatureExtractor
    rectifier: PerspectiveRectifier
    heading: Any  # has .estimate(top, prior_deg) -> HeadingEstimate
    optimiser: Optimiser
    settings: MatchSettings = field(default_factory=MatchSettings)
    finish: Callable[[LocateResult], dict[str, Any]] | None = None

    def __post_init__(self) -> None:
        self.grid: MapGrid = self.map_source.grid()

    def locate(self, image: np.ndarray, *, heading_deg: float, rng: Any = None) -> LocateResult:
        """Locate the camera in one image; see :meth:`run`."""
        return self.run(image, heading_deg=heading_deg, rng=rng)[0]

    def run(
        self, image: np.ndarray, *, heading_deg: float, rng: Any = None, record: bool = False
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

        Raises
        ------
        ImageError, NoFeaturesError
            On a bad image or one without usable features.
        """
        prior = _finite_heading(heading_deg)
        t = [time.perf_counter()]
        img = check_image(image, self.camera)
        feats = self.extractor.extract(img)
        t.append(time.perf_counter())
        top = self._top_view(feats, rng)
        t.append(time.perf_counter())
        head = self.heading.estimate(top, prior)
        t.append(time.perf_counter())
        fit = Fitness(self.grid, top.points, heading_deg=head.heading_deg, mode=self.settings.mode,
                      radius_m=self.settings.radius_m, point_weights=top.weights)
        steps = np.array([self.grid.cell_m, self.grid.cell_m])
        opt = self.optimiser.maximise(fit, self.grid.search_bounds, rng=rng, steps=steps, record=record)
        pose = np.array([opt.x[0], opt.x[1], head.heading_deg])
        score, evals, source = opt.value, opt.evaluations, head.source
        if self.settings.refine:
            pose, score, extra = self._refine(top, pose)
            evals += extra
        t.append(time.perf_counter())
        result = self._result(pose, score, evals, source, fit.n_points, opt, t)
        return result, Trace(feats, top, head, fit, opt)

    # ------------------------------------------------------------ stages
    def _top_view(self, feats: FeaturePixels, rng: Any) -> TopView:
        top = self.rectifier.rectify(feats, self.camera)
        pts = top.points
        if len(pts) == 0:
            raise NoFeaturesError("no feature pixel projects onto the ground within range")
        cap = self.settings.max_points
        if cap is not None and len(pts) > cap:
            keep = np.linspace(0, len(pts) - 1, cap).astype(np.int64)  # even, deterministic
            w = None if top.weights is None else top.weights[keep]
            top = TopView(pts[keep], w)
        return top

    def _refine(self, top: TopView, pose: np.ndarray) -> tuple[np.ndarray, float, int]:
        s = self.settings
        fit = Fitness(self.grid, top.points, heading_deg=None, mode="linear",
                      radius_m=s.radius_m, point_weights=top.weights)
        lo = np.array([*self.grid.search_bounds[:, 0], pose[2] - s.refine_heading_deg])
        hi = np.array([*self.grid.search_bounds[:, 1], pose[2] + s.refine_heading_deg])
        f0 = float(fit(pose[None, :])[0])
        steps = np.array([self.grid.cell_m, self.grid.cell_m, 1.0])
        x, fx, n = pattern_search(fit, pose, f0, lo, hi, steps, s.refine_rounds)
        return x, fx, n + 1

    def _result(self, pose, score, evals, source, n_points, opt, t) -> LocateResult:
        timings = {
            "extract": t[1] - t[0], "ipm": t[2] - t[1], "heading": t[3] - t[2],
            "optimise": t[4] - t[3], "total": t[4] - t[0],
        }
        res = LocateResult(
            x=float(pose[0]), y=float(pose[1]), heading_deg=float(wrap_deg(pose[2])),
            score=float(score), evaluations=int(evals), heading_source=source,
            n_points=int(n_points), optimiser=getattr(self.optimiser, "name", ""),
            timings_ms={k: 1000.0 * v for k, v in timings.items()},
            second=self._second(opt, pose),
        )
        if self.finish is not None:
            res = LocateResult(**{**res.__dict__, "extra": self.finish(res)})
        return res

    def _second(self, opt: OptimiseResult, pose: np.ndarray) -> Hypothesis | None:
        if opt.samples is None:
            return None
        X, f = opt.samples
        far = np.hypot(X[:, 0] - pose[0], X[:, 1] - pose[1]) >= self.settings.separation_m
        if not far.any():
            return None
        k = int(np.flatnonzero(far)[np.argmax(f[far])])
        h = float(X[k, 2]) if X.shape[1] > 2 else float(pose[2])
        return Hypothesis(float(X[k, 0]), float(X[k, 1]), float(wrap_deg(h)), float(f[k]))


def _finite_heading(h: Any) -> float:
    from .errors import MapmatchError

    try:
        v = float(h)
    except (TypeError, ValueError):
        raise MapmatchError(f"heading prior must be a number of degrees, got {h!r}") from None
    if not np.isfinite(v):
        raise MapmatchError(f"heading prior must be finite, got {h!r}")
    return v
