"""The oracle: can one image locate a frame at all? Exact visible line points, the exact
heading and an exhaustive search over the whole carpet; and the view checks built on it."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mapmatch.bench.metrics import SUCCESS_M
from mapmatch.errors import MapmatchError

__all__ = ["ORACLE_SPACING_M", "ORACLE_TIE", "oracle", "oracle_grid", "judge_view", "view_check"]

ORACLE_SPACING_M = 0.025
# eq. (11) values this close to the best are the same placement quality (the dense
# correlation's float noise is about 1e-7)
ORACLE_TIE = 1e-6


def oracle(grid: Any, points: np.ndarray, *, x: float, y: float, heading_deg: float) -> dict[str, float]:
    """Can one image locate this frame at all? Exact points, exact heading, exhaustive search.

    The frame is solvable when every best placement lies within 30 cm of the truth: a
    piece of line that fits equally well at several places of the field (a tie of eq. 11,
    within ``ORACLE_TIE``) has a best placement away from the truth, whichever of them a
    search happens to return first.

    Parameters
    ----------
    grid : MapGrid
        The map, searched over its whole ``search_bounds`` (the bench uses the carpet).
    points : ndarray, shape (n, 2)
        Exact visible line points in the camera ground frame, metres.
    x, y, heading_deg : float, keyword-only
        The true pose.

    Returns
    -------
    dict
        ``points`` (n), ``error_m`` (distance from the truth of the farthest best
        placement; inf with no points), ``ties`` (how many cells score the best) and
        ``solvable`` (1.0 when ``error_m`` is within 30 cm, else 0.0).
    """
    from mapmatch.fitness import Fitness
    from mapmatch.search import Exhaustive

    pts = np.asarray(points, float).reshape(-1, 2)
    if len(pts) == 0:
        return {"points": 0, "error_m": float("inf"), "ties": 0, "solvable": 0.0}
    try:
        fit = Fitness(grid, pts, heading_deg=float(heading_deg), mode="nearest")
    except MapmatchError:  # no point within the fitness radius
        return {"points": len(pts), "error_m": float("inf"), "ties": 0, "solvable": 0.0}
    best = Exhaustive().maximise(fit, grid.search_bounds)
    cells, values = best.samples
    tied = cells[values >= best.value - ORACLE_TIE]
    err = float(np.hypot(tied[:, 0] - x, tied[:, 1] - y).max())
    return {"points": int(len(pts)), "error_m": err, "ties": int(len(tied)), "solvable": float(err <= SUCCESS_M)}


def oracle_grid(field_: Any) -> Any:
    """The map the oracle searches: the whole carpet (it judges the view, not a search box)."""
    from ..mapsource import FieldMap

    return FieldMap(field_, search_margin_m=field_.border).grid()


def judge_view(field_: Any, grid: Any, camera: Any, *, x: float, y: float, heading_deg: float,
               occluders: Sequence[tuple[float, float, float]] | None = None) -> dict[str, float]:
    """The :func:`oracle`'s verdict on what ``camera`` at the pose sees of the field's lines
    (``occluders``: other robots, ``(x, y, heading_deg)``), on ``grid`` (:func:`oracle_grid`)."""
    from ..sim import visible_line_points

    pts = visible_line_points(field_, camera, x=x, y=y, heading_deg=heading_deg, spacing_m=ORACLE_SPACING_M,
                              max_range_m=4.5, occluders=occluders)
    return oracle(grid, pts, x=x, y=y, heading_deg=heading_deg)


def view_check(field_: Any, camera: Any) -> Any:
    """``check(x, y, heading_deg) -> bool``: whether the :func:`oracle` locates a camera
    ``camera`` at that pose from the field's lines it sees (no other robots in the way).

    In sequence mode the robot starts, and kidnaps put it, only where this holds: a kidnap
    tests how soon the tracker notices and finds the robot again, which no localiser can
    do while the view shows no usable line (the robot would have to turn first).
    """
    grid = oracle_grid(field_)

    def check(x: float, y: float, heading_deg: float) -> bool:
        return judge_view(field_, grid, camera, x=x, y=y, heading_deg=heading_deg)["solvable"] > 0

    return check
