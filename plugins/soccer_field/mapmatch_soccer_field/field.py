"""Soccer field geometry (``conventions.md``): the painted lines as segments and circles.

Field frame: origin at the centre spot, +x along the long axis, +y to the left,
metres. Line coordinates are the centres of the painted (5 cm) lines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mapmatch.errors import MapError

__all__ = ["FieldModel", "FIELDS", "field_model"]


@dataclass(frozen=True)
class FieldModel:
    """Dimensions of a soccer field, metres.

    Attributes
    ----------
    name : str
        Model name (``"spl"``, ``"kidsize"``).
    length, width : float
        Between the outer line centres (x and y extent).
    border : float
        Carpet beyond the outer lines.
    line_width : float
        Width of the painted lines.
    circle_diameter : float
        Centre circle diameter (of the line centre).
    penalty_depth, penalty_width : float
        Penalty area.
    goal_area_depth, goal_area_width : float
        Goal area (0 when the rules have none).
    penalty_mark : float
        Distance of the penalty mark's centre from the goal line.
    mark_size : float
        Arm length of the penalty cross and length of the centre dash.
    goal_width : float
        Distance between the goal posts' centres.
    post_diameter, goal_height, goal_depth : float
        Goal posts and net frame.
    goal_bar_diameter : float
        Diameter of the goal frame's bars; the white ones lying on the ground behind the
        goal line (:meth:`goal_frame_segments`) look like paint to a camera.
    """

    name: str
    length: float = 9.0
    width: float = 6.0
    border: float = 0.7
    line_width: float = 0.05
    circle_diameter: float = 1.5
    penalty_depth: float = 1.65
    penalty_width: float = 4.0
    goal_area_depth: float = 0.6
    goal_area_width: float = 2.2
    penalty_mark: float = 1.3
    mark_size: float = 0.1
    goal_width: float = 1.6
    post_diameter: float = 0.1
    goal_height: float = 0.8
    goal_depth: float = 0.5
    goal_bar_diameter: float = 0.04

    def __post_init__(self) -> None:
        for k in ("length", "width", "line_width", "circle_diameter"):
            if not getattr(self, k) > 0:
                raise MapError(f"field '{self.name}': {k} must be positive")
        if self.border < 0:
            raise MapError(f"field '{self.name}': border must not be negative")

    # ---------------------------------------------------------------- lines
    def segments(self) -> np.ndarray:
        """Straight line centres as segments ``[[x0, y0, x1, y1], ...]``, shape (k, 4), metres."""
        L, W = self.length / 2, self.width / 2
        s = [
            [-L, -W, L, -W], [-L, W, L, W],      # touch lines
            [-L, -W, -L, W], [L, -W, L, W],      # goal lines
            [0.0, -W, 0.0, W],                   # halfway line
            [-self.mark_size / 2, 0.0, self.mark_size / 2, 0.0],  # centre mark (dash across)
        ]
        for sx in (-1.0, 1.0):
            s += self._box(sx, self.penalty_depth, self.penalty_width)
            if self.goal_area_depth > 0:
                s += self._box(sx, self.goal_area_depth, self.goal_area_width)
            mx = sx * (L - self.penalty_mark)
            h = self.mark_size / 2
            s += [[mx - h, 0.0, mx + h, 0.0], [mx, -h, mx, h]]
        return np.array(s, dtype=float)

    def _box(self, sx: float, depth: float, width: float) -> list[list[float]]:
        L = self.length / 2
        x0, x1, hw = sx * L, sx * (L - depth), width / 2
        return [[x1, -hw, x1, hw], [x0, -hw, x1, -hw], [x0, hw, x1, hw]]

    def goal_frame_segments(self) -> np.ndarray:
        """The goals' ground bars (back and sides, behind each goal line) as segments
        ``[[x0, y0, x1, y1], ...]``, shape (6, 4), metres. Not paint: not every field's goals
        have them, so maps use them as optional features."""
        L, g, dp = self.length / 2, self.goal_width / 2, self.goal_depth
        s = []
        for sx in (-1.0, 1.0):
            xb = sx * (L + dp)
            s += [[xb, -g, xb, g], [sx * L, -g, xb, -g], [sx * L, g, xb, g]]
        return np.array(s, dtype=float)

    def circles(self) -> np.ndarray:
        """Circles as ``[[cx, cy, radius], ...]``, shape (k, 3), metres."""
        return np.array([[0.0, 0.0, self.circle_diameter / 2]])

    def goal_posts(self) -> np.ndarray:
        """Goal post centres ``[[x, y], ...]``, shape (4, 2), metres."""
        L, g = self.length / 2, self.goal_width / 2
        return np.array([[-L, -g], [-L, g], [L, -g], [L, g]])

    @property
    def carpet(self) -> np.ndarray:
        """``[[xmin, xmax], [ymin, ymax]]`` of the carpet (field plus border), metres."""
        L, W, b = self.length / 2, self.width / 2, self.border
        return np.array([[-L - b, L + b], [-W - b, W + b]])

    @property
    def bounds(self) -> np.ndarray:
        """``[[xmin, xmax], [ymin, ymax]]`` between the outer lines, metres."""
        L, W = self.length / 2, self.width / 2
        return np.array([[-L, L], [-W, W]])

    # ------------------------------------------------------------- distance
    def distance_to_centrelines(self, xy: np.ndarray) -> np.ndarray:
        """Distance from ground points to the nearest line centre, metres.

        Parameters
        ----------
        xy : ndarray, shape (..., 2)
            Points in the field frame, metres.

        Returns
        -------
        d : ndarray, shape (...)
        """
        p = np.asarray(xy, dtype=float)
        best = _distance_to_segments(p, self.segments())
        for cx, cy, r in self.circles():
            best = np.minimum(best, np.abs(np.hypot(p[..., 0] - cx, p[..., 1] - cy) - r))
        return best

    def distance_to_goal_frame(self, xy: np.ndarray) -> np.ndarray:
        """Distance from ground points to the nearest goal ground bar's centre line
        (:meth:`goal_frame_segments`), metres, shape (...)."""
        return _distance_to_segments(np.asarray(xy, dtype=float), self.goal_frame_segments())

    def distance_to_paint(self, xy: np.ndarray) -> np.ndarray:
        """Distance from ground points to the nearest painted line (0 on the paint), metres."""
        return np.maximum(self.distance_to_centrelines(xy) - self.line_width / 2, 0.0)


def _distance_to_segments(p: np.ndarray, segments: np.ndarray) -> np.ndarray:
    best = np.full(p.shape[:-1], np.inf)
    for x0, y0, x1, y1 in segments:
        best = np.minimum(best, _segment_distance(p, x0, y0, x1, y1))
    return best


def _segment_distance(p: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    dx, dy = x1 - x0, y1 - y0
    L2 = dx * dx + dy * dy
    px, py = p[..., 0] - x0, p[..., 1] - y0
    t = np.clip((px * dx + py * dy) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(px.shape)
    return np.hypot(px - t * dx, py - t * dy)


FIELDS: dict[str, FieldModel] = {
    "spl": FieldModel("spl"),
    "kidsize": FieldModel(
        "kidsize", border=1.0, penalty_depth=2.0, penalty_width=5.0,
        goal_area_depth=1.0, goal_area_width=3.0, penalty_mark=1.5,
        goal_width=2.6, post_diameter=0.1, goal_height=1.2, goal_depth=0.6,
    ),
}


def field_model(name: str) -> FieldModel:
    """The named field model.

    Raises
    ------
    MapError
        For an unknown name (the message lists the known ones).
    """
    try:
        return FIELDS[name]
    except (KeyError, TypeError):  # TypeError: not a name at all (a list, a dict)
        raise MapError(f"unknown field {name!r}; known fields: {', '.join(sorted(FIELDS))}") from None
