"""The map's symmetric twins: rotations of the map onto itself (a soccer field's 180°)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_deg
from ..grid import MapGrid

__all__ = ["Symmetry", "map_symmetries"]


@dataclass(frozen=True)
class Symmetry:
    """A rotation of the map onto itself: ``angle_deg`` about ``centre`` (map frame, metres).

    A pose ``(x, y, h)`` and its twin ``(c + R(a)·((x, y) − c), h + a)`` see the same map.
    """

    angle_deg: float
    centre: tuple[float, float]

    def twin(self, pose: np.ndarray) -> np.ndarray:
        """The twin of ``pose`` = ``(x, y, heading_deg)``, shape (3,)."""
        a = math.radians(self.angle_deg)
        c = np.asarray(self.centre, float)
        d = np.asarray(pose[:2], float) - c
        xy = c + np.array([math.cos(a) * d[0] - math.sin(a) * d[1], math.sin(a) * d[0] + math.cos(a) * d[1]])
        return np.array([xy[0], xy[1], wrap_deg(float(pose[2]) + self.angle_deg)])


def map_symmetries(grid: MapGrid, *, tolerance: float = 0.02, samples: int = 200) -> tuple[Symmetry, ...]:
    """Rotations by 90°, 180° or 270° about the grid's centre that map ``w`` onto itself.

    A soccer field gives its 180° rotation; an orthophoto gives none.

    Parameters
    ----------
    grid : MapGrid
        The map.
    tolerance : float, keyword-only
        Largest mean absolute difference of ``w`` (in [−1, 1] units) that still counts as
        the same map.
    samples : int, keyword-only
        Cells tested per axis (a lattice, so that large maps stay cheap).
    """
    rows, cols = grid.shape
    r = np.linspace(0, rows - 1, min(rows, samples)).astype(np.int64)
    c = np.linspace(0, cols - 1, min(cols, samples)).astype(np.int64)
    cc, rr = (a.ravel() for a in np.meshgrid(c, r))
    xy = grid.cell_to_world(np.column_stack([cc, rr]))
    ext = grid.extent
    centre = np.array([ext[0].mean(), ext[1].mean()])
    found = []
    for angle in (180.0, 90.0, 270.0):
        a = math.radians(angle)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        idx = np.rint(grid.world_to_cell(centre + (xy - centre) @ rot.T)).astype(np.int64)
        inside = (idx[:, 0] >= 0) & (idx[:, 0] < cols) & (idx[:, 1] >= 0) & (idx[:, 1] < rows)
        if inside.mean() < 0.99:
            continue  # the rotated grid does not cover itself (not square, for 90°)
        moved = grid.weights[idx[inside, 1], idx[inside, 0]]
        if float(np.mean(np.abs(moved - grid.weights[rr[inside], cc[inside]]))) <= tolerance:
            found.append(Symmetry(angle, (float(centre[0]), float(centre[1]))))
    return tuple(found)
