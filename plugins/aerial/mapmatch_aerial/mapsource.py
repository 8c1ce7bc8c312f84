"""The orthophoto as a map source: edges, oriented weights and a two-level pyramid.

Edges are found once, at the fine working resolution (where roads and field
boundaries are one or two cells wide), and *pooled* to the coarse search level: a coarse
cell is an edge when any fine cell inside is, with the direction of the strongest one.
Computing edges on a downsampled image instead loses every road (measured: cross-epoch
success 57–83 % → 100 %, see ``docs/aerial.md``).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import cv2
import numpy as np

from mapmatch.bench.progress import progress
from mapmatch.cache import MapCache
from mapmatch.errors import MapError
from mapmatch.grid import MapGrid, eq8_weights

from .features import EdgeExtractor, EdgeField, OrientedWeights, orientation_weights
from .fitness import LevelMap
from .georef import GeoRaster
from .keypoints import KeypointSettings, MapKeypoints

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
        Weight far from any edge of the map (the paper: −1; −0.25 measured better across
        seasons, where many edges of the camera have no counterpart in the map).
    unknown : float
        Weight where the map has no data (holes: trees and water missing from a survey's
        point cloud) and outside the map: 0 neither rewards nor penalises what the map does
        not show, so a view that covers holes or reaches past the map's edge is scored on what
        overlaps.
    """

    max_d: float = 6.0
    power: float = 2.0
    beta: float = 1.0
    miss: float = -0.25
    unknown: float = 0.0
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
    """An orthophoto ready for matching: fine edges and pyramid levels, built once (or read
    back from the on-disk cache).

    Parameters
    ----------
    raster : GeoRaster
        The map (or the window of it a search needs) at the fine working resolution.
    extractor : EdgeExtractor
    weights : WeightSettings
    pool : bool
        Coarse levels pool the fine edges (default). False finds edges on a downsampled
        image instead (kept to measure what pooling buys).
    cache : MapCache or None
        Where the edges and levels are stored, keyed by :meth:`cache_key` (the raster's
        digest and the settings) and the code that builds them: a second matcher on the
        same map (another process, another day) reads them back. None: build every time.

    Notes
    -----
    A :class:`~mapmatch.contracts.CacheableMapSource`: :meth:`cache_key` and
    :meth:`cache_files` name what its grids are built from.
    """

    raster: GeoRaster
    extractor: EdgeExtractor = field(default_factory=EdgeExtractor)
    weights: WeightSettings = field(default_factory=WeightSettings)
    pool: bool = True
    cache: MapCache | None = None

    def __post_init__(self) -> None:
        self._levels: dict[int, LevelMap] = {}
        self._features: dict[int, np.ndarray] = {}
        self._edges: EdgeField | None = None
        self._grid: MapGrid | None = None
        self._key: dict[str, Any] | None = None
        self._distances: dict[int, np.ndarray] = {}
        self._keypoints: dict[tuple[float, KeypointSettings], MapKeypoints] = {}
        self._kp_lock = threading.Lock()

    @property
    def cell_m(self) -> float:
        """Fine cell size, metres."""
        return self.raster.cell_m

    def cache_key(self) -> dict[str, Any]:
        """What the edges and levels are built from: the raster's cells and the settings."""
        if self._key is None:
            self._key = {"source": "OrthoMap", "raster": self.raster.digest(),
                         "extractor": dataclasses.asdict(self.extractor),
                         "weights": dataclasses.asdict(self.weights), "pool": self.pool}
        return self._key

    def cache_files(self) -> list[str]:
        """The modules that build the edges and weights."""
        from . import features

        return [__file__, features.__file__, inspect.getfile(eq8_weights)]

    @property
    def edges(self) -> EdgeField:
        """Fine edges of the map (north-up)."""
        if self._edges is None:
            def build() -> dict[str, np.ndarray]:
                e = self.extractor.extract(self.raster.data, self.raster.valid)
                return {"mask": e.mask, "theta": e.theta, "strength": e.strength}

            a = self._cached({"part": "edges"}, build)
            self._edges = EdgeField(a["mask"], a["theta"], a["strength"])
            if self._edges.mask.sum() < 20:
                raise MapError(f"map {self.raster.name} has no usable edges (uniform image?)")
        return self._edges

    def level(self, factor: int) -> LevelMap:
        """The pyramid level ``factor`` × the fine cell (1 = fine), built once."""
        f = int(factor)
        if f not in self._levels:
            a = self._cached({"part": "level", "factor": f}, lambda: self._build_level(f))
            ow = OrientedWeights(a["w0"], a["w1"], a["w2"], a["w"])
            cell = self.cell_m * f
            origin = (self.raster.left, self.raster.top - a["w"].shape[0] * cell)
            self._features[f] = a["features"]
            self._levels[f] = LevelMap(ow, cell_m=cell, origin=origin, pad=2, miss=self.weights.unknown)
        return self._levels[f]

    def prepare(self, factors: Iterable[int], *, show_progress: bool | None = None) -> None:
        """Build (or read back) the levels ``factors`` now, with a progress bar on a terminal
        when the map is large (more than 4 million cells)."""
        todo = [int(f) for f in dict.fromkeys(factors) if int(f) not in self._levels]
        big = self.raster.valid.size > 4e6
        on = (None if big else False) if show_progress is None else bool(show_progress)
        for f in progress(todo, desc=f"preparing {Path(self.raster.name).name}", enabled=on):
            self.level(f)

    def keypoints(self, cell_m: float, settings: KeypointSettings) -> MapKeypoints:
        """The map's local features at ``cell_m`` (the working raster, or a coarser resampling
        of it), for the fine stage: one :class:`~mapmatch_aerial.keypoints.MapKeypoints` per
        cell and settings, shared by every matcher on this map; its tiles are found on first
        use (and stored in the cache)."""
        key = (round(float(cell_m), 9), settings)
        with self._kp_lock:
            kp = self._keypoints.get(key)
            if kp is None:
                r = self.raster if cell_m <= self.cell_m * (1 + 1e-6) else self.raster.resampled(float(cell_m))
                cached = None
                if self.cache is not None:
                    from . import keypoints as kp_module

                    base = {**self.cache_key(), "cell_m": float(r.cell_m)}
                    cached = lambda part, build: self.cache.arrays({**base, **part}, build,  # noqa: E731
                                                                   code=[kp_module.__file__])
                kp = MapKeypoints(r.data, r.valid, left=r.left, top=r.top, cell_m=r.cell_m, settings=settings,
                                  cached=cached)
                self._keypoints[key] = kp
        return kp

    def grid(self) -> MapGrid:
        """The fine level as a core :class:`~mapmatch.grid.MapGrid` (plain eq. 8 weights)."""
        if self._grid is None:
            lv = self.level(1)
            self._grid = MapGrid(np.ascontiguousarray(self._features[1]), np.ascontiguousarray(lv.weights.w),
                                 self.cell_m, lv.origin, self.raster.bounds.copy(), outside=self.weights.miss,
                                 meta={"name": self.raster.name, "crs": self.raster.frame.name,
                                       "map_crs": self.raster.frame.source_name, **self.raster.meta})
        return self._grid

    def edge_distance(self, pad: int) -> np.ndarray:
        """Distance from every fine cell to the nearest fine edge cell, metres, rows growing
        with +y (as :meth:`grid`), padded by ``pad`` cells of a distance beyond any weight's
        reach (a point off the map pulls no way). Built once (or read back from the cache);
        float32, read-only. The edges are thin already: no skeleton is needed."""
        if pad not in self._distances:  # two threads may both build it: harmless, the same array
            def build() -> dict[str, np.ndarray]:
                src = np.where(self.edges.mask[::-1], 0, 255).astype(np.uint8)
                d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
                return {"distance": (d * self.cell_m).astype(np.float32)}

            d = self._cached({"part": "edge_distance"}, build)["distance"]
            far = 4.0 * self.weights.max_d * self.cell_m
            a = np.pad(np.minimum(d, far), int(pad), constant_values=far).astype(np.float32)
            a.setflags(write=False)
            self._distances[pad] = a
        return self._distances[pad]

    def coarse_factor(self, footprint_m: float, *, cells_across: float = 45.0, lo: int = 2, hi: int = 4) -> int:
        """Coarse level factor so that the camera's footprint spans about ``cells_across`` cells."""
        f = int(round(footprint_m / (cells_across * self.cell_m)))
        return int(min(max(f, lo), hi))

    def describe(self) -> dict[str, Any]:
        """Facts for reports."""
        rows, cols = self.raster.shape
        return {"name": self.raster.name, "cells": [cols, rows], "cell_m": self.cell_m,
                "crs": self.raster.frame.name, "frame": self.raster.meta.get("frame", ""),
                "area_km2": round(rows * cols * self.cell_m ** 2 / 1e6, 3)}

    # ------------------------------------------------------------ internals
    def _cached(self, part: dict[str, Any], build: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        if self.cache is None:
            return build()
        return self.cache.arrays({**self.cache_key(), **part}, build, code=self.cache_files())

    def _build_level(self, f: int) -> dict[str, np.ndarray]:
        if self.pool or f == 1:
            e = pool_edges(self.edges, f)
        else:
            r = self.raster.resampled(self.cell_m * f)
            e = self.extractor.extract(r.data, r.valid)
        w = self.weights
        ew = None if w.straight <= 0 else w.straight_floor + e.straightness() ** w.straight
        ow = orientation_weights(e, max_d=w.max_d, power=w.power, beta=w.beta, miss=w.miss, edge_weight=ew)
        # no data far from any edge: unknown, not a miss (rows grow with +y in the weights)
        hole = (~_block_valid(self.raster.valid, f, e.mask.shape))[::-1] & (ow.w0 < 0)
        w0 = np.where(hole, np.float32(w.unknown), ow.w0).astype(np.float32)
        w1 = np.where(hole, np.float32(0.0), ow.w1).astype(np.float32)
        w2 = np.where(hole, np.float32(0.0), ow.w2).astype(np.float32)
        # the level's edge cells, rows growing with +y (as the MapGrid's features)
        return {"w0": w0, "w1": w1, "w2": w2, "w": ow.w, "features": np.ascontiguousarray(e.mask[::-1])}


def _block_valid(valid: np.ndarray, f: int, shape: tuple[int, int]) -> np.ndarray:
    """Cells of a level ``f`` times coarser (``shape``) that are mostly map data."""
    if f <= 1 and valid.shape == tuple(shape):
        return valid
    R, C = shape
    pad = np.zeros((R * f, C * f), np.float32)
    r, c = valid.shape
    pad[:min(r, R * f), :min(c, C * f)] = valid[:R * f, :C * f]
    return pad.reshape(R, f, C, f).mean(axis=(1, 3)) >= 0.5


# the working cell spans at most this many cells across the camera's footprint (its larger
# side): finer cells add cost, not accuracy, once the fine stage fits the pose to sub-cell
# precision (a 38 m drone over a 5 cm map works at 10 cm, not 6.5 cm)
FOOTPRINT_CELLS = 640
# the local-feature stage's cell: the footprint's larger side spans at most this many cells
# (SIFT's first octave doubles the raster: a 384-cell view is detected at 768)
FEATURE_CELLS = 384


def footprint_span_m(camera: Any, *, max_range_m: float | None = None) -> float:
    """The larger side of the camera's ground footprint (rays cut at ``max_range_m``, default
    three times the height), metres."""
    from .footprint import outline

    rng = 3.0 * camera.height_m if max_range_m is None else float(max_range_m)
    fp = outline(camera, max_range_m=rng)
    return float((fp.max(axis=0) - fp.min(axis=0)).max()) if len(fp) >= 3 else rng


def working_cell_m(native_m: float, camera: Any, *, requested: float | None = None) -> float:
    """The fine working cell: the map's pixel, the camera's ground sampling or the footprint's
    larger side over :data:`FOOTPRINT_CELLS`, whichever is coarsest.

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
    return float(max(native_m, gsd, footprint_span_m(camera) / FOOTPRINT_CELLS))


def feature_cell_m(working_m: float, camera: Any) -> float:
    """The fine stage's cell: the working cell times the whole factor that brings the
    footprint's larger side nearest to :data:`FEATURE_CELLS` cells (never finer), metres —
    whole factors, so that cameras of many altitudes share a few keypoint sets of a map."""
    f = max(1, int(round(footprint_span_m(camera) / FEATURE_CELLS / float(working_m))))
    return float(working_m) * f
