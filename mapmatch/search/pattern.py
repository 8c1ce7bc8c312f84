"""Compass (pattern) search: the local polish of a few optimisers."""

from __future__ import annotations

import numpy as np

__all__ = ["pattern_search"]


def pattern_search(f, x, fx, lo, hi, steps, rounds):
    """Compass search around ``x``: try ±step along each axis, halve the step when stuck."""
    d = len(x)
    step = np.ones(d) if steps is None else np.asarray(steps, float).copy()
    evals = 0
    for _ in range(rounds):
        cand = np.repeat(x[None, :], 2 * d, axis=0)
        cand[np.arange(d), np.arange(d)] += step
        cand[d + np.arange(d), np.arange(d)] -= step
        cand = np.clip(cand, lo, hi)
        fc = np.asarray(f(cand), dtype=float)
        evals += len(cand)
        k = int(np.argmax(fc))
        if fc[k] > fx:
            x, fx = cand[k].copy(), float(fc[k])
        else:
            step = step / 2
    return x, fx, evals
