"""Particle swarm optimisation: equations (6)–(7) of the paper (Kennedy & Eberhart's PSO
with inertia), with optional refinements that are off in the paper preset."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import OptimiserError
from . import _kernels as kernels
from .pattern import pattern_search
from .result import CellObjective, Objective, OptimiseResult, check_bounds

__all__ = ["ParticleSwarm"]


@dataclass
class ParticleSwarm:
    """Particle swarm optimisation, equations (6)–(7).

    ``v ← ω v + c1 r1 (pBest − x) + c2 r2 (gBest − x)``, ``x ← x + v``, with ``r1, r2``
    uniform in [0, 1) per particle and dimension and particles started uniformly in the box.

    Parameters
    ----------
    particles : int
        Swarm size (the paper: 50).
    iterations : int
        Evaluation rounds including the initial one (the paper: 40, i.e. 2000 evaluations).
    inertia, c1, c2 : float
        ω, c1 and c2 (the paper: 0.8, 2, 2).
    velocity_clamp : float or None
        If set, each velocity component is limited to this fraction of the box's width.
    boundary : {"clip", "reflect"}
        What a particle that leaves the box does: stop at the wall (velocity zeroed in that
        dimension) or bounce back.
    polish : int
        Extra rounds of a local pattern search around gBest (0 = off), each costing ``2·d``
        evaluations, with the step halving from one lattice step.
    patience : int or None
        Stop early after this many rounds without gBest improving (None = never); with
        ``coarse_iterations``, only the rounds on the real objective count (the smooth
        rounds always run).
    coarse_iterations : int
        Graduated optimisation: when the objective has a ``coarse`` attribute (a smoother
        version of itself), the first this-many rounds run on it; then every personal best
        is re-scored on the real objective (one extra round of evaluations). 0 = off.
    neighbours : int or None
        None: every particle follows the swarm's best (the paper's gBest). An integer k:
        each follows the best of its ring neighbourhood (k particles either side, lBest),
        so that separate groups explore separate peaks for longer.
    init : {"uniform", "latin"}
        Start positions: uniform in the box (the paper) or a Latin hypercube (each
        dimension cut into ``particles`` strata, one particle in each: no two start in
        the same column or row band).
    """

    particles: int = 50
    iterations: int = 40
    inertia: float = 0.8
    c1: float = 2.0
    c2: float = 2.0
    velocity_clamp: float | None = None
    boundary: str = "clip"
    polish: int = 0
    patience: int | None = None
    coarse_iterations: int = 0
    neighbours: int | None = None
    init: str = "uniform"
    name: str = "pso"

    def __post_init__(self) -> None:
        if self.particles < 1 or self.iterations < 1:
            raise OptimiserError("PSO needs at least one particle and one iteration")
        if self.init not in ("uniform", "latin"):
            raise OptimiserError(f"init must be 'uniform' or 'latin', got {self.init!r}")
        if self.boundary not in ("clip", "reflect"):
            raise OptimiserError(f"boundary must be 'clip' or 'reflect', got {self.boundary!r}")
        if self.patience is not None and not (isinstance(self.patience, (int, np.integer))
                                              and not isinstance(self.patience, bool) and self.patience >= 1):
            raise OptimiserError(f"patience must be None or a positive integer, got {self.patience!r}")
        if self.neighbours is not None and not (isinstance(self.neighbours, (int, np.integer)) and self.neighbours >= 1):
            raise OptimiserError(f"neighbours must be None or a positive integer, got {self.neighbours!r}")

    def maximise(
        self,
        f: Objective,
        bounds: np.ndarray,
        *,
        rng: Any = None,
        steps: np.ndarray | None = None,
        record: bool = False,
        x0: np.ndarray | None = None,
    ) -> OptimiseResult:
        """Maximise ``f`` over ``bounds``; ``x0`` (k, d) optionally seeds the first particles."""
        b = check_bounds(bounds)
        gen = np.random.default_rng(rng)
        lo, hi = b[:, 0], b[:, 1]
        width = hi - lo
        d = len(b)
        x = lo + self._start(gen, d) * width
        if x0 is not None:
            seed = np.clip(np.atleast_2d(np.asarray(x0, float)), lo, hi)[: self.particles]
            x[: len(seed)] = seed
        coarse = getattr(f, "coarse", None) if self.coarse_iterations > 0 else None
        obj = coarse if coarse is not None else f
        v = np.zeros_like(x)
        fx = _scores(obj, x)
        evals = len(x)
        pbest, pval = x.copy(), fx.copy()
        g = int(np.argmax(pval))
        gbest, gval = pbest[g].copy(), float(pval[g])
        history = [self._snap(x, gbest, gval)] if record else []
        vmax = np.empty(0) if self.velocity_clamp is None else self.velocity_clamp * width
        stale = 0
        terms = self._compiled_terms(obj, x, record)
        it = 1
        while it < self.iterations:
            if coarse is not None and it == self.coarse_iterations:
                # leave the smooth landscape: re-score what the swarm learnt on the real one
                obj, coarse = f, None
                pval = _scores(f, pbest)
                evals += len(pbest)
                g = int(np.argmax(pval))
                gbest, gval, stale = pbest[g].copy(), float(pval[g]), 0
                terms = self._compiled_terms(obj, x, record)
            if terms is not None:
                # the rounds until the objective changes (or the end)
                end = min(self.coarse_iterations, self.iterations) if coarse is not None else self.iterations
                # all of them in one compiled call: the same draws (one block of the stream is
                # the rounds' draws one after the other), moves and scores as the loop below
                r = gen.random((end - it, 2, *x.shape))
                # the early stop watches the real objective's rounds only
                watch = int(self.patience or 0) if coarse is None else 0
                gval, done, stale = kernels.swarm_cells(x, v, pbest, pval, gbest, gval, r, float(self.inertia),
                                                        float(self.c1), float(self.c2), lo, hi, vmax,
                                                        int(self.neighbours or 0), self.boundary == "reflect", terms,
                                                        watch, stale)
                obj.add_evaluations(done * len(x))
                evals += done * len(x)
                if done < end - it:  # stopped early
                    break
                it = end
                continue
            r = gen.random((2, *x.shape))  # the same stream as two draws of x.shape
            kernels.swarm_move(x, v, pbest, pval, gbest, r, float(self.inertia), float(self.c1), float(self.c2), lo, hi,
                               vmax, int(self.neighbours or 0), self.boundary == "reflect")
            fx = _scores(obj, x)
            evals += len(x)
            g = kernels.swarm_remember(x, fx, pbest, pval)
            if pval[g] > gval:
                gbest, gval, stale = pbest[g].copy(), float(pval[g]), 0
            else:
                stale += 1
            if record:
                history.append(self._snap(x, gbest, gval))
            if self.patience is not None and stale >= self.patience and coarse is None:
                break
            it += 1
        if self.polish:
            gbest, gval, extra = pattern_search(f, gbest, gval, lo, hi, steps, self.polish)
            evals += extra
        return OptimiseResult(gbest, gval, evals, history, samples=(pbest, pval))

    def _compiled_terms(self, obj: Any, x: np.ndarray, record: bool) -> tuple | None:
        """The kernel arguments when ``obj``'s rounds may run compiled (an objective of
        positions on map cells, no history to record), else None."""
        if record or x.shape[1] != 2 or not isinstance(obj, CellObjective):
            return None
        return obj.cell_terms()

    def _start(self, gen: np.random.Generator, d: int) -> np.ndarray:
        """Start positions in the unit box, shape (particles, d)."""
        n = self.particles
        if self.init == "uniform":
            return gen.random((n, d))
        # Latin hypercube: each dimension's n strata hold one particle each
        strata = np.column_stack([gen.permutation(n) for _ in range(d)])
        return (strata + gen.random((n, d))) / n

    @staticmethod
    def _snap(x, gbest, gval):
        return {"positions": x.copy(), "best_x": gbest.copy(), "best_value": gval}


def _scores(f: Objective, x: np.ndarray) -> np.ndarray:
    """``f(x)`` as a fresh, writable float64 array of shape (n,)."""
    fx = np.array(f(x), dtype=float)
    if fx.shape != (len(x),):
        raise OptimiserError(f"the objective returned shape {fx.shape} for {len(x)} candidates")
    return fx
