"""Reading a georeferenced orthophoto, or the part of it a search needs, into a metric raster.

:class:`MapFile` opens a GeoTIFF once (safely: :mod:`.rasterfile`), decides its working
frame (:mod:`.mapframe`: the map's own CRS, a UTM zone it is resampled into, or a local
frame) and lays a north-up grid of square cells over the whole map in that frame.
:meth:`MapFile.read` then reads **a window** of that grid (a prior window with the camera's
reach, say) at the working cell: straight from the file's blocks when the grid is the file's
own pixel grid (north-up or south-up), else through GDAL's warper (``Resampling.average``)
from the coarsest overview that is still finer than the cell. A tiled or Cloud-Optimized
GeoTIFF is read block by block; a 20 000 × 20 000 map costs what its window costs.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from os import PathLike
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mapmatch.bench.progress import progress
from mapmatch.errors import MapError

from .mapframe import MapFrame, choose_frame, corners, local_metric_crs
from .rasterfile import WindowReader, open_raster

__all__ = ["GeoRaster", "MapFile", "read_geotiff", "native_cell_m", "local_metric_crs", "MAX_CELLS"]

MAX_CELLS = 40_000_000  # a working raster larger than this is refused (about 3 GB prepared)
SNAP_CELLS = 64  # windows grow outwards to multiples of this many cells: nearby windows are one


@dataclass(frozen=True, eq=False)
class GeoRaster:
    """An orthophoto (or a part of one) on a north-up grid of square cells in a metric frame.

    Attributes
    ----------
    data : ndarray of uint8 or float32, shape (rows, cols, bands)
        Band values (the file's units, e.g. 0–255); uint8 files stay uint8, others are
        float32 with NaN where there is no data.
    valid : ndarray of bool, shape (rows, cols)
        Cells where the bands have data.
    cell_m : float
        Cell size, metres.
    left, top : float
        Working-frame ``x`` of the west edge and ``y`` of the north edge, metres.
    frame : MapFrame
        The working frame and how it relates to the map's own CRS.
    name : str
        Where the map came from.
    meta : dict
        Facts for reports (bands, frame, native cell, the window read).
    """

    data: np.ndarray
    valid: np.ndarray
    cell_m: float
    left: float
    top: float
    frame: MapFrame
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def crs(self) -> Any:
        """The working frame's pyproj CRS (None for a local frame)."""
        return self.frame.crs

    @property
    def lonlat(self) -> MapFrame:
        """Conversions to and from longitude/latitude (``to_lonlat``, ``from_lonlat``)."""
        return self.frame

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.valid.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> np.ndarray:
        """``[[xmin, xmax], [ymin, ymax]]`` of the raster's outer edges, metres."""
        rows, cols = self.shape
        return np.array([[self.left, self.left + cols * self.cell_m],
                         [self.top - rows * self.cell_m, self.top]])

    def world_to_pixel(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(col, row)`` of map points, integers at cell centres (for ``cv2.remap``)."""
        return (np.asarray(x) - self.left) / self.cell_m - 0.5, (self.top - np.asarray(y)) / self.cell_m - 0.5

    def digest(self) -> str:
        """A digest of the cells and their place (what a prepared map is built from)."""
        h = hashlib.blake2b(digest_size=20)
        h.update(np.ascontiguousarray(self.data).view(np.uint8).reshape(-1))
        h.update(np.packbits(self.valid).tobytes())
        h.update(repr((self.data.shape, str(self.data.dtype), float(self.cell_m), float(self.left),
                       float(self.top), self.frame.name)).encode())
        return h.hexdigest()

    def resampled(self, cell_m: float) -> "GeoRaster":
        """The same map at a coarser cell (area average), NaN-aware."""
        import cv2

        f = cell_m / self.cell_m
        if f < 1.0 - 1e-9:
            raise MapError(f"cannot resample a {self.cell_m:g} m map to a finer {cell_m:g} m cell")
        rows, cols = self.shape
        nr, nc = max(1, int(round(rows / f))), max(1, int(round(cols / f)))
        v = self.valid.astype(np.float32)
        num = np.empty((nr, nc, self.data.shape[2]), np.float32)
        for k in range(self.data.shape[2]):  # one band at a time: no full float copy
            band = np.where(self.valid, self.data[..., k], 0).astype(np.float32)
            num[..., k] = cv2.resize(band, (nc, nr), interpolation=cv2.INTER_AREA)
        den = cv2.resize(v, (nc, nr), interpolation=cv2.INTER_AREA)
        valid = den > 0.5
        data = np.where(valid[..., None], num / np.maximum(den, 1e-6)[..., None], np.nan).astype(np.float32)
        # the same outer edges: the cell is the exact ratio of extent to count
        return replace(self, data=data, valid=valid, cell_m=self.cell_m * cols / nc, meta=dict(self.meta))


@dataclass(frozen=True, eq=False)
class MapFile:
    """A map file opened for windowed reads (see the module docstring).

    Attributes
    ----------
    path : Path
    frame : MapFrame
    bands : tuple of int
        1-based bands read.
    native_cell_m : float
        The file's pixel in ground metres (the larger side, at the map's centre).
    extent : ndarray, shape (2, 2)
        ``[[xmin, xmax], [ymin, ymax]]`` of the whole map in the working frame, metres.
    """

    path: Path
    frame: MapFrame
    bands: tuple[int, ...]
    native_cell_m: float
    extent: np.ndarray
    allow_vrt: bool = False
    crs_option: Any = None
    _info: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def open(cls, path: str | PathLike[str], *, bands: Sequence[int] | int | None = None, crs: Any = None,
             allow_vrt: bool = False, what: str = "map") -> "MapFile":
        """Open ``path`` and work out its frame and extent (reads no pixels).

        Parameters
        ----------
        path : path-like
            A GeoTIFF (a VRT with ``allow_vrt``).
        bands : sequence of int, optional, keyword-only
            1-based bands (default: the first three, i.e. R, G, B; the only band of a grey image).
        crs : str or None, keyword-only
            The ``crs`` option (:func:`~mapmatch_aerial.mapframe.choose_frame`).
        allow_vrt : bool, keyword-only
            Open a VRT too.
        what : str, keyword-only
            ``"map"`` or ``"DEM"`` (for messages).

        Raises
        ------
        MapError
            On a path that is not a readable GeoTIFF, no geotransform, a bad CRS, bad bands.
        """
        with open_raster(path, allow_vrt=allow_vrt, what=what) as ds:
            frame = choose_frame(ds, crs=crs, path=path)
            band_list = _bands(ds, bands, path)
            extent = _extent(ds, frame)
            native = _native_pixel_m(ds, frame)
            dtypes = {ds.dtypes[b - 1] for b in band_list}
            info = {"width": ds.width, "height": ds.height, "transform": ds.transform, "nodata": ds.nodata,
                    "compact": dtypes == {"uint8"}, "overviews": tuple(ds.overviews(band_list[0])),
                    "file_crs": None if ds.crs is None else ds.crs.to_wkt(), "driver": ds.driver}
        if not (math.isfinite(native) and native > 0):
            raise MapError(f"map {path}: its pixel size in metres is {native!r}; is its CRS right?")
        return cls(Path(path), frame, tuple(band_list), float(native), extent, bool(allow_vrt), crs, info)

    def grid(self, cell_m: float) -> tuple[float, float, int, int]:
        """``(left, top, cols, rows)`` of the whole map's working grid at ``cell_m``."""
        (x0, x1), (y0, y1) = self.extent
        cols = max(1, math.ceil((x1 - x0) / cell_m - 1e-9))
        rows = max(1, math.ceil((y1 - y0) / cell_m - 1e-9))
        return float(x0), float(y1), int(cols), int(rows)

    def window(self, cell_m: float, bounds: np.ndarray | None = None, *, snap: int = SNAP_CELLS
               ) -> tuple[int, int, int, int]:
        """Cells ``(c0, c1, r0, r1)`` of the working grid covering ``bounds`` (metres; None: all),
        grown outwards to multiples of ``snap`` cells and clipped to the map.

        Raises
        ------
        MapError
            When ``bounds`` does not overlap the map.
        """
        left, top, cols, rows = self.grid(cell_m)
        if bounds is None:
            return 0, cols, 0, rows
        b = np.asarray(bounds, float)
        c0 = math.floor((b[0, 0] - left) / cell_m / snap) * snap
        c1 = math.ceil((b[0, 1] - left) / cell_m / snap) * snap
        r0 = math.floor((top - b[1, 1]) / cell_m / snap) * snap
        r1 = math.ceil((top - b[1, 0]) / cell_m / snap) * snap
        c0, c1, r0, r1 = max(c0, 0), min(c1, cols), max(r0, 0), min(r1, rows)
        if c1 <= c0 or r1 <= r0:
            raise MapError(f"the area x {b[0, 0]:.1f}…{b[0, 1]:.1f}, y {b[1, 0]:.1f}…{b[1, 1]:.1f} lies outside the "
                           f"map {self.path} (x {self.extent[0, 0]:.1f}…{self.extent[0, 1]:.1f}, "
                           f"y {self.extent[1, 0]:.1f}…{self.extent[1, 1]:.1f})")
        return int(c0), int(c1), int(r0), int(r1)

    def read(self, *, cell_m: float | None = None, bounds: np.ndarray | None = None,
             max_cells: int = MAX_CELLS, show_progress: bool | None = None) -> GeoRaster:
        """The map (or the window covering ``bounds``) at the working cell.

        Parameters
        ----------
        cell_m : float, optional, keyword-only
            Working cell, metres (default: the file's pixel).
        bounds : ndarray, shape (2, 2), optional, keyword-only
            ``[[xmin, xmax], [ymin, ymax]]`` (working frame, metres) to read; None: the whole map.
        max_cells : int, keyword-only
            Refuse a larger working raster (the message names the fix).
        show_progress : bool, optional, keyword-only
            A progress bar for large reads (default: on a terminal).

        Raises
        ------
        MapError
            Too large, outside the map, unreadable, or holding no data.
        """
        cell = self.native_cell_m if cell_m is None else float(cell_m)
        if not (math.isfinite(cell) and cell > 0):
            raise MapError(f"map cell size must be a positive number of metres, got {cell_m!r}")
        left, top, _, _ = self.grid(cell)
        c0, c1, r0, r1 = self.window(cell, bounds)
        rows, cols = r1 - r0, c1 - c0
        if rows * cols > max_cells:
            what = "the window" if bounds is not None else "the whole map"
            raise MapError(f"map {self.path} at {cell:g} m: {what} is {cols} × {rows} cells, more than {max_cells}; "
                           "give a prior window (prior_x/prior_y or prior_lat/prior_lon, with prior_radius_m) or a "
                           "coarser cell_m")
        compact = self._info["compact"]
        nodata = (self._info["nodata"] if self._info["nodata"] is not None else 0) if compact else np.nan
        data = np.full((rows, cols, len(self.bands)), nodata, np.uint8 if compact else np.float32)
        strips = [(s, min(s + 2048, rows)) for s in range(0, rows, 2048)]
        label = f"reading {self.path.name}"
        big = rows * cols > 4e6
        with open_raster(self.path, allow_vrt=self.allow_vrt) as ds:
            _, _, gcols, grows = self.grid(cell)
            src = WindowReader(ds, self.frame, bands=self.bands, cell_m=cell, origin=(left, top),
                               shape=(grows, gcols), nodata=nodata, native_cell_m=self.native_cell_m,
                               crs_given=self.crs_option is not None)
            try:
                on = (None if big else False) if show_progress is None else bool(show_progress)
                for a, b in progress(strips, desc=label, enabled=on):
                    src.read_into(data[a:b], c0, r0 + a, cols, b - a)
            finally:
                src.close()
        valid = (data != nodata).any(axis=2) if compact else np.isfinite(data).all(axis=2)
        if not valid.any():
            raise MapError(f"map {self.path} holds no data in band(s) {list(self.bands)}"
                           + ("" if bounds is None else " inside the window read"))
        meta = {"bands": list(self.bands), "frame": self.frame.reason, "native_cell_m": self.native_cell_m,
                "window_cells": [c0, c1, r0, r1], "map_extent": self.extent.tolist()}
        return GeoRaster(data, valid, cell, left + c0 * cell, top - r0 * cell, self.frame, str(self.path), meta)


def read_geotiff(path: str | PathLike[str], *, cell_m: float | None = None, bands: Sequence[int] | None = None,
                 max_cells: int = MAX_CELLS, crs: Any = None, allow_vrt: bool = False,
                 bounds: np.ndarray | None = None) -> GeoRaster:
    """Read a GeoTIFF (any CRS, any orientation) into a metric, north-up :class:`GeoRaster`.

    Parameters
    ----------
    path : path-like
    cell_m : float, optional, keyword-only
        Working cell size in metres (default: the file's own pixel size in metres).
    bands : sequence of int, optional, keyword-only
        1-based band numbers (default: the first three; the only band of a grey image).
    max_cells : int, keyword-only
        Refuse a working raster larger than this.
    crs : str or None, keyword-only
        The ``crs`` option: ``"local"``, or the CRS of the file's coordinates.
    allow_vrt : bool, keyword-only
        Read a GDAL VRT too.
    bounds : ndarray, shape (2, 2), optional, keyword-only
        Read only the window covering ``[[xmin, xmax], [ymin, ymax]]`` (working frame, metres).

    Raises
    ------
    MapError
        When the file is missing or unreadable, its georeference is missing or contradicts
        itself, a band does not exist, or nothing of it holds data.
    """
    mf = MapFile.open(path, bands=bands, crs=crs, allow_vrt=allow_vrt)
    return mf.read(cell_m=cell_m, bounds=bounds, max_cells=max_cells)


def native_cell_m(path: str | PathLike[str], *, crs: Any = None, allow_vrt: bool = False) -> float:
    """The file's pixel size in metres (the larger side; measured at the map's centre)."""
    return MapFile.open(path, crs=crs, allow_vrt=allow_vrt).native_cell_m


# ------------------------------------------------------------------ helpers
def _bands(ds: Any, bands: Sequence[int] | int | None, path: Any) -> list[int]:
    if bands is None:
        return [1, 2, 3] if ds.count >= 3 else [1]
    if isinstance(bands, (int, np.integer)) and not isinstance(bands, bool):
        bands = [int(bands)]
    if isinstance(bands, (str, bytes)) or not hasattr(bands, "__iter__"):
        raise MapError(f"map bands must be a list of 1-based band numbers, got {bands!r}")
    out = []
    for b in bands:
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not 1 <= b <= ds.count:
            raise MapError(f"map {path} has bands 1..{ds.count}; cannot read band {b!r}")
        out.append(int(b))
    if not out:
        raise MapError("the band list is empty")
    return out


def _edge_points(ds: Any, n: int = 21) -> np.ndarray:
    """Points along the raster's outline in its own coordinates, shape (4n, 2)."""
    t = ds.transform
    s = np.linspace(0.0, 1.0, n, endpoint=False)
    w, h = ds.width, ds.height
    cr = np.concatenate([np.column_stack([s * w, 0 * s]), np.column_stack([w + 0 * s, s * h]),
                         np.column_stack([w - s * w, h + 0 * s]), np.column_stack([0 * s, h - s * h])])
    return np.column_stack([t.c + t.a * cr[:, 0] + t.b * cr[:, 1], t.f + t.d * cr[:, 0] + t.e * cr[:, 1]])


def _extent(ds: Any, frame: MapFrame) -> np.ndarray:
    if frame.kind == "metric":
        pts = _edge_points(ds)
        x, y = frame.from_map(pts[:, 0], pts[:, 1])
        x, y = np.asarray(x, float), np.asarray(y, float)
    else:
        pts = corners(ds.transform, ds.width, ds.height)
        x, y = pts[:, 0], pts[:, 1]
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise MapError(f"map {ds.name}: its outline has no place in {frame.name}; is its CRS right?")
    return np.array([[x.min(), x.max()], [y.min(), y.max()]])


def _native_pixel_m(ds: Any, frame: MapFrame) -> float:
    """The file's pixel size in ground metres at the map's centre: the larger of the two sides."""
    t = ds.transform
    cx, cy = ds.width / 2, ds.height / 2
    pts = np.array([(t.c + t.a * c + t.b * r, t.f + t.d * c + t.e * r)
                    for c, r in ((cx, cy), (cx + 1, cy), (cx, cy + 1))])
    x, y = frame.from_map(pts[:, 0], pts[:, 1])
    x, y = np.asarray(x, float), np.asarray(y, float)
    return float(max(math.hypot(x[1] - x[0], y[1] - y[0]), math.hypot(x[2] - x[0], y[2] - y[0])))
