"""Terrain: a DEM (or DSM) GeoTIFF for the ground height under the camera.

An aircraft knows its altitude above a datum (GPS, barometer: above sea level); the matcher
needs its height above the ground it sees. With a DEM, the height above ground is the
altitude less the ground's elevation: the median of the DEM over the camera's footprint
(the plane the flat-ground model stands for; directly below the camera for a nadir view).
The pose is not known before it is located, so :class:`TerrainMatcher` takes the elevation
over the prior window first, locates, takes it again over the footprint at the answer, and
searches again near that answer when the height changed by more than
:data:`~mapmatch_aerial.tuning.TERRAIN_RESEARCH` of itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mapmatch.errors import MapError, PluginError
from mapmatch.geometry import Camera
from mapmatch.result import LocateResult

from .georef import MapFile
from .mapframe import MapFrame
from .rasterfile import open_raster
from .tuning import TERRAIN_RESEARCH

__all__ = ["Terrain", "TerrainMatcher"]


@dataclass(frozen=True, eq=False)
class Terrain:
    """Ground elevations on a north-up grid of the map's working frame.

    Attributes
    ----------
    heights : ndarray of float32, shape (rows, cols)
        Elevation, metres above the DEM's datum; NaN where the DEM has no data.
    left, top, cell_m : float
        The grid's west and north edges and its cell, metres (working frame).
    name : str
    """

    heights: np.ndarray
    left: float
    top: float
    cell_m: float
    name: str = ""

    @classmethod
    def read(cls, path: Any, frame: MapFrame, *, bounds: np.ndarray, cell_m: float | None = None,
             allow_vrt: bool = False, max_cells: int = 4_000_000) -> "Terrain":
        """Read the DEM over ``bounds`` (working frame, metres) into the map's working frame.

        Parameters
        ----------
        path : path-like
            A single-band GeoTIFF of elevations in metres (any CRS; with a map in a local
            frame, in the same local coordinates).
        frame : MapFrame
            The map's working frame.
        bounds : ndarray, shape (2, 2), keyword-only
            ``[[xmin, xmax], [ymin, ymax]]`` to cover.
        cell_m : float, optional, keyword-only
            Grid cell (default: the DEM's pixel, coarsened so the grid stays under ``max_cells``).

        Raises
        ------
        MapError
            On an unreadable DEM, a bad georeference, or no data over ``bounds``.
        """
        from rasterio.enums import Resampling
        from rasterio.transform import Affine
        from rasterio.vrt import WarpedVRT

        b = np.asarray(bounds, float)
        local = frame.kind == "local"
        mf = MapFile.open(path, bands=[1], crs="local" if local else None, allow_vrt=allow_vrt, what="DEM")
        span = max(b[0, 1] - b[0, 0], b[1, 1] - b[1, 0])
        cell = float(cell_m) if cell_m is not None else max(mf.native_cell_m, span / math.sqrt(max_cells))
        cols, rows = max(1, math.ceil((b[0, 1] - b[0, 0]) / cell)), max(1, math.ceil((b[1, 1] - b[1, 0]) / cell))
        with open_raster(path, allow_vrt=allow_vrt, what="DEM") as ds:
            kw: dict[str, Any] = {}
            if local:
                if ds.crs is not None:
                    kw.update(src_crs=ds.crs, crs=ds.crs)
            else:
                kw["crs"] = frame.crs.to_wkt()
            with WarpedVRT(ds, transform=Affine(cell, 0.0, b[0, 0], 0.0, -cell, b[1, 1]), width=cols, height=rows,
                           resampling=Resampling.bilinear, src_nodata=ds.nodata, nodata=np.nan,
                           dtype="float32", **kw) as vrt:
                z = vrt.read(1).astype(np.float32)
        z[~np.isfinite(z)] = np.nan
        if not np.isfinite(z).any():
            raise MapError(f"DEM {path} holds no data over the map's window")
        return cls(z, float(b[0, 0]), float(b[1, 1]), cell, str(path))

    def heights_at(self, x: Any, y: Any) -> np.ndarray:
        """Bilinear elevation at working-frame points, metres (NaN off the DEM or its data)."""
        import cv2

        c = ((np.asarray(x, float) - self.left) / self.cell_m - 0.5).astype(np.float32)
        r = ((self.top - np.asarray(y, float)) / self.cell_m - 0.5).astype(np.float32)
        shape = c.shape
        v = cv2.remap(self.heights, c.reshape(-1, 1), r.reshape(-1, 1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
        return v.reshape(shape)

    def median_in(self, bounds: np.ndarray) -> float:
        """Median elevation inside ``[[xmin, xmax], [ymin, ymax]]``, metres.

        Raises
        ------
        MapError
            When the DEM has no data there.
        """
        b = np.asarray(bounds, float)
        xs = np.linspace(b[0, 0], b[0, 1], 33)
        ys = np.linspace(b[1, 0], b[1, 1], 33)
        xx, yy = np.meshgrid(xs, ys)
        return self._median(self.heights_at(xx, yy), "the search window")

    def ground_under(self, camera: Camera, x: float, y: float, heading_deg: float) -> float:
        """Median elevation of the ground the camera sees at a pose (its footprint), metres."""
        vv, uu = np.mgrid[0:camera.height:max(1, camera.height // 16), 0:camera.width:max(1, camera.width // 16)]
        uv = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
        g, ok = camera.pixels_to_ground(uv, heading_deg=heading_deg, max_range_m=3.0 * camera.height_m)
        pts = g[ok] + [x, y] if ok.any() else np.array([[x, y]])
        return self._median(self.heights_at(pts[:, 0], pts[:, 1]), f"the camera's view at ({x:.1f}, {y:.1f})")

    def _median(self, z: np.ndarray, where: str) -> float:
        z = z[np.isfinite(z)]
        if z.size == 0:
            raise MapError(f"the DEM {self.name} has no data under {where}")
        return float(np.median(z))


class TerrainMatcher:
    """An aerial matcher whose camera height above ground comes from a DEM (see the module docstring).

    Parameters
    ----------
    base : AerialMatcher
        The matcher for the camera as given (its map, settings and search window).
    terrain : Terrain
    altitude_m : float or None
        The camera's altitude above the DEM's datum; None: the camera's ``height_m`` is its
        height above ground, and the DEM only reports the elevation and the altitude.
    """

    def __init__(self, base: Any, terrain: Terrain, *, altitude_m: float | None = None) -> None:
        if altitude_m is not None and (isinstance(altitude_m, bool) or not isinstance(altitude_m, (int, float))
                                       or not math.isfinite(altitude_m)):
            raise PluginError(f"altitude_m must be a finite number of metres, got {altitude_m!r}")
        self.base, self.terrain = base, terrain
        self.altitude_m = None if altitude_m is None else float(altitude_m)
        self.camera, self.grid, self.ortho = base.camera, base.grid, base.ortho
        self._by_height: dict[float, Any] = {}
        if self.altitude_m is not None:
            self._matcher(self._height(self.terrain.median_in(base.bounds)))  # fail early, build now

    @property
    def capabilities(self) -> Any:
        """The base matcher's (a search box, an attitude reading, GeoJSON)."""
        return self.base.capabilities

    def for_tracking(self, **_: Any) -> "TerrainMatcher":
        """The same matcher: its box search is what a tracker needs."""
        return self

    def locate(self, image: np.ndarray, *, heading_deg: float, rng: Any = None,
               attitude_reading: Any = None) -> LocateResult:
        """Locate the camera in one image; see :meth:`run`."""
        return self.run(image, heading_deg=heading_deg, rng=rng, attitude_reading=attitude_reading)[0]

    def run(self, image: np.ndarray, *, heading_deg: float, rng: Any = None, record: bool = False,
            box: np.ndarray | None = None, attitude_reading: Any = None) -> tuple[LocateResult, Any]:
        """:meth:`AerialMatcher.run` with the height above ground from the DEM; the result's
        extras add ``ground_elevation_m``, ``height_above_ground_m`` and ``altitude_asl_m``.
        ``attitude_reading`` (tilt, roll, σ in degrees) turns each search's camera to it."""
        kw = {} if attitude_reading is None else {"attitude_reading": attitude_reading}
        if self.altitude_m is None:
            res, trace = self.base.run(image, heading_deg=heading_deg, rng=rng, record=record, box=box, **kw)
            z = self.terrain.ground_under(self.base.camera, res.x, res.y, res.heading_deg)
            return self._with(res, z, self.base.camera.height_m), trace
        z0 = self.terrain.median_in(self.base.bounds if box is None else box)
        m = self._matcher(self._height(z0))
        res, trace = m.run(image, heading_deg=heading_deg, rng=rng, record=record, box=box, **kw)
        z1 = self.terrain.ground_under(m.camera, res.x, res.y, res.heading_deg)
        h1 = self._height(z1)
        if abs(h1 - m.camera.height_m) > TERRAIN_RESEARCH * m.camera.height_m:
            m = self._matcher(h1)
            near = 3.0 * m.ortho.cell_m * m.coarse_factor
            res, trace = m.run(image, heading_deg=res.heading_deg, rng=rng, record=record,
                               box=np.array([[res.x - near, res.x + near], [res.y - near, res.y + near]]), **kw)
            z1 = self.terrain.ground_under(m.camera, res.x, res.y, res.heading_deg)
        return self._with(res, z1, m.camera.height_m), trace

    def geojson(self, res: LocateResult, **kw: Any) -> dict[str, Any]:
        """The base matcher's GeoJSON Feature (with this result's height above ground)."""
        return self.base.geojson(res, **kw)

    # ------------------------------------------------------------ internals
    def _height(self, ground_m: float) -> float:
        h = self.altitude_m - ground_m
        if not h > 1.0:
            raise MapError(f"altitude_m = {self.altitude_m:g} m is not above the ground ({ground_m:.1f} m on the DEM)")
        return float(h)

    def _matcher(self, height_m: float) -> Any:
        key = round(height_m, 1)
        if key not in self._by_height:  # two threads may both build one: harmless, the same matcher
            self._by_height[key] = self.base.with_camera(self.base.camera.with_(height_m=key))
        return self._by_height[key]

    def _with(self, res: LocateResult, ground: float, height: float) -> LocateResult:
        """``res`` with the terrain's values: the footprint's ground elevation at the answer,
        the height above it (from the altitude when given, else the searched height) and the
        altitude above the datum (``altitude_m`` stays the height the search used)."""
        k = float(res.extra.get("scale", 1.0))
        above = self.altitude_m - ground if self.altitude_m is not None else height * k
        extra = {**res.extra, "ground_elevation_m": float(ground), "height_above_ground_m": float(above),
                 "altitude_asl_m": float(ground + above)}
        return replace(res, extra=extra)
