"""Compiled moves of the particle swarm: equations (6)–(7) and the personal bests."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}

__all__ = ["swarm_move", "swarm_remember"]


@nb.njit(**_JIT)
def swarm_move(x, v, pbest, pval, gbest, r, inertia, c1, c2, lo, hi, vmax, neighbours, reflect):
    """One move of a particle swarm, equations (6)–(7), in place on ``x`` and ``v`` (n, d).

    ``v ← ω v + c1 r[0] (pBest − x) + c2 r[1] (guide − x)`` with the guide ``gbest`` (d,)
    or, for ``neighbours`` = k > 0, the best personal best (first of equals, in ring order
    ``i − k … i + k``) of each particle's ring; ``v`` clamped to ±``vmax`` (d,) unless that
    is empty; then ``x ← x + v``, and a particle leaving the box ``[lo, hi]`` bounces
    back (``reflect``: position mirrored, velocity reversed) or stops at the wall
    (velocity 0), and is clamped inside. The arithmetic is numpy's, operation by operation.
    """
    n, d = x.shape
    for i in range(n):
        g = (i - neighbours) % n
        for o in range(1 - neighbours, neighbours + 1):
            j = (i + o) % n
            if pval[j] > pval[g]:
                g = j
        for a in range(d):
            guide = gbest[a] if neighbours == 0 else pbest[g, a]
            va = inertia * v[i, a] + c1 * r[0, i, a] * (pbest[i, a] - x[i, a]) + c2 * r[1, i, a] * (guide - x[i, a])
            if vmax.shape[0] > 0:
                va = min(max(va, -vmax[a]), vmax[a])
            xa = x[i, a] + va
            if xa > hi[a] or xa < lo[a]:
                if reflect:
                    xa = 2 * hi[a] - xa if xa > hi[a] else 2 * lo[a] - xa
                    va = -va
                else:
                    va = 0.0
            x[i, a] = min(max(xa, lo[a]), hi[a])
            v[i, a] = va

@nb.njit(**_JIT)
def swarm_remember(x, fx, pbest, pval):
    """Keep each particle's best: where ``fx > pval``, ``pbest ← x`` and ``pval ← fx`` (in
    place); returns the index of the best ``pval`` (the first of equals, or the first NaN,
    as ``np.argmax``)."""
    n, d = x.shape
    for i in range(n):
        if fx[i] > pval[i]:
            pval[i] = fx[i]
            for a in range(d):
                pbest[i, a] = x[i, a]
    g = 0
    for i in range(n):
        if pval[i] != pval[i]:
            return i
        if pval[i] > pval[g]:
            g = i
    return g
