"""Optimisers that maximise a vectorised objective ``f(X: (n, d)) -> (n,)`` over a box.

* :class:`ParticleSwarm` — equations (6)–(7) of the paper;
* :class:`Exhaustive` — every lattice point of the box (the paper's baseline);
* :func:`pattern_search` — a compass search, the local polish of both.
"""

from .exhaustive import Exhaustive
from .pattern import pattern_search
from .result import Objective, OptimiseResult, check_bounds
from .swarm import ParticleSwarm

__all__ = ["Exhaustive", "Objective", "OptimiseResult", "ParticleSwarm", "check_bounds", "pattern_search"]
