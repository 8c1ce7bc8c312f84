"""Which metric frame a map is matched in, and how answers go back to the map's own CRS.

The matcher works on a north-up grid of square cells in **ground metres** (the camera's
altitude and footprint are metres). A map file's coordinates are that only sometimes:

* a projected CRS in metres whose scale factor (pyproj's, at the map's centre and corners)
  stays within :data:`SCALE_TOLERANCE` of 1 — UTM, most national grids — is used as is
  (``kind="map"``: results are in the map's own coordinates);
* anything else that is georeferenced — degrees (EPSG:4326), feet, or a projection whose
  scale is far from 1 (EPSG:3857: 1/cos(latitude), 1.47 at 47° N) — is resampled into the
  WGS 84 UTM zone of the map's centre (``kind="metric"``); answers are also given in the
  map's own CRS (:meth:`MapFrame.to_map`);
* ``crs="local"``: the file's coordinates taken as metres, no CRS, no latitude/longitude
  (photogrammetry and benchmark maps in a local frame).

A south-up or rotated geotransform changes only how the file is read (resampled north-up),
never the frame. Metadata that contradicts itself (a "degrees" CRS whose corners lie
beyond ±180°/±90°) is refused with a message that names the fix (``-O crs=…``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from mapmatch.errors import MapError

__all__ = ["SCALE_TOLERANCE", "MapFrame", "choose_frame", "local_metric_crs", "corners"]

# largest |ground metres per map unit − 1| used as is: UTM is within 4e-4 of 1 in its zone
SCALE_TOLERANCE = 1e-3

_FEET = ("foot", "feet", "ft")


@dataclass(frozen=True, eq=False)
class MapFrame:
    """The working frame of a map and its relation to the map file's coordinates.

    Attributes
    ----------
    kind : {"map", "metric", "local"}
        ``"map"``: the file's CRS as is; ``"metric"``: the UTM zone :attr:`crs`, into which
        the file is resampled; ``"local"``: the file's coordinates as metres, no CRS.
    crs : pyproj.CRS or None
        The working frame (None for ``"local"``).
    source_crs : pyproj.CRS or None
        The file's CRS (or the one the ``crs`` option gave it); None for ``"local"``.
    reason : str
        Why this frame, for reports.
    scale : float
        Ground metres per map unit at the map's centre (1 for ``"local"``).
    """

    kind: str
    crs: Any
    source_crs: Any
    reason: str
    scale: float = 1.0

    @property
    def georeferenced(self) -> bool:
        """Whether latitude and longitude are known (not a ``"local"`` frame)."""
        return self.crs is not None

    @property
    def name(self) -> str:
        """The working frame's CRS as text (``"local"`` without one)."""
        return "local" if self.crs is None else self.crs.to_string()

    @property
    def source_name(self) -> str:
        """The map's own CRS as text."""
        return "local" if self.source_crs is None else self.source_crs.to_string()

    def to_lonlat(self, x: Any, y: Any) -> tuple[Any, Any]:
        """Longitude, latitude (degrees, WGS 84) of working-frame points (metres)."""
        return self._transformer(self.crs, "EPSG:4326").transform(x, y)

    def from_lonlat(self, lon: Any, lat: Any) -> tuple[Any, Any]:
        """Working-frame ``x, y`` (metres) of longitude, latitude (degrees)."""
        return self._transformer("EPSG:4326", self.crs).transform(lon, lat)

    def to_map(self, x: Any, y: Any) -> tuple[Any, Any]:
        """The map's own coordinates (its CRS's units; degrees for a geographic CRS) of
        working-frame points."""
        if self.kind != "metric":
            return x, y
        return self._transformer(self.crs, self.source_crs).transform(x, y)

    def from_map(self, mx: Any, my: Any) -> tuple[Any, Any]:
        """Working-frame ``x, y`` of points in the map's own coordinates."""
        if self.kind != "metric":
            return mx, my
        return self._transformer(self.source_crs, self.crs).transform(mx, my)

    def map_heading_deg(self, x: float, y: float, heading_deg: float) -> float:
        """A working-frame heading (degrees CCW from +x) as a direction in the map's own grid."""
        if self.kind != "metric" or self.source_crs.is_geographic:
            return float(heading_deg)
        d = 10.0
        h = math.radians(heading_deg)
        (x0, x1), (y0, y1) = self.to_map([x, x + d * math.cos(h)], [y, y + d * math.sin(h)])
        return float(math.degrees(math.atan2(y1 - y0, x1 - x0)))

    def convergence_deg(self, x: float, y: float) -> float:
        """Angle from the working frame's +y (grid north) to true north at a point, degrees
        (positive: true north lies clockwise of grid north); 0 without a CRS."""
        if self.crs is None:
            return 0.0
        lon, lat = self.to_lonlat(x, y)
        f = self._proj.get_factors(lon, lat)
        return float(f.meridian_convergence) if math.isfinite(f.meridian_convergence) else 0.0

    def aviation_heading_deg(self, x: float, y: float, heading_deg: float) -> float:
        """A working-frame heading as an aviation heading: clockwise from **true** north, [0, 360)."""
        return float((90.0 - heading_deg + self.convergence_deg(x, y)) % 360.0)

    def describe(self) -> dict[str, Any]:
        """Facts for reports."""
        return {"kind": self.kind, "crs": self.name, "map_crs": self.source_name, "reason": self.reason,
                "scale": self.scale}

    @cached_property
    def _proj(self) -> Any:
        from pyproj import Proj

        return Proj(self.crs)

    def _transformer(self, a: Any, b: Any) -> Any:
        if self.crs is None:
            raise MapError("this map has a local frame (crs=local): it has no latitude/longitude")
        cache = self.__dict__.setdefault("_transformers", {})
        key = (str(a), str(b))
        if key not in cache:  # two threads may both build one: harmless, the same transformer
            from pyproj import Transformer

            cache[key] = Transformer.from_crs(a, b, always_xy=True)
        return cache[key]


def local_metric_crs(lon: float, lat: float) -> Any:
    """The UTM CRS (WGS 84) of the zone holding ``lon, lat`` (degrees)."""
    from pyproj import CRS

    zone = int(math.floor((lon + 180.0) / 6.0)) % 60 + 1
    return CRS.from_epsg((32600 if lat >= 0 else 32700) + zone)


def corners(transform: Any, width: int, height: int) -> np.ndarray:
    """The four outer corners of a raster in its own coordinates, shape (4, 2) (any orientation)."""
    t = transform
    cr = np.array([[0, 0], [width, 0], [width, height], [0, height]], float)
    return np.column_stack([t.c + t.a * cr[:, 0] + t.b * cr[:, 1], t.f + t.d * cr[:, 0] + t.e * cr[:, 1]])


def choose_frame(ds: Any, *, crs: Any = None, path: Any = "") -> MapFrame:
    """The working frame of an open raster.

    Parameters
    ----------
    ds : rasterio.DatasetReader
        The open map.
    crs : str, pyproj.CRS or None, keyword-only
        ``None``: the file's CRS; ``"local"``: its coordinates as metres without a CRS;
        anything pyproj reads (``"EPSG:32615"``): the CRS of the file's coordinates,
        whatever the file says.
    path : path-like, keyword-only
        For messages.

    Raises
    ------
    MapError
        No geotransform; no CRS (and no ``crs``); a CRS that is neither projected nor
        geographic, or whose units are not metres, feet or degrees; coordinates that cannot
        be in the CRS the file names (the message names the fix).
    """
    t = ds.transform
    local = isinstance(crs, str) and crs.strip().lower() == "local"
    src = None if local else _source_crs(ds, crs, path)
    if t.is_identity or t.determinant == 0:
        raise MapError(f"map {path} has no geotransform (need a georeferenced GeoTIFF)")
    if src is None:
        return MapFrame("local", None, None, "local frame (crs=local): the file's coordinates as metres")
    pts = corners(t, ds.width, ds.height)
    pixel = math.sqrt(abs(t.determinant))
    if src.is_geographic:
        _check_degrees(src, pts, path)
        return _resampled(src, pts, "geographic CRS (degrees)", path)
    unit, metres_per_unit = _linear_unit(src, path)
    if pixel < 1e-3 and np.all(np.abs(pts[:, 0]) <= 180) and np.all(np.abs(pts[:, 1]) <= 90):
        raise MapError(f"map {path} says {_label(src)} (in {unit}) but its pixels are {pixel:.3g} {unit} wide "
                       f"and its corners lie within ±180/±90: these look like degrees. Give its real CRS, "
                       f"e.g. -O crs=EPSG:4326")
    scales = _scales(src, pts, metres_per_unit, path)
    centre = float(scales[0])
    if float(np.max(np.abs(scales - 1.0))) <= SCALE_TOLERANCE:
        return MapFrame("map", src, src, f"map CRS ({_label(src)}, projected, {unit})", centre)
    why = (f"{unit}, {metres_per_unit:.6g} m each" if abs(metres_per_unit - 1.0) > 1e-12 else
           f"scale {1 / centre:.4f} map units per ground metre at the centre")
    return _resampled(src, pts, f"{_label(src)}: {why}", path, scale=centre)


# ------------------------------------------------------------------ helpers
def _label(crs: Any) -> str:
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else crs.name


def _source_crs(ds: Any, crs: Any, path: Any) -> Any:
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    if crs is not None:
        try:
            src = CRS.from_user_input(crs)
        except (CRSError, TypeError, ValueError) as exc:
            raise MapError(f"option crs={crs!r} is not a CRS pyproj knows ({exc}); e.g. crs=EPSG:32615 or "
                           "crs=local") from None
    elif ds.crs is None:
        raise MapError(f"map {path} has no CRS: give the CRS of its coordinates, e.g. -O crs=EPSG:32615, or "
                       "-O crs=local for a metric map in a local frame")
    else:
        src = CRS.from_user_input(ds.crs.to_wkt())
    if src.is_compound:  # a projected or geographic CRS with a vertical one: the horizontal part
        src = next((c for c in src.sub_crs_list if c.is_projected or c.is_geographic), src)
    if src.is_bound and src.source_crs is not None:
        src = src.source_crs
    if not (src.is_projected or src.is_geographic):
        raise MapError(f"map {path} has a {src.type_name} CRS ({src.name}); mapmatch reads projected or "
                       "geographic CRSs: give the CRS with -O crs=EPSG:…, or -O crs=local for metres in a local frame")
    return src


def _linear_unit(src: Any, path: Any) -> tuple[str, float]:
    ax = src.axis_info[0] if src.axis_info else None
    name = (ax.unit_name if ax is not None else "") or "unknown"
    factor = float(ax.unit_conversion_factor) if ax is not None and ax.unit_conversion_factor else float("nan")
    low = name.lower()
    if low in ("metre", "meter", "m") and factor == 1.0:
        return "metres", 1.0
    if any(k in low for k in _FEET) and 0.3047 < factor < 0.3049:
        return "feet", factor
    raise MapError(f"map {path} has CRS {_label(src)} in '{name}'; mapmatch reads maps in metres, feet or degrees: "
                   "reproject it (e.g. gdalwarp -t_srs EPSG:326xx map.tif out.tif) or give its coordinates' CRS "
                   "with -O crs=…")


def _check_degrees(src: Any, pts: np.ndarray, path: Any) -> None:
    ax = src.axis_info[0] if src.axis_info else None
    unit = (ax.unit_name if ax is not None else "") or ""
    if "degree" not in unit.lower():
        raise MapError(f"map {path} has a geographic CRS in '{unit}'; mapmatch reads maps in metres, feet or "
                       "degrees: reproject it (gdalwarp -t_srs EPSG:4326 …)")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if lo[0] < -180.5 or hi[0] > 360.5 or lo[1] < -90.5 or hi[1] > 90.5:
        raise MapError(f"map {path} says {_label(src)} (degrees) but its corners lie at x {lo[0]:.6g}…{hi[0]:.6g}, "
                       f"y {lo[1]:.6g}…{hi[1]:.6g}, beyond ±180°/±90°: its coordinates are not degrees. Give their "
                       "real CRS with -O crs=…, e.g. -O crs=EPSG:32615 if they are WGS 84 / UTM zone 15N metres, "
                       "or -O crs=local for metres in a local frame")


def _to_lonlat(src: Any, pts: np.ndarray, path: Any) -> tuple[np.ndarray, np.ndarray]:
    from pyproj import Transformer

    lon, lat = Transformer.from_crs(src, "EPSG:4326", always_xy=True).transform(pts[:, 0], pts[:, 1])
    lon, lat = np.asarray(lon, float), np.asarray(lat, float)
    if not (np.all(np.isfinite(lon)) and np.all(np.isfinite(lat))):
        raise MapError(f"map {path}: its corners are outside the area of {_label(src)}; is that its CRS? "
                       "Give the right one with -O crs=EPSG:…")
    return lon, lat


def _scales(src: Any, pts: np.ndarray, metres_per_unit: float, path: Any) -> np.ndarray:
    """Ground metres per map unit at the centre and the corners (the larger of the two
    directions' deviation from 1 at each)."""
    from pyproj import Proj

    sample = np.vstack([pts.mean(axis=0), pts])
    lon, lat = _to_lonlat(src, sample, path)
    f = Proj(src).get_factors(lon, lat)
    k = np.column_stack([np.asarray(f.meridional_scale, float), np.asarray(f.parallel_scale, float)])
    if not np.all(np.isfinite(k)) or np.any(k <= 0):
        raise MapError(f"map {path}: pyproj gives no scale factor for {_label(src)} there; is that its CRS?")
    s = metres_per_unit / k
    worst = np.argmax(np.abs(s - 1.0), axis=1)
    return s[np.arange(len(s)), worst]


def _resampled(src: Any, pts: np.ndarray, why: str, path: Any, *, scale: float = 1.0) -> MapFrame:
    lon, lat = _to_lonlat(src, np.vstack([pts.mean(axis=0), pts]), path)
    utm = local_metric_crs(float(lon[0]), float(lat[0]))
    return MapFrame("metric", utm, src, f"resampled into {utm.to_string()} ({why})", scale)
