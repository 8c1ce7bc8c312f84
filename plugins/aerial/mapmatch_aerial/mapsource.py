"""The orthophoto as a map source: edges, oriented weights and a two-level pyramid.

Edges are found once, at the fine working resolution (where roads and field
boundaries are one or two cells wide), and *pooled* to the coarse search level: a coarse
cell is an edge when any fine cell inside is, with the direction of the strongest one.
Computing edges on a downsampled image instead loses every road (measured: cross-epoch
success 57–83 % → 100 %, see ``docs/aerial.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mapmatch.errors import MapError
from mapmatch.grid import MapGrid

from .features import EdgeExtractor, EdgeField, orientation_weights
from .fitness import LevelMap
from .georef import GeoRaster

__all__ = ["WeightSettings", "OrthoMap", "pool_edges"]


@dataclass(frozen=True)
class WeightSettings:
    """Equation (8) and its orientation extension, per pyramid level.

    Parameters
    ----------
    max_d : float
        Largest tolerated distance to a map edge, cells (eq. 8's ``max(d)``).
    power : float
        Eq. 8's exponent.
    beta : float
        Direction weight (0 = plain eq. 8; 1 = times ``cos²`` of the direction difference).
    miss : float
        Weight far from any edge and outside the map (the paper: −1; −0.25 measured better
        across seasons, where many edges of the camera have no counterpart in the map).
    """

    max_d: float = 6.0
    power: float = 2.0
    beta: float = 1.0
    miss: float = -0.25
    straight: float = 1.0
    straight_floor: float = 0.2


def pool_edges(edges: EdgeField, factor: int) -> EdgeField:
    """Max-pool an edge field by an integer factor (the strongest edge cell of each block).

    Parameters
    ----------
    edges : EdgeField, shape (rows, cols)
    factor : int

    Returns
    -------
    EdgeField, shape (ceil(rows / factor), ceil(cols / factor))
    """
    f = int(factor)
    if f <= 1:
        return edges
    r, c = edges.mask.shape
    R, C = -(-r // f), -(-c // f)
    s = np.full((R * f, C * f), -1.0, np.float32)
    s[:r, :c] = np.where(edges.mask, edges.strength, -1.0)
    th = np.zeros((R * f, C * f), np.float32)
    th[:r, :c] = edges.theta
    blocks = s.reshape(R, f, C, f).transpose(0, 2, 1, 3).reshape(R, C, f * f)
    k = np.argmax(blocks, axis=2)[..., None]
    best = np.take_along_axis(blocks, k, 2)[..., 0]
    theta = np.take_along_axis(th.reshape(R, f, C, f).transpose(0, 2, 1, 3).reshape(R, C, f * f), k, 2)[..., 0]
    return EdgeField(best >= 0, theta, np.maximum(best, 0.0))


@dataclass
class OrthoMap:
    """An orthophoto ready for matching: fine edges and levels built on demand (cached).

    Parameters
    ----------
    raster : GeoRaster
        The map at the fine working resolution.
    extractor : EdgeExtractor
    weights : WeightSettings
    pool : bool
        Coarse levels pool the fine edges (default). False finds edges on a downsampled
        image instead (kept to measure what pooling buys).
    """

    raster: GeoRaster
    extractor: EdgeExtractor = field(default_factory=EdgeExtractor)
    weights: WeightSettings = field(default_factory=WeightSettings)
    pool: bool = True

    def __post_init__(self) -> None:
        self._levels: dict[int, LevelMap] = {}
        self._edges: EdgeField | None = None
        self._grid: MapGrid | None = None

    @property
    def cell_m(self) -> float:
        """Fine cell size, metres."""
        return self.raster.cell_m

    @property
    def edges(self) -> EdgeField:
        """Fine edges of the map (north-up)."""
        if self._edges is None:
            self._edges = self.extractor.extract(self.raster.data, self.raster.valid)
            if self._edges.mask.sum() < 20:
                raise MapError(f"map {self.raster.name} has no usable edges (uniform image?)")
        return self._edges

    def level(self, factor: int) -> LevelMap:
        """The pyramid level ``factor`` × the fine cell (1 = fine), built once."""
        f = int(factor)
        if f not in self._levels:
            if self.pool or f == 1:
                e = pool_edges(self.edges, f)
            else:
                r = self.raster.resampled(self.cell_m * f)
                e = self.extractor.extract(r.data, r.valid)
            w = self.weights
            ew = None if w.straight <= 0 else w.straight_floor + e.straightness() ** w.straight
            ow = orientation_weights(e, max_d=w.max_d, power=w.power, beta=w.beta, miss=w.miss, edge_weight=ew)
            cell = self.cell_m * f
            origin = (self.raster.left, self.raster.top - e.mask.shape[0] * cell)
            self._levels[f] = LevelMap(ow, cell_m=cell, origin=origin, pad=2, miss=w.miss)
        return self._levels[f]

    def grid(self) -> MapGrid:
        """The fine level as a core :class:`~mapmatch.grid.MapGrid` (plain eq. 8 weights)."""
        if self._grid is None:
            lv = self.level(1)
            feats = self.edges.mask[::-1]
            self._grid = MapGrid(np.ascontiguousarray(feats), np.ascontiguousarray(lv.weights.w),
                                 self.cell_m, lv.origin, self.raster.bounds.copy(), outside=self.weights.miss,
                                 meta={"name": self.raster.name, "crs": self.raster.crs.to_string(),
                                       **self.raster.meta})
        return self._grid

    def coarse_factor(self, footprint_m: float, *, cells_across: float = 45.0, lo: int = 2, hi: int = 4) -> int:
        """Coarse level factor so that the camera's footprint spans about ``cells_across`` cells."""
        f = int(round(footprint_m / (cells_across * self.cell_m)))
        return int(min(max(f, lo), hi))

    def describe(self) -> dict[str, Any]:
        """Facts for reports."""
        rows, cols = self.raster.shape
        return {"name": self.raster.name, "cells": [cols, rows], "cell_m": self.cell_m,
                "crs": self.raster.crs.to_string(), "frame": self.raster.meta.get("frame", ""),
                "area_km2": round(rows * cols * self.cell_m ** 2 / 1e6, 3)}


def working_cell_m(native_m: float, camera: Any, *, requested: float | None = None) -> float:
    """The fine working cell: the map's pixel or the camera's ground sampling, whichever is coarser.

    Parameters
    ----------
    native_m : float
        The map's pixel size, metres.
    camera : Camera
        Its ground sampling distance at the image centre sets the finest useful cell.
    requested : float, optional
        An explicit cell size (the ``cell_m`` option) wins.
    """
    if requested is not None:
        return float(requested)
    gsd = camera.height_m / (camera.fy * max(math.sin(math.radians(camera.tilt_deg)), 0.2))
    return float(max(native_m, gsd))
