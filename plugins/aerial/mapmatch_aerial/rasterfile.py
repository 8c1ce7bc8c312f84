"""Opening a raster file so that GDAL reads that file and nothing a file could point it at.

A GeoTIFF names no other files, but GDAL looks for side-car files (``.aux.xml``, ``.ovr``,
world files) beside it, and a VRT — an XML file that is also a raster — may name any file
or URL as its source. A map path is a path on disk: GDAL's virtual file systems
(``/vsicurl/``, ``/vsis3/``, ``/vsizip/``, …) and URLs are refused, VRTs are opened only
when the caller asks (``allow_vrt``), and every read runs in a :class:`rasterio.Env` scoped to
it (:data:`GDAL_CONFIG`: no directory listing, no side-car metadata, no network) — nothing is
set globally.
"""

from __future__ import annotations

import contextlib
import re
import warnings
from os import PathLike, fspath
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from mapmatch.errors import MapError

__all__ = ["GDAL_CONFIG", "open_raster", "checked_path", "WindowReader"]

# GDAL configuration of every read (scoped by rasterio.Env, never set globally)
GDAL_CONFIG: dict[str, str] = {
    "GDAL_DISABLE_READDIR_ON_OPEN": "EMPTY_DIR",  # no side-car discovery (.ovr, .aux.xml, world files)
    "GDAL_PAM_ENABLED": "NO",  # neither read nor write .aux.xml metadata beside the map
    "CPL_VSIL_CURL_ALLOWED_EXTENSIONS": ".mapmatch-reads-no-network",  # /vsicurl/ and its kin open nothing
    "GDAL_HTTP_MAX_RETRY": "0",
    "GDAL_HTTP_TIMEOUT": "1",
    "GDAL_VRT_ENABLE_PYTHON": "NO",  # a VRT's pixel functions in Python never run
    "GDAL_VRT_ENABLE_RAWRASTERBAND": "NO",  # a VRT cannot read arbitrary bytes of other files
}

_VIRTUAL = re.compile(r"^(/vsi[a-z0-9_]*/|[a-z][a-z0-9+.-]*://|[a-z0-9_]+:)", re.IGNORECASE)


def checked_path(path: Any, *, what: str = "map") -> Path:
    """``path`` as a file on disk.

    Raises
    ------
    MapError
        For a GDAL virtual path, a URL, a connection string, a missing file or a directory.
    """
    if not isinstance(path, (str, PathLike)):
        raise MapError(f"{what} must be a file path, got {type(path).__name__}")
    text = fspath(path)
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    if _VIRTUAL.match(text) and not re.match(r"^[a-z]:[\\/]", text, re.IGNORECASE):  # C:\ is a path
        raise MapError(f"{what} {text!r} is not a file on disk: GDAL virtual paths (/vsi…), URLs and "
                       "connection strings are not read (download the file first)")
    p = Path(text)
    if not p.exists():
        raise MapError(f"{what} file not found: {p}")
    if p.is_dir():
        raise MapError(f"{what} path is a directory: {p}")
    return p


@contextlib.contextmanager
def open_raster(path: Any, *, allow_vrt: bool = False, what: str = "map") -> Iterator[Any]:
    """Open a GeoTIFF (or, when allowed, a VRT) for reading; read from it inside the block.

    Parameters
    ----------
    path : path-like
        A file on disk.
    allow_vrt : bool, keyword-only
        Also open a GDAL VRT (it may read the files it names; never the network).
    what : str, keyword-only
        What the file is, for messages (``"map"``, ``"DEM"``).

    Yields
    ------
    rasterio.DatasetReader
        Open inside a :class:`rasterio.Env` with :data:`GDAL_CONFIG`.

    Raises
    ------
    MapError
        For a path that is not a file on disk, a VRT without ``allow_vrt``, or a file GDAL
        cannot read as a GeoTIFF.
    """
    rasterio = _rasterio()
    p = checked_path(path, what=what)
    with rasterio.Env(**GDAL_CONFIG):
        ds = None
        with warnings.catch_warnings():
            # rasterio warns (NotGeoreferencedWarning) on files we judge ourselves, with a clear error
            warnings.simplefilter("ignore")
            for driver in ("GTiff", "VRT") if allow_vrt else ("GTiff",):
                try:
                    ds = rasterio.open(p, driver=driver)
                    break
                except rasterio.errors.RasterioIOError as exc:
                    error = exc
        if ds is None:
            if not allow_vrt and _looks_like_vrt(p):
                raise MapError(f"{what} {p} is a GDAL VRT, which can make GDAL read other files; "
                               f"pass -O allow_vrt=true (allow_vrt=True) if you trust it") from None
            raise MapError(f"cannot read {what} {p} as a GeoTIFF: {error}") from None
        with ds:
            try:
                yield ds
            except rasterio.errors.RasterioError as exc:
                # a file that opens but cannot be read to its end: truncated or damaged
                why = str(exc.__cause__ or exc).strip().splitlines()[0][:200]
                raise MapError(f"cannot read {what} {p}: the file is damaged or truncated ({why})") from None


class WindowReader:
    """Reads rows of a working grid from an open raster: straight from its blocks when the grid
    is the file's own pixel grid (north-up or south-up), else through GDAL's warper from the
    coarsest overview at least twice as fine as the cell.

    Parameters
    ----------
    ds : rasterio.DatasetReader
        Open inside :func:`open_raster` (the overviews it opens share that scope).
    frame : MapFrame
        The working frame (``kind``, ``crs``, ``source_crs``).
    bands : sequence of int, keyword-only
    cell_m : float, keyword-only
        The working cell, metres.
    origin : (left, top), keyword-only
        The working grid's west and north edges (the whole map's), metres.
    shape : (rows, cols), keyword-only
        The whole map's working grid.
    nodata : float, keyword-only
        Fill of cells without data.
    native_cell_m : float, keyword-only
        The file's pixel in ground metres (which overview is fine enough).
    crs_given : bool, keyword-only
        The frame's source CRS overrides the file's.
    """

    def __init__(self, ds: Any, frame: Any, *, bands: Any, cell_m: float, origin: tuple[float, float],
                 shape: tuple[int, int], nodata: float, native_cell_m: float, crs_given: bool = False) -> None:
        self.ds, self.frame, self.bands, self.nodata = ds, frame, tuple(bands), nodata
        cell, (left, top) = float(cell_m), origin
        t = ds.transform
        self.flip = t.e > 0
        north = t.f if not self.flip else t.f + t.e * ds.height
        self.direct = (frame.kind != "metric" and t.b == 0 and t.d == 0 and abs(abs(t.e) - t.a) <= 1e-9 * t.a
                       and abs(t.a - cell) <= 1e-9 * cell and abs(t.c - left) <= 1e-6 * cell
                       and abs(north - top) <= 1e-6 * cell)
        self._opened: list[Any] = []
        self.vrt = None if self.direct else self._warped(cell, left, top, shape, native_cell_m, crs_given)

    def read_into(self, out: np.ndarray, c0: int, r0: int, cols: int, rows: int) -> None:
        """Fill ``out`` (rows, cols, bands) with the grid's cells from column ``c0``, row ``r0``."""
        from rasterio.windows import Window

        for i, b in enumerate(self.bands):
            if self.direct:
                if self.flip:  # south-up: working row r is file row height − 1 − r
                    a = self.ds.read(b, window=Window(c0, self.ds.height - r0 - rows, cols, rows))[::-1]
                else:
                    a = self.ds.read(b, window=Window(c0, r0, cols, rows))
            else:
                a = self.vrt.read(b, window=Window(c0, r0, cols, rows))
            out[..., i] = a

    def close(self) -> None:
        """Close the warper and any overview opened for it."""
        for obj in reversed(self._opened):
            obj.close()
        self._opened.clear()

    def _warped(self, cell: float, left: float, top: float, shape: tuple[int, int], native: float,
                crs_given: bool) -> Any:
        import rasterio
        from rasterio.enums import Resampling
        from rasterio.transform import Affine
        from rasterio.vrt import WarpedVRT

        ds, frame, src = self.ds, self.frame, self.ds
        # the coarsest overview at least twice as fine as the cell: far less to read, and the
        # average over 2 × 2 or more of its pixels hides how it was made (often nearest-neighbour)
        levels = [k for k, f in enumerate(ds.overviews(self.bands[0])) if 2 * f <= cell / native * (1 + 1e-6)]
        if levels:
            src = rasterio.open(ds.name, driver=ds.driver, overview_level=levels[-1])
            self._opened.append(src)
        kw: dict[str, Any] = {}
        if frame.kind == "local":
            if src.crs is not None:  # its CRS is ignored: the coordinates are taken as they are
                kw.update(src_crs=src.crs, crs=src.crs)
        elif crs_given or src.crs is None:
            kw.update(src_crs=frame.source_crs.to_wkt(), crs=frame.crs.to_wkt())
        else:
            kw.update(crs=frame.crs.to_wkt())
        rows, cols = shape
        vrt = WarpedVRT(src, transform=Affine(cell, 0.0, left, 0.0, -cell, top), width=cols, height=rows,
                        resampling=Resampling.average, src_nodata=ds.nodata, nodata=self.nodata, **kw)
        self._opened.append(vrt)
        return vrt


def _looks_like_vrt(p: Path) -> bool:
    try:
        with open(p, "rb") as f:
            head = f.read(1024)
    except OSError:
        return False
    return b"<VRTDataset" in head


def _rasterio() -> Any:
    try:
        import rasterio
    except ImportError as exc:  # pragma: no cover - a dependency of the plugin
        raise MapError(f"reading GeoTIFF maps needs rasterio: {exc}") from None
    return rasterio
