"""Optimisers that maximise a vectorised objective ``f(X: (n, d)) -> (n,)`` over a box, and the
pieces every search shares.

* :class:`ParticleSwarm` — equations (6)–(7) of the paper;
* :class:`Exhaustive` — every lattice point of the box (the paper's baseline);
* :func:`pattern_search` — a compass search, the local polish of both;
* :func:`separated_peaks`, :func:`grid_peaks` — the best poses that are distinct places;
* :func:`heading_lattice`, :func:`scale_lattice`, :func:`clip_box` — what a search steps through.
"""

from .exhaustive import Exhaustive
from .lattice import clip_box, heading_lattice, scale_lattice
from .pattern import pattern_search
from .peaks import grid_peaks, separated_peaks
from .result import CellObjective, Objective, OptimiseResult, check_bounds
from .swarm import ParticleSwarm

__all__ = ["CellObjective", "Exhaustive", "Objective", "OptimiseResult", "ParticleSwarm", "check_bounds", "clip_box", "grid_peaks",
           "heading_lattice", "pattern_search", "scale_lattice", "separated_peaks"]
