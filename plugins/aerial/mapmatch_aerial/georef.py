"""Reading a georeferenced orthophoto into a metric working raster.

A projected CRS in metres is used as is. Anything else (a geographic CRS such as
EPSG:4326, a projected CRS in feet, a rotated geotransform) is resampled into a local
metric frame: the UTM zone of the map's centre, built with pyproj. Degrees are never
used as metres.

Bands are read one at a time by GDAL's warper straight into the working resolution
(``Resampling.average``), so a large map never needs a full-resolution float copy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mapmatch.errors import MapError

__all__ = ["GeoRaster", "read_geotiff", "native_cell_m", "local_metric_crs", "LonLat"]


@dataclass(frozen=True)
class LonLat:
    """Conversions between a metric map frame and longitude/latitude (WGS 84).

    Parameters
    ----------
    crs : pyproj.CRS
        The metric map frame.
    """

    crs: Any

    def to_lonlat(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[Any, Any]:
        """Longitude, latitude (degrees) of map points ``x, y`` (metres)."""
        return self._fwd.transform(x, y)

    def from_lonlat(self, lon: np.ndarray | float, lat: np.ndarray | float) -> tuple[Any, Any]:
        """Map ``x, y`` (metres) of longitude, latitude (degrees)."""
        return self._inv.transform(lon, lat)

    @property
    def _fwd(self):
        from pyproj import Transformer

        return Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)

    @property
    def _inv(self):
        from pyproj import Transformer

        return Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)


@dataclass(frozen=True)
class GeoRaster:
    """An orthophoto on a north-up grid of square cells in a metric frame.

    Attributes
    ----------
    data : ndarray of uint8 or float32, shape (rows, cols, bands)
        Band values (the file's units, e.g. 0–255); uint8 files stay uint8, others are
        float32 with NaN where there is no data.
    valid : ndarray of bool, shape (rows, cols)
        Cells where every chosen band has data.
    cell_m : float
        Cell size, metres.
    left, top : float
        Map ``x`` of the west edge and ``y`` of the north edge of the raster, metres.
    crs : pyproj.CRS
        The metric frame (the file's own CRS when it is projected in metres).
    source_crs : str
        The file's CRS as text (for reports).
    name : str
        Where the map came from.
    """

    data: np.ndarray
    valid: np.ndarray
    cell_m: float
    left: float
    top: float
    crs: Any
    source_crs: str = ""
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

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

    @property
    def lonlat(self) -> LonLat:
        """Conversions to and from longitude/latitude."""
        return LonLat(self.crs)

    def world_to_pixel(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(col, row)`` of map points, integers at cell centres (for ``cv2.remap``)."""
        return (np.asarray(x) - self.left) / self.cell_m - 0.5, (self.top - np.asarray(y)) / self.cell_m - 0.5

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
        return GeoRaster(data, valid, self.cell_m * cols / nc, self.left, self.top, self.crs,
                         self.source_crs, self.name, dict(self.meta))


def local_metric_crs(lon: float, lat: float) -> Any:
    """The UTM CRS (WGS 84) of the zone holding ``lon, lat`` (degrees)."""
    from pyproj import CRS

    zone = int(math.floor((lon + 180.0) / 6.0)) % 60 + 1
    return CRS.from_epsg((32600 if lat >= 0 else 32700) + zone)


def native_cell_m(path: str | PathLike[str]) -> float:
    """The file's pixel size in metres (the larger side; geographic pixels measured at the centre)."""
    rasterio = _rasterio()
    with _open(rasterio, path) as ds:
        _check_georef(ds, path)
        crs, _ = _metric_crs(ds)
        return _native_metric_pixel(ds, crs)


def read_geotiff(
    path: str | PathLike[str],
    *,
    cell_m: float | None = None,
    bands: Sequence[int] | None = None,
    max_cells: int = 40_000_000,
) -> GeoRaster:
    """Read a GeoTIFF (any CRS) into a metric, north-up :class:`GeoRaster`.

    Parameters
    ----------
    path : path-like
        The GeoTIFF.
    cell_m : float, optional, keyword-only
        Working cell size in metres (default: the file's own pixel size in metres).
    bands : sequence of int, optional, keyword-only
        1-based band numbers to read (default: the first three, i.e. R, G, B of NAIP;
        the only band of a grey image).
    max_cells : int, keyword-only
        Refuse a working raster larger than this (choose a coarser ``cell_m``).

    Returns
    -------
    GeoRaster

    Raises
    ------
    MapError
        When the file is missing or unreadable, has no CRS or no geotransform, a band
        does not exist, or nothing of it holds data.
    """
    rasterio = _rasterio()
    from rasterio.enums import Resampling
    from rasterio.transform import Affine
    from rasterio.warp import reproject, transform_bounds

    with _open(rasterio, path) as ds:
        _check_georef(ds, path)
        band_list = _bands(ds, bands, path)
        crs, reason = _metric_crs(ds)
        native = _native_metric_pixel(ds, crs)
        cell = native if cell_m is None else float(cell_m)
        if not (math.isfinite(cell) and cell > 0):
            raise MapError(f"map cell size must be a positive number of metres, got {cell_m!r}")
        left, bottom, right, top = transform_bounds(ds.crs, crs, *ds.bounds, densify_pts=21)
        cols, rows = max(1, math.ceil((right - left) / cell)), max(1, math.ceil((top - bottom) / cell))
        if rows * cols > max_cells:
            raise MapError(f"map {path} at {cell:g} m is {cols}×{rows} cells; choose a coarser cell_m")
        dst_t = Affine(cell, 0.0, left, 0.0, -cell, top)
        compact = all(ds.dtypes[b - 1] == "uint8" for b in band_list)
        # uint8 bands stay uint8 (a quarter of float32); others become float32 with NaN
        nodata = (ds.nodata if ds.nodata is not None else 0) if compact else np.nan
        data = np.empty((rows, cols, len(band_list)), np.uint8 if compact else np.float32)
        for i, b in enumerate(band_list):
            out = np.full((rows, cols), nodata, data.dtype)
            reproject(rasterio.band(ds, b), out, src_nodata=ds.nodata, dst_transform=dst_t, dst_crs=crs,
                      dst_nodata=nodata, resampling=Resampling.average)
            data[..., i] = out
        src_crs = ds.crs.to_string()
    if compact:
        # a cell is missing when every band holds the no-data value (GDAL's per-pixel reading)
        valid = (data != nodata).any(axis=2)
    else:
        valid = np.isfinite(data).all(axis=2)
    if not valid.any():
        raise MapError(f"map {path} holds no data in band(s) {band_list}")
    return GeoRaster(data, valid, cell, left, top, crs, src_crs, str(path),
                     {"bands": band_list, "frame": reason, "native_cell_m": native})


# ------------------------------------------------------------------ helpers
def _rasterio():
    try:
        import rasterio
    except ImportError as exc:  # pragma: no cover - a dependency of the plugin
        raise MapError(f"reading GeoTIFF maps needs rasterio: {exc}") from None
    return rasterio


def _open(rasterio: Any, path: str | PathLike[str]):
    p = Path(path)
    if not p.exists():
        raise MapError(f"map file not found: {p}")
    if p.is_dir():
        raise MapError(f"map path is a directory: {p}")
    try:
        import warnings

        with warnings.catch_warnings():
            # rasterio warns (NotGeoreferencedWarning) on files we reject anyway, with a clear error
            warnings.simplefilter("ignore")
            return rasterio.open(p)
    except rasterio.errors.RasterioIOError as exc:
        raise MapError(f"cannot read map {p}: {exc}") from None


def _check_georef(ds: Any, path: Any) -> None:
    if ds.crs is None:
        raise MapError(f"map {path} has no CRS (need a georeferenced GeoTIFF)")
    if ds.transform.is_identity or ds.transform.determinant == 0:
        raise MapError(f"map {path} has no geotransform (need a georeferenced GeoTIFF)")


def _bands(ds: Any, bands: Sequence[int] | None, path: Any) -> list[int]:
    if bands is None:
        return [1, 2, 3] if ds.count >= 3 else [1]
    if isinstance(bands, (int, np.integer)):
        bands = [int(bands)]
    out = []
    for b in bands:
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not 1 <= b <= ds.count:
            raise MapError(f"map {path} has bands 1..{ds.count}; cannot read band {b!r}")
        out.append(int(b))
    if not out:
        raise MapError("the band list is empty")
    return out


def _metric_crs(ds: Any) -> tuple[Any, str]:
    from pyproj import CRS

    src = CRS.from_user_input(ds.crs.to_wkt())
    t = ds.transform
    rotated = abs(t.b) > 1e-12 or abs(t.d) > 1e-12
    metres = src.is_projected and all(
        (ax.unit_name or "").lower() in ("metre", "meter", "m") for ax in src.axis_info[:2])
    if metres and not rotated:
        return src, "map CRS (projected, metres)"
    from rasterio.warp import transform_bounds

    l, b, r, tp = transform_bounds(ds.crs, "EPSG:4326", *ds.bounds, densify_pts=21)
    local = local_metric_crs((l + r) / 2, (b + tp) / 2)
    why = "geographic CRS" if src.is_geographic else ("rotated geotransform" if rotated else "non-metre units")
    return local, f"local metric frame {local.to_string()} ({why})"


def _native_metric_pixel(ds: Any, crs: Any) -> float:
    """Pixel size of the file in the metric frame: the larger of the two sides."""
    from rasterio.warp import transform

    t = ds.transform
    cx, cy = ds.width / 2, ds.height / 2
    pts = [(t.c + t.a * c + t.b * r, t.f + t.d * c + t.e * r) for c, r in ((cx, cy), (cx + 1, cy), (cx, cy + 1))]
    xs, ys = transform(ds.crs, crs, [p[0] for p in pts], [p[1] for p in pts])
    dx = math.hypot(xs[1] - xs[0], ys[1] - ys[0])
    dy = math.hypot(xs[2] - xs[0], ys[2] - ys[0])
    return float(max(dx, dy))
