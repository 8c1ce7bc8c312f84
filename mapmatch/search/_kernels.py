"""Compiled moves of the particle swarm: equations (6)–(7), the personal bests, and whole
rounds of both on the penalised fitness of map cells (``_ckernels.c``, built at install time)."""

from __future__ import annotations


from .._native import f8 as _f8
from . import _ckernels as _c


__all__ = ["swarm_move", "swarm_remember", "swarm_cells"]


# ----------------------------------------------------------------- the swarm
def swarm_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect):
    """One move of a particle swarm, equations (6)–(7), in place on ``x`` and ``v`` (n, d).

    ``v ← ω v + c1 r[0] (pBest − x) + c2 r[1] (guide − x)`` with the guide ``gbest`` (d,)
    or, for ``neighbours`` = k > 0, the best personal best (first of equals, in ring order
    ``i − k … i + k``) of each particle's ring; ``v`` clamped to ±``vmax`` (d,) unless that
    is empty; then ``x ← x + v``, and a particle leaving the box ``[lo, hi]`` bounces
    back (``reflect``: position mirrored, velocity reversed) or stops at the wall
    (velocity 0), and is clamped inside. The arithmetic is numpy's, operation by operation.
    """
    try:
        _c.swarm_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect)
    except TypeError:
        _c.swarm_move(x, v, _f8(pbest), _f8(pval), _f8(gbest), _f8(r), inertia, c1, c2, _f8(lo), _f8(hi),
                      _f8(vmax), neighbours, reflect)


def swarm_remember(x, fx, pbest, pval):
    """Keep each particle's best: where ``fx > pval``, ``pbest ← x`` and ``pval ← fx`` (in
    place); returns the index of the best ``pval`` (the first of equals, or the first NaN,
    as ``np.argmax``)."""
    try:
        return _c.swarm_remember(x, fx, pbest, pval)
    except TypeError:
        return _c.swarm_remember(_f8(x), _f8(fx), pbest, pval)


def swarm_cells(x, v, pbest, pval, gbest, gval, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect, terms,
                patience=0, stale=0):
    """Up to ``len(r)`` rounds of the swarm on the penalised fitness of positions on map cells, in
    one compiled call; returns ``(best value, rounds run, stale)``.

    Each round is :func:`swarm_move` with the draws ``r[t]`` (shape (rounds, 2, n, d)),
    :func:`~mapmatch.fitness._kernels.penalised_cells` of the positions (its arguments after
    ``X`` are ``terms``), :func:`swarm_remember`, and ``gbest`` (d,) ← the best personal best
    when it beats ``gval`` (in place): the arithmetic of those kernels called one after the
    other, without a trip through Python each round. ``x``, ``v``, ``pbest``, ``pval`` and
    ``gbest`` are updated in place (C-contiguous float64). ``stale`` counts the rounds since the
    best value last improved (starting from the ``stale`` given); with ``patience`` > 0 the
    rounds stop once it reaches ``patience`` (0: all rounds run).
    """
    geo, wflat, off, weights, uniform, lflat, foff, unseen, epsilon, weight = terms
    gval, rounds, stale = _c.swarm_cells(x, v, pbest, pval, gbest, float(gval), r, inertia, c1, c2, lo, hi, vmax,
                                         neighbours, reflect, geo, wflat, off, weights, uniform, lflat, foff, unseen,
                                         epsilon, weight, int(patience), int(stale))
    return float(gval), int(rounds), int(stale)
