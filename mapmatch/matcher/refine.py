"""The polish of a search's hypotheses: full poses ``(x, y, heading, Δtilt, Δroll, height
scale)`` on the re-projected pixels, by robust least squares or a pattern search."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..contracts import TopView
from ..fitness import AttitudePrior, Coverage, Penalised, PositionPrior
from ..geometry import Camera
from ..grid import MapGrid
from ..polish import AttitudeFitness, refine_least_squares, tilt_sensitivity_m_per_deg
from ..result import AttitudeCorrection, Hypothesis
from ..search import ParticleSwarm, pattern_search
from .settings import MatchSettings

__all__ = ["Polished", "Refiner", "with_position_prior"]


@dataclass(frozen=True)
class Polished:
    """What a polish worked on: its objective (whose curvature gives the covariance), the
    re-projected pixels' fitness (their distances to the map say how much of the view an
    answer explains), those pixels' ranges, and the attitude prior it paid for leaving.

    Attributes
    ----------
    objective : callable
        The polish's objective of full poses (n, 6) → (n,).
    fitness : AttitudeFitness
        Its re-projected pixels.
    ranges_m : ndarray, shape (m,)
        Ground range of each of those pixels in the top view, metres.
    sigma : (float, float, float)
        1-σ of the attitude prior: Δtilt (°), Δroll (°), height scale.
    centre : (float, float)
        Its centre ``(Δtilt, Δroll)``, degrees (an attitude sensor's reading, or 0).
    """

    objective: Any
    fitness: AttitudeFitness
    ranges_m: np.ndarray
    sigma: tuple[float, float, float]
    centre: tuple[float, float]


def with_position_prior(fit: Any, prior: tuple[float, ...], weight: float) -> PositionPrior:
    """``fit`` with a call's ``position_prior``: ``(x, y, σ_m)`` or ``(x, y, σ_m, heading_deg, σ_deg)``."""
    heading = (prior[3], prior[4]) if len(prior) >= 5 else (None, None)
    return PositionPrior(fit, prior[:2], prior[2], weight, heading_deg=heading[0], sigma_deg=heading[1])


def polished(pose: np.ndarray, rank: float, score: float) -> Hypothesis:
    """The hypothesis of a polished full pose (6,), ranked by ``rank``, reporting ``score``."""
    return Hypothesis(float(pose[0]), float(pose[1]), float(pose[2]), float(score), rank=float(rank),
                      attitude=AttitudeCorrection(float(pose[3]), float(pose[4]), float(pose[5])), polished=True)


@dataclass(frozen=True)
class Refiner:
    """Polishes hypotheses on one map for one camera.

    Parameters
    ----------
    camera : Camera
        The nominal camera the poses' attitude columns correct.
    grid : MapGrid
        The search grid (its cell is the pattern search's step).
    fine_grid : MapGrid
        The map the polish reads (finer cells resolve the paint's true width).
    settings : MatchSettings
        The polish's options (``refine_*``, ``attitude_*``, ``coverage_weight``, ``prior_weight``).
    """

    camera: Camera
    grid: MapGrid
    fine_grid: MapGrid
    settings: MatchSettings

    def refine_all(self, top: TopView, hyps: list[Hypothesis], coverage: Coverage | None,
                   prior: tuple[float, ...] | None = None, attitude: tuple[float, float] = (0.0, 0.0), *,
                   refined: int | None = None, reading: tuple[float, float, float] | None = None,
                   heading_prior: float | None = None,
                   fitness: AttitudeFitness | None = None) -> tuple[list[Hypothesis], int, Any]:
        """Polish the first hypotheses from the frame's levelled ``attitude``, best first.

        Parameters
        ----------
        top : TopView
            The frame's top view (its ``uv`` are re-projected).
        hyps : list of Hypothesis
            Starts, best first; the first ``refined`` (default ``settings.hypotheses``) are
            polished, the rest follow unchanged.
        coverage : Coverage or None
            The frame's negative evidence.
        prior : tuple or None
            A ``position_prior`` the polish pays for leaving (its scores stay the fit's).
        attitude : (float, float)
            Start ``(Δtilt, Δroll)``, degrees.
        refined : int or None, keyword-only
            How many hypotheses to polish.
        reading : (float, float, float) or None, keyword-only
            An attitude sensor's ``(Δtilt, Δroll, σ)``: the attitude priors are centred on it.
        heading_prior : float or None, keyword-only
            The compass prior, degrees: with ``refine_prior_heading_deg``, a hypothesis whose
            heading lies farther than that from it is polished from both headings, and keeps
            the better polish.
        fitness : AttitudeFitness or None, keyword-only
            The re-projected pixels of an earlier polish of ``top`` with the same
            ``refine_points``, ``refine_tolerance_m`` and ``radius_m`` (``Polished.fitness``):
            used instead of building them again. None: built here.

        Returns
        -------
        hyps : list of Hypothesis
            Polished ones first (by rank), then the unpolished rest.
        evaluations : int
        polished : Polished or None
            What the polish worked on; None without pixels.
        """
        s = self.settings
        sigma, mean = tuple(s.attitude_sigma), (0.0, 0.0)
        if reading is not None:
            sigma, mean = (reading[2], reading[2], s.attitude_sigma[2]), (reading[0], reading[1])
        uv = top.uv
        if uv is None:
            return hyps, 0, None
        keep = np.linspace(0, len(uv) - 1, min(len(uv), s.refine_points)).astype(np.int64)
        att = fitness
        if att is None:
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
        search = fit if prior is None else with_position_prior(fit, prior, s.prior_weight)
        n_refined = max(1, s.hypotheses if refined is None else refined)
        X0 = np.array([[h.x, h.y, h.heading_deg, attitude[0], attitude[1], 1.0] for h in hyps[:n_refined]])
        twin = self._prior_heading_starts(X0, heading_prior)
        if len(twin):
            X0 = np.vstack([X0, X0[twin]])
            X0[len(X0) - len(twin):, 2] = float(heading_prior)  # type: ignore[arg-type]
        if s.refine_method == "least_squares" and not s.refine_swarm:
            poses, scores, evals = self._batch(fit, X0, att, None if prior is None else search.penalty,
                                               sigma=sigma, mean=mean)
        else:
            done = [self._one(search, x0, att, sigma=sigma, mean=mean) for x0 in X0]
            poses, scores = np.array([d[0] for d in done]), np.array([d[1] for d in done])
            evals = sum(d[2] for d in done)
            if prior is not None:
                scores, evals = np.asarray(fit(poses), float), evals + len(poses)  # the fit, not the posterior
        if isinstance(fit, AttitudePrior):  # ranked by the posterior, reporting the fit
            cost = fit.penalty(np.asarray(poses, float).reshape(-1, 6))
            out = [polished(p, f, f + c) for p, f, c in zip(poses, scores, cost)]
        else:
            out = [polished(p, f, f) for p, f in zip(poses, scores)]
        if len(twin):
            # a hypothesis takes its polish from the compass's heading when that fits better and
            # ended in another heading basin (more than half the limit from its own polish's
            # heading); one in the same basin adds nothing to the line heading's polish
            n, basin = len(X0) - len(twin), 0.5 * float(s.refine_prior_heading_deg)  # type: ignore[arg-type]
            for j, i in enumerate(twin):
                other = out[n + j]
                turned = abs((other.heading_deg - out[i].heading_deg + 180.0) % 360.0 - 180.0)
                if other.order > out[i].order and turned > basin:
                    out[i] = other
            out = out[:n]
        out.sort(key=lambda h: -h.order)
        ranges = np.hypot(top.points[keep, 0], top.points[keep, 1])
        return out + hyps[n_refined:], evals, Polished(fit, att, ranges, sigma, mean)

    def refocused(self, polish: Polished, hyp: Hypothesis, scales: Sequence[float]) -> np.ndarray:
        """``hyp`` (a polished hypothesis of ``polish``) polished by least squares on the
        same pixels seen with ``fx`` and ``fy`` ``scales`` times the camera's
        (:meth:`AttitudeFitness.focal_scaled`), under the same attitude priors, each from
        ``hyp``'s full pose and kept wherever it ends (no start is preferred to it): the
        polish's response to the focal length. Shape (k, 6)."""
        s = self.settings
        a = hyp.attitude if hyp.attitude is not None else AttitudeCorrection()
        x0 = np.array([[hyp.x, hyp.y, hyp.heading_deg, a.tilt_deg, a.roll_deg, a.height_scale]], float)
        lo, hi = self.box(x0)
        out = []
        for k in scales:
            att, X = polish.fitness.focal_scaled(float(k)), x0
            for scale in s.refine_scales_m:
                X, _ = refine_least_squares(att, X, lo, hi, iterations=s.refine_rounds, scale_m=scale,
                                            attitude_sigma=polish.sigma, attitude_mean=polish.centre)
            out.append(np.asarray(X, float).reshape(6))
        return np.array(out)

    def _prior_heading_starts(self, X0: np.ndarray, heading_prior: float | None) -> np.ndarray:
        """Indices of the starts ``X0`` (k, 6) whose heading lies farther than
        ``refine_prior_heading_deg`` from ``heading_prior`` (none without either)."""
        limit = self.settings.refine_prior_heading_deg
        if limit is None or heading_prior is None or not math.isfinite(heading_prior):
            return np.zeros(0, np.int64)
        off = np.abs((X0[:, 2] - heading_prior + 180.0) % 360.0 - 180.0)
        return np.nonzero(off > limit)[0]

    def box(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The box a polish from the full pose(s) ``x0`` stays in: ``refine_*`` ranges around it."""
        s = self.settings
        span = np.array([s.refine_position_m, s.refine_position_m, s.refine_heading_deg, s.refine_tilt_deg,
                         s.refine_roll_deg, s.refine_scale])
        return x0 - span, x0 + span

    def _batch(self, fit: Any, X0: np.ndarray, att: AttitudeFitness,
               penalty: Callable[[np.ndarray], np.ndarray] | None = None, *,
               sigma: tuple[float, float, float], mean: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, int]:
        """Least-squares polish of all hypotheses at once; each keeps its start if that scores better.

        The polish maximises ``fit − penalty`` (a position prior, when given); the scores
        returned are ``fit``'s. Each pose is scored once: the starts with the first scale's
        results, in one call.
        """
        s = self.settings
        lo, hi = self.box(X0)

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

    def _one(self, fit: Any, x0: np.ndarray, att: AttitudeFitness, *, sigma: tuple[float, float, float],
             mean: tuple[float, float]) -> tuple[np.ndarray, float, int]:
        """One hypothesis: an optional local swarm, then least squares or a pattern search."""
        s = self.settings
        lo, hi = self.box(x0)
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
