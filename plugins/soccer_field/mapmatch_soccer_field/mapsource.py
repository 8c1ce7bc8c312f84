"""The soccer field as a map grid: line cells from the painted geometry and ``w`` of eq. 8."""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np

from mapmatch.grid import MapGrid

from .field import FieldModel

__all__ = ["FieldMap"]


@dataclass(frozen=True)
class FieldMap:
    """Rasterise a :class:`FieldModel` on the carpet (the paper: 208 × 148 cells of 5 cm).

    A cell is a line cell when its centre lies on the paint (within half a line width of
    a line centre). Lines at x = 0, ±4.5 and y = ±3 sit on cell edges, so the two cells
    either side of them are line cells and ``w`` is symmetric about every line.

    Parameters
    ----------
    field : FieldModel
        The field geometry.
    cell_m : float
        Cell size, metres (the paper: 0.05).
    max_d : float
        Largest tolerated distance of eq. 8, in cells (the paper: 10).
    power : float
        Exponent of eq. 8 (the paper: 4).
    search_margin_m : float
        How far beyond the outer lines the camera may stand (the paper: 0, i.e. the
        180 × 120 = 21 600 field cells).
    goal_frame : bool
        Add the goals' ground bars (:meth:`FieldModel.goal_frame_segments`) as optional
        features (:attr:`~mapmatch.grid.MapGrid.optional`): white bars that fit where
        they are, and are not missed where a field has none.
    """

    field: FieldModel
    cell_m: float = 0.05
    max_d: float = 10.0
    power: float = 4.0
    search_margin_m: float = 0.0
    goal_frame: bool = False

    def grid(self) -> MapGrid:
        """The map grid (computed once per instance)."""
        return self._grid

    def cache_key(self) -> dict[str, Any]:
        """What the grid is built from: the field's geometry and the rasterisation."""
        return {"field": dataclasses.asdict(self.field), "cell_m": self.cell_m, "max_d": self.max_d,
                "power": self.power, "search_margin_m": self.search_margin_m, "goal_frame": self.goal_frame}

    def cache_files(self) -> list[str]:
        """The modules that build the grid (this one and the field's geometry)."""
        return [__file__, inspect.getfile(type(self.field))]

    def at_resolution(self, cell_m: float) -> "FieldMap":
        """The same map on another cell size, with ``max_d`` kept in metres."""
        return replace(self, cell_m=cell_m, max_d=self.max_d * self.cell_m / cell_m)

    @cached_property
    def _grid(self) -> MapGrid:
        carpet = self.field.carpet
        cols = int(round((carpet[0, 1] - carpet[0, 0]) / self.cell_m))
        rows = int(round((carpet[1, 1] - carpet[1, 0]) / self.cell_m))
        origin = (float(carpet[0, 0]), float(carpet[1, 0]))
        xs = origin[0] + (np.arange(cols) + 0.5) * self.cell_m
        ys = origin[1] + (np.arange(rows) + 0.5) * self.cell_m
        centres = np.stack(np.meshgrid(xs, ys), axis=-1)  # (rows, cols, 2)
        # 1e-6 m of slack: centres exactly on the paint's edge count as paint
        lines = self.field.distance_to_centrelines(centres) <= self.field.line_width / 2 + 1e-6
        bars = None
        if self.goal_frame:
            reach = max(self.field.goal_bar_diameter / 2, self.cell_m / 2) + 1e-6
            bars = self.field.distance_to_goal_frame(centres) <= reach
        m = self.search_margin_m
        bounds = self.field.bounds + np.array([[-m, m], [-m, m]])
        return MapGrid.from_features(
            lines, cell_m=self.cell_m, origin=origin, search_bounds=bounds,
            max_d=self.max_d, power=self.power,
            meta={"map": "soccer_field", "field": self.field.name}, optional=bars,
        )

