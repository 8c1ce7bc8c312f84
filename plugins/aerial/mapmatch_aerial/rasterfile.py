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

from mapmatch.errors import MapError

__all__ = ["GDAL_CONFIG", "open_raster", "checked_path"]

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
            yield ds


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
