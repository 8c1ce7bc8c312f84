"""The evidence behind a matcher's answer (:class:`~mapmatch.uncertainty.Evidence`): its
significance against chance placements, the share of the view it explains (loosely and
tightly), the share of the map in view that the frame shows, its margin over the best
separated rival, and the camera the polish needed."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from ..contracts import FeaturePixels
from ..fitness import PositionPrior
from ..fitness.cells import bilinear
from ..geometry import Camera
from ..grid import MapGrid
from ..result import Hypothesis
from ..uncertainty.integrity import (Evidence, IntegrityModel, attitude_sigmas, chance_scores, explained_share,
                                     forward_recall, log10_tests, significance)
from .assemble import second_of
from .observation import tilted
from .refine import Polished

__all__ = ["gather_evidence", "map_points"]


def map_points(grid: MapGrid, *, spacing_m: float = 0.04) -> np.ndarray:
    """World positions of the map's feature cells, thinned to about one per ``spacing_m``,
    shape (n, 2), metres (what the recall projects into the view)."""
    rows, cols = np.nonzero(grid.features)
    if len(rows) == 0:
        return np.zeros((0, 2))
    step = max(1, int(round(spacing_m / grid.cell_m)))
    keep = (rows % step == 0) | (cols % step == 0)  # lines along either axis keep their length
    keep &= (rows + cols) % step == 0
    xy = grid.cell_to_world(np.column_stack([cols[keep], rows[keep]]).astype(float))
    return np.asarray(xy, float)


def _unprioried(fit: Any) -> Any:
    """The objective without a position prior (chance placements far from a prediction
    would otherwise all look bad, and any answer significant)."""
    while isinstance(fit, PositionPrior):
        fit = fit.objective
    return fit


def gather_evidence(hyps: list[Hypothesis], *, separation_m: float, model: IntegrityModel, grid: MapGrid,
                    points: np.ndarray, polished: Polished | None, search: Any = None,
                    bounds: np.ndarray | None = None, headings: int = 1, camera: Camera | None = None,
                    features: FeaturePixels | None = None, mapped: np.ndarray | None = None) -> Evidence:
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
    camera : Camera, optional
        The nominal camera (with ``features`` and ``mapped``: the recall).
    features : FeaturePixels, optional
        The frame's feature pixels (their mask, or their pixels, and what is visible).
    mapped : ndarray, shape (n, 2), optional
        The map's feature points (:func:`map_points`), metres.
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
        tight = explained_share(d, polished.ranges_m, tolerance_m=model.tight_m, slope=model.tight_slope)
        centred = type(a)(a.tilt_deg - polished.centre[0], a.roll_deg - polished.centre[1], a.height_scale)
        att = attitude_sigmas(centred, polished.sigma)
    else:
        explained = _explained_unpolished(best, grid, points, model, model.tolerance_m, model.tolerance_slope)
        tight = _explained_unpolished(best, grid, points, model, model.tight_m, model.tight_slope)
        att = 0.0
    recall = math.nan
    if camera is not None and features is not None and mapped is not None:
        recall = _recall(best, camera, features, mapped, model)
    return Evidence(score=float(best.score), margin=margin, chance_z=z, log10_nfa=nfa, explained=explained,
                    attitude_sigmas=att, points=int(len(points)), tight=tight, recall=recall)


def _recall(best: Hypothesis, camera: Camera, features: FeaturePixels, mapped: np.ndarray,
            model: IntegrityModel) -> float:
    """The share of the map's features in view at ``best`` that the frame's pixels show."""
    near, far = model.recall_range_m
    rel = mapped - [best.x, best.y]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    pts = mapped[(dist >= near) & (dist <= far)]
    if len(pts) == 0:
        return math.nan
    a = best.attitude
    cam = camera
    if a is not None:
        cam = tilted(camera, (a.tilt_deg, a.roll_deg)).with_(height_m=camera.height_m * a.height_scale)
    uv, front = cam.project(pts, x=best.x, y=best.y, heading_deg=best.heading_deg)
    scale = max(int(features.scale), 1)
    mask = features.mask
    if mask is None:  # the pixels themselves, on a grid of the feature scale
        mask = np.zeros((camera.height // scale + 1, camera.width // scale + 1), bool)
        q = np.rint(np.asarray(features.uv, float) / scale).astype(np.int64)
        q = q[(q[:, 0] >= 0) & (q[:, 0] < mask.shape[1]) & (q[:, 1] >= 0) & (q[:, 1] < mask.shape[0])]
        mask[q[:, 1], q[:, 0]] = True
    if not np.any(mask):
        return 0.0
    # "within r of a feature pixel" is the mask dilated by a disk of radius r (a distance
    # transform would say the same at twenty times the cost)
    r = max(int(math.floor(model.recall_tolerance_px / scale)), 0)
    m8 = mask.view(np.uint8) if mask.dtype == bool else (np.asarray(mask) != 0).view(np.uint8)
    seen = cv2.dilate(m8, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    visible = features.visible if features.visible is not None and features.visible.shape == mask.shape else None
    return forward_recall(uv[front] / scale, seen, visible=visible)


def _explained_unpolished(best: Hypothesis, grid: MapGrid, points: np.ndarray, model: IntegrityModel,
                          tolerance_m: float, slope: float) -> float:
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
    return explained_share(d, np.hypot(pts[:, 0], pts[:, 1]), tolerance_m=tolerance_m, slope=slope)
