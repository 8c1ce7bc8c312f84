"""An on-disk cache of prepared maps, so that a second ``Locator`` on the same map is fast.

Building a map can take a second or more (a soccer field's exact distances at 1 cm, an
orthophoto's edges); a navigation stack that restarts, or a one-shot CLI call, should not
pay that every time. A map source that can name what it is built from
(:class:`~mapmatch.contracts.CacheableMapSource`) has its grid stored once, keyed by that
name, the code that builds it and the versions of mapmatch and numpy; later builds read
it back (the same arrays, bit for bit).

The cache lives in ``$MAPMATCH_CACHE_DIR`` when set, else in the user's cache folder
(``$XDG_CACHE_HOME/mapmatch`` or ``~/.cache/mapmatch``). When no folder is writable (a
read-only install with no home), maps are built every time: nothing fails.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from .grid import MapGrid

__all__ = ["MapCache", "default_cache_dir"]

_FORMAT = 1  # bump when the stored layout changes


def default_cache_dir() -> Path | None:
    """Where prepared maps are cached: ``$MAPMATCH_CACHE_DIR`` (empty: none), else the user
    cache folder (None when there is no home to put it in)."""
    env = os.environ.get("MAPMATCH_CACHE_DIR")
    if env is not None:
        return Path(env) if env else None
    base = os.environ.get("XDG_CACHE_HOME") or (os.environ.get("LOCALAPPDATA") if sys.platform == "win32" else None)
    if base:
        return Path(base) / "mapmatch"
    try:
        home = Path.home()
    except (RuntimeError, KeyError):  # no HOME and no passwd entry
        return None
    return home / ".cache" / "mapmatch"


class MapCache:
    """Prepared map grids on disk, keyed by what they are built from.

    Parameters
    ----------
    directory : path or None
        The cache folder (created when needed); None: :func:`default_cache_dir`.
    enabled : bool, keyword-only
        False: build every time, store nothing.
    notify : callable, optional, keyword-only
        ``notify(message)`` before a map that is not cached yet is built (a command-line
        tool tells its user why the first run takes longer; the library itself prints
        nothing).
    quiet : bool, keyword-only
        True: a folder that cannot be written is skipped without the ``RuntimeWarning``
        (for what is cheap to rebuild).

    Notes
    -----
    Thread- and process-safe: a grid is written to a temporary file and renamed into
    place, so a reader sees a whole file or none. A damaged file is rebuilt.
    """

    def __init__(self, directory: str | os.PathLike[str] | None = None, *, enabled: bool = True,
                 notify: Callable[[str], None] | None = None, quiet: bool = False) -> None:
        self.directory = Path(directory) if directory is not None else default_cache_dir()
        self.enabled = enabled and self.directory is not None
        self.notify = notify
        self._warned, self._told = quiet, False

    def _building(self) -> None:
        if self.notify is not None and not self._told:
            self._told = True
            self.notify(f"preparing the map (once: it is kept in {self.directory} for the next runs)")

    def grid(self, key: Mapping[str, Any], build: Callable[[], MapGrid], *, code: Iterable[str] = (),
             distance_pads: Callable[[MapGrid], Iterable[int]] | None = None) -> MapGrid:
        """The grid named ``key``: read from the cache, or built by ``build()`` and stored.

        Parameters
        ----------
        key : mapping
            JSON-able description of the map (its geometry or file digest and settings).
        build : callable
            Builds the grid when it is not cached.
        code : iterable of str, keyword-only
            Paths of the source files that build it (their content is part of the key, so
            a changed builder never reads a stale grid).
        distance_pads : callable, optional, keyword-only
            ``distance_pads(grid) -> paddings`` of :meth:`MapGrid.distance_padded` to compute
            and store with the grid (they are read back with it).
        """
        if not self.enabled:
            return build()
        path = self.directory / "maps" / f"{_digest(key, code)}.npz"
        grid = _read(path)
        if grid is not None:
            return grid
        self._building()
        grid = build()
        pads = sorted({int(p) for p in distance_pads(grid)}) if distance_pads is not None else []
        self._write(path, grid, pads)
        return grid

    def arrays(self, key: Mapping[str, Any], build: Callable[[], Mapping[str, np.ndarray]], *,
               code: Iterable[str] = ()) -> dict[str, np.ndarray]:
        """Named arrays stored under ``key``: read from the cache, or built by ``build()`` and
        stored — for a plugin whose prepared map is more than one :class:`MapGrid` (the aerial
        plugin's edges and weight pyramid).

        Parameters
        ----------
        key : mapping
            JSON-able description of what the arrays are built from (e.g. a raster's digest
            and the settings).
        build : callable
            ``build() -> {name: ndarray}`` (numeric or boolean arrays, no objects).
        code : iterable of str, keyword-only
            Source files whose content is part of the key.

        Returns
        -------
        dict of str to ndarray
            The arrays as built (read back bit for bit).
        """
        if not self.enabled:
            return dict(build())
        path = self.directory / "arrays" / f"{_digest(key, code)}.npz"
        got = _read_arrays(path)
        if got is not None:
            return got
        self._building()
        out = dict(build())
        self._store(path, out)
        return out

    def _write(self, path: Path, grid: MapGrid, pads: list[int]) -> None:
        self._store(path, _arrays(grid, pads))

    def _store(self, path: Path, arrays: Mapping[str, np.ndarray]) -> None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    np.savez(f, **arrays)
                os.replace(tmp, path)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                raise
        except OSError as exc:  # a read-only or full disk: build every time, say so once
            self.enabled = False
            if not self._warned:
                self._warned = True
                warnings.warn(f"mapmatch: cannot cache maps in {self.directory} ({exc.strerror or exc}); "
                              "maps will be built every time", RuntimeWarning, stacklevel=3)


def _digest(key: Mapping[str, Any], code: Iterable[str]) -> str:
    from . import __version__

    h = hashlib.sha256()
    h.update(json.dumps({"key": key, "format": _FORMAT, "mapmatch": __version__,
                         "numpy": np.__version__}, sort_keys=True, default=str).encode())
    for p in sorted(set(code)):
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:32]


def _arrays(grid: MapGrid, pads: list[int]) -> dict[str, np.ndarray]:
    out = {"features": grid.features, "weights": grid.weights, "search_bounds": grid.search_bounds,
           "scalars": np.array([grid.cell_m, grid.origin[0], grid.origin[1], grid.outside]),
           "meta": np.array(json.dumps(grid.meta, default=str))}
    if grid.optional is not None:
        out["optional"] = grid.optional
    for p in pads:
        out[f"distance_{p}"] = grid.distance_padded(p)
    return out


def _read_arrays(path: Path) -> dict[str, np.ndarray] | None:
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return {name: z[name] for name in z.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # damaged: rebuild
        return None


def _read(path: Path) -> MapGrid | None:
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            cell, x0, y0, outside = (float(v) for v in z["scalars"])
            grid = MapGrid(z["features"].copy(), z["weights"].copy(), cell, (x0, y0), z["search_bounds"].copy(),
                           outside, json.loads(str(z["meta"])), z["optional"].copy() if "optional" in z else None)
            for name in z.files:
                if name.startswith("distance_"):
                    a = z[name].copy()
                    a.setflags(write=False)
                    grid.__dict__.setdefault("_distance", {})[int(name.split("_", 1)[1])] = a
    except (OSError, ValueError, KeyError, EOFError):  # damaged or from another layout: rebuild
        return None
    return grid
