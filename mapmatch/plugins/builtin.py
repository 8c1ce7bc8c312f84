"""The optimisers that ship with the core."""

from __future__ import annotations

from ..search import Exhaustive, ParticleSwarm
from .hookspec import hookimpl
from .types import OptimiserPlugin


@hookimpl
def mapmatch_optimisers():
    yield OptimiserPlugin("pso", "particle swarm, eq. 6-7 (paper: 50 particles, 40 iterations)", ParticleSwarm)
    yield OptimiserPlugin("exhaustive", "every map cell by dense correlation (the 21 600-cell baseline)",
                          Exhaustive)
