"""Where a track may start: a region (a half of the field, a box) or a pose, as a team's game
state knows it (a robot walks onto its own half at kick-off, or is put down at a set place).

Without a compass the first global search leaves the map's twins equal; the start region
picks the one that stands inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import MapmatchError
from ..geometry import angle_diff_deg

__all__ = ["StartRegion", "start_region"]

_HALVES = ("own_half", "opponent_half")


@dataclass(frozen=True)
class StartRegion:
    """A box the camera starts in, or a pose it starts near.

    Attributes
    ----------
    box : ndarray, shape (2, 2), or None
        ``[[xmin, xmax], [ymin, ymax]]``, metres, map frame.
    pose : (x, y, heading_deg) or None
        A start pose; with it, the hypothesis nearest to it (metres, plus a metre per
        ``deg_per_m`` degrees of heading) is the one kept.
    deg_per_m : float
        How many degrees of heading weigh as much as a metre, when comparing with ``pose``.
    """

    box: np.ndarray | None = None
    pose: tuple[float, float, float] | None = None
    deg_per_m: float = 45.0

    def admits(self, pose: Sequence[float]) -> bool:
        """Whether ``(x, y, heading)`` lies in the box (always, without one)."""
        if self.box is None:
            return True
        return bool(self.box[0, 0] <= pose[0] <= self.box[0, 1] and self.box[1, 0] <= pose[1] <= self.box[1, 1])

    def chosen(self, hyps: list[Any]) -> list[Any]:
        """The hypotheses (anything with a ``pose``) the region leaves, best first: those in the
        box, or the one nearest the start pose; all of them when none fits (the region then
        says nothing)."""
        if self.pose is not None:
            px, py, ph = self.pose

            def cost(h: Any) -> float:
                return math.hypot(h.pose[0] - px, h.pose[1] - py) + abs(float(angle_diff_deg(h.pose[2], ph))) / self.deg_per_m

            return [min(hyps, key=cost)] if hyps else hyps
        inside = [h for h in hyps if self.admits(h.pose)]
        return inside or hyps


def start_region(spec: Any, extent: np.ndarray | None = None) -> StartRegion | None:
    """A :class:`StartRegion` from what a caller says.

    Parameters
    ----------
    spec : None, str, sequence or StartRegion
        ``"own_half"`` (the half of the map below its centre in x: on a soccer field, the
        half of the goal at −x), ``"opponent_half"``, four numbers ``(xmin, xmax, ymin,
        ymax)`` (metres), three numbers ``(x, y, heading_deg)`` (a start pose), or a region.
    extent : ndarray, shape (2, 2), or None
        The map's ``[[xmin, xmax], [ymin, ymax]]`` (for the halves).

    Raises
    ------
    MapmatchError
        On anything else.
    """
    if spec is None or isinstance(spec, StartRegion):
        return spec
    if isinstance(spec, str):
        key = spec.strip().lower().replace("-", "_").replace(" ", "_")
        if key in _HALVES:
            if extent is None:
                raise MapmatchError(f"start region {spec!r} needs a map with an extent")
            mid = 0.5 * (float(extent[0, 0]) + float(extent[0, 1]))
            xs = [float(extent[0, 0]), mid] if key == "own_half" else [mid, float(extent[0, 1])]
            return StartRegion(box=np.array([xs, [float(extent[1, 0]), float(extent[1, 1])]]))
        try:
            spec = [float(v) for v in spec.split(",")]
        except ValueError:
            raise MapmatchError(f"start region must be own_half, opponent_half, XMIN,XMAX,YMIN,YMAX or X,Y,HEADING, "
                                f"got {spec!r}") from None
    try:
        v = [float(a) for a in spec]
    except (TypeError, ValueError):
        raise MapmatchError(f"start region must be own_half, opponent_half, (xmin, xmax, ymin, ymax) or "
                            f"(x, y, heading_deg), got {spec!r}") from None
    if not all(math.isfinite(a) for a in v) or len(v) not in (3, 4):
        raise MapmatchError(f"start region must be 4 finite numbers (a box) or 3 (a pose), got {spec!r}")
    if len(v) == 3:
        return StartRegion(pose=(v[0], v[1], v[2]))
    if v[0] > v[1] or v[2] > v[3]:
        raise MapmatchError(f"start region box must be (xmin, xmax, ymin, ymax) with min ≤ max, got {spec!r}")
    return StartRegion(box=np.array([[v[0], v[1]], [v[2], v[3]]]))
