"""The evidence behind a matcher's answer (:class:`~mapmatch.uncertainty.Evidence`): its
significance against chance placements, the share of the view it explains, its margin over
the best separated rival, and the camera the polish needed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..fitness import PositionPrior
from ..fitness.cells import bilinear
from ..grid import MapGrid
from ..result import Hypothesis
from ..uncertainty.integrity import (Evidence, IntegrityModel, attitude_sigmas, chance_scores, explained_share,
                                     log10_tests, significance)
from .assemble import second_of
from .refine import Polished

__all__ = ["gather_evidence"]


def _unprioried(fit: Any) -> Any:
    """The objective without a position prior (chance placements far from a prediction
    would otherwise all look bad, and any answer significant)."""
    while isinstance(fit, PositionPrior):
        fit = fit.objective
    return fit


def gather_evidence(hyps: list[Hypothesis], *, separation_m: float, model: IntegrityModel, grid: MapGrid,
                    points: np.ndarray, polished: Polished | None, search: Any = None,
                    bounds: np.ndarray | None = None, headings: int = 1) -> Evidence:
    """The evidence behind ``hyps[0]``.

    Parameters
    ----------
    hyps : list of Hypothesis
        The answer first, then its rivals.
    separation_m : float
        A rival is at least this far from the answer, metres.
    model : IntegrityModel
        Its tolerances (what counts as explained).
    grid : MapGrid
        The search's map.
    points : ndarray, shape (m, 2)
        The view's top-view points (camera ground frame, metres).
    polished : Polished or None
        What the polish worked on (its re-projected pixels give the explained share).
    search : callable, optional
        The global search's objective; without it (a polish from a prediction) the answer
        is not tested against chance (``chance_z`` and ``log10_nfa`` are NaN).
    bounds : ndarray, shape (2, 2), optional
        Where the global search looked, metres.
    headings : int
        How many headings it tried.
    """
    best = hyps[0]
    second = second_of(hyps, separation_m)
    margin = math.inf if second is None else float(best.order - second.order)
    z, nfa = math.nan, math.nan
    if search is not None and bounds is not None:
        fit = _unprioried(search)
        cols = getattr(fit, "dims", 2)
        at = np.array([[best.x, best.y]] if cols == 2 else [[best.x, best.y, best.heading_deg]])
        here = float(np.asarray(fit(at), float)[0])
        chance = chance_scores(fit, bounds, heading_deg=None if cols == 2 else best.heading_deg)
        z, nfa = significance(here, chance, 10 ** log10_tests(bounds, grid.cell_m, headings))
    if polished is not None and best.polished:
        a = best.attitude
        pose = np.array([[best.x, best.y, best.heading_deg, a.tilt_deg, a.roll_deg, a.height_scale]])
        d = polished.fitness.distances(pose, off_map_m=math.inf)[0]
        explained = explained_share(d, polished.ranges_m, tolerance_m=model.tolerance_m, slope=model.tolerance_slope)
        centred = type(a)(a.tilt_deg - polished.centre[0], a.roll_deg - polished.centre[1], a.height_scale)
        att = attitude_sigmas(centred, polished.sigma)
    else:
        explained = _explained_unpolished(best, grid, points, model)
        att = 0.0
    return Evidence(score=float(best.score), margin=margin, chance_z=z, log10_nfa=nfa, explained=explained,
                    attitude_sigmas=att, points=int(len(points)))


def _explained_unpolished(best: Hypothesis, grid: MapGrid, points: np.ndarray, model: IntegrityModel) -> float:
    """The explained share of top-view points placed at ``best`` on ``grid``'s centre lines."""
    pts = np.asarray(points, float)
    if len(pts) == 0:
        return 0.0
    h = math.radians(best.heading_deg)
    c, s = math.cos(h), math.sin(h)
    world = pts @ np.array([[c, s], [-s, c]]) + [best.x, best.y]
    pad = 2
    dist = grid.distance_padded(pad)
    q = grid.world_to_cell(world) + pad
    inside = (q[:, 0] >= 0) & (q[:, 0] <= dist.shape[1] - 1) & (q[:, 1] >= 0) & (q[:, 1] <= dist.shape[0] - 1)
    d = np.full(len(pts), math.inf)
    d[inside] = bilinear(dist, q[inside])
    return explained_share(d, np.hypot(pts[:, 0], pts[:, 1]), tolerance_m=model.tolerance_m,
                           slope=model.tolerance_slope)
