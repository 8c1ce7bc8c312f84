"""One orthophoto written as the maps real users bring: other CRSs, units and orientations,
and metadata that contradicts itself.

Each variant shows the same ground as the source (resampled by GDAL where its grid differs),
so a view located on it must land where it lands on the source. :class:`Variant` says what
the plugin should do with it — locate it (``options`` are what the user passes, e.g.
``crs="local"``) or refuse it with a message naming the fix — and how to bring an answer
back into the source's CRS to compare.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["Variant", "VARIANTS", "write_variants", "run_variants", "LOCAL_OFFSET"]

VARIANTS = ("epsg3857", "feet", "local", "mislabelled", "mislabelled_fixed", "south_up", "rotated", "kilometres")
LOCAL_OFFSET = (-480_000.0, -5_200_000.0)  # the local variant's coordinates: the source's, shifted


@dataclass(frozen=True)
class Variant:
    """A map variant and what the plugin should make of it.

    Attributes
    ----------
    name : str
    path : Path
    options : dict
        Locator options a user passes for it (``crs=...``).
    located : bool
        True: it must be located like the source; False: refused with a message holding ``fix``.
    fix : str
        What the refusal must name (e.g. ``"-O crs="``).
    to_source : callable
        ``to_source(result) -> (x, y)`` in the source CRS (metres).
    """

    name: str
    path: Path
    options: dict[str, Any] = field(default_factory=dict)
    located: bool = True
    fix: str = ""
    to_source: Callable[[Any], tuple[float, float]] | None = None


def write_variants(source: str | Path, directory: str | Path, *, names: Sequence[str] = VARIANTS) -> list[Variant]:
    """Write the variants of a GeoTIFF in a projected metric CRS (bands 1–3) into ``directory``.

    Parameters
    ----------
    source : path
        The original map (e.g. a NAIP tile, EPSG:26914).
    directory : path
        Where to write them (a temporary folder; nothing here is data to keep).
    names : sequence of str, keyword-only
        Which of :data:`VARIANTS`.

    Returns
    -------
    list of Variant
    """
    import rasterio
    from pyproj import CRS, Transformer
    from rasterio.enums import Resampling
    from rasterio.transform import Affine
    from rasterio.warp import calculate_default_transform, reproject

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    with rasterio.open(source) as ds:
        data = ds.read([1, 2, 3])
        t, crs, nodata = ds.transform, ds.crs, ds.nodata
        w, h, bounds = ds.width, ds.height, ds.bounds
    src_crs = CRS.from_user_input(crs.to_wkt())
    base = {"driver": "GTiff", "count": 3, "dtype": "uint8", "nodata": nodata if nodata is not None else 0,
            "tiled": True, "blockxsize": 256, "blockysize": 256, "compress": "deflate"}

    def back_from(frame_crs: Any) -> Callable[[Any], tuple[float, float]]:
        def to_source(res: Any) -> tuple[float, float]:
            tr = Transformer.from_crs(frame_crs, src_crs, always_xy=True)
            x, y = tr.transform(res.x, res.y)
            return float(x), float(y)
        return to_source

    def same(res: Any) -> tuple[float, float]:
        return float(res.x), float(res.y)

    def write(name: str, arr: np.ndarray, **prof: Any) -> Path:
        p = out / f"{name}.tif"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # NotGeoreferencedWarning for the CRS-less variant
            with rasterio.open(p, "w", width=arr.shape[2], height=arr.shape[1], **base, **prof) as o:
                o.write(arr)
        return p

    def warped(dst_crs: Any, dst_t: Any = None, shape: tuple[int, int] | None = None) -> tuple[np.ndarray, Any]:
        if dst_t is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PendingDeprecationWarning)  # inside rasterio
                dst_t, dw, dh = calculate_default_transform(crs, dst_crs, w, h, *bounds)
            shape = (dh, dw)
        arr = np.zeros((3, *shape), np.uint8)
        for k in range(3):
            reproject(data[k], arr[k], src_transform=t, src_crs=crs, dst_transform=dst_t, dst_crs=dst_crs,
                      src_nodata=base["nodata"], dst_nodata=base["nodata"], resampling=Resampling.bilinear)
        return arr, dst_t

    found: list[Variant] = []
    for name in names:
        if name == "epsg3857":
            arr, t2 = warped("EPSG:3857")
            found.append(Variant(name, write(name, arr, crs="EPSG:3857", transform=t2)))
        elif name == "feet":
            arr, t2 = warped("EPSG:2265")  # NAD83 / North Dakota North (ftUS), the NAIP area's state plane
            found.append(Variant(name, write(name, arr, crs="EPSG:2265", transform=t2)))
        elif name == "local":
            lt = Affine(t.a, t.b, t.c + LOCAL_OFFSET[0], t.d, t.e, t.f + LOCAL_OFFSET[1])
            p = write(name, data, transform=lt)
            found.append(Variant(name, p, {"crs": "local"},
                                 to_source=lambda r: (float(r.x) - LOCAL_OFFSET[0], float(r.y) - LOCAL_OFFSET[1])))
        elif name in ("mislabelled", "mislabelled_fixed"):
            p = write("mislabelled", data, crs="EPSG:4326", transform=t)
            if name == "mislabelled":
                found.append(Variant(name, p, located=False, fix="-O crs=EPSG:"))
            else:
                found.append(Variant(name, p, {"crs": src_crs.to_string()}, to_source=same))
        elif name == "south_up":
            st = Affine(t.a, 0.0, t.c, 0.0, -t.e, t.f + t.e * h)
            found.append(Variant(name, write(name, data[:, ::-1], crs=crs, transform=st), to_source=same))
        elif name == "rotated":
            a = math.radians(25.0)
            cx, cy = t.c + t.a * w / 2, t.f + t.e * h / 2
            side = int(math.ceil(math.hypot(w, h)))
            px = abs(t.a)
            ca, sa = math.cos(a), math.sin(a)
            # columns run along (cos a, sin a), rows along (sin a, −cos a): north-up turned by a
            rt = Affine(px * ca, px * sa, 0.0, px * sa, -px * ca, 0.0)
            x0 = cx - (rt.a * side / 2 + rt.b * side / 2)
            y0 = cy - (rt.d * side / 2 + rt.e * side / 2)
            rt = Affine(rt.a, rt.b, x0, rt.d, rt.e, y0)
            arr, _ = warped(crs, rt, (side, side))
            found.append(Variant(name, write(name, arr, crs=crs, transform=rt), to_source=same))
        elif name == "kilometres":
            km = CRS.from_proj4("+proj=tmerc +lat_0=0 +lon_0=-99 +k=0.9996 +x_0=500000 +y_0=0 +ellps=GRS80 "
                                "+units=km +no_defs")  # the source's UTM 14N, in kilometres
            kt = Affine(t.a / 1000, 0.0, t.c / 1000, 0.0, t.e / 1000, t.f / 1000)
            p = write(name, data, crs=km.to_wkt(), transform=kt)
            found.append(Variant(name, p, located=False, fix="metres, feet or degrees"))
        else:
            raise ValueError(f"unknown variant {name!r}; known: {', '.join(VARIANTS)}")
    # variants resampled into a UTM zone: compare through their working frame
    from ..georef import MapFile

    done = []
    for v in found:
        if v.located and v.to_source is None:
            frame = MapFile.open(v.path, **v.options).frame
            v = Variant(v.name, v.path, v.options, v.located, v.fix, back_from(frame.crs))
        done.append(v)
    return done


def run_variants(map_path: str, views_path: str, *, frames: int, seed: int, optimiser: str,
                 options: dict[str, Any], cameras: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """The views of the pair ``(map_path, views_path)`` located on every variant of ``map_path``
    (written to a temporary folder, deleted after): per variant, success and mean error
    against the same frames' on the original, or the refusal's message."""
    import sys
    import tempfile

    from mapmatch.errors import MapmatchError
    from mapmatch.geometry import angle_diff_deg

    from ..plugin import make_ortho
    from .crossepoch import SUCCESS_DEG, SUCCESS_M, _map_opts, _matcher, _search_opts, _tag, _views, make_frames

    ortho = make_ortho(map_path, **_map_opts(options))
    fr = make_frames(_views(views_path), frames, rng=[seed, _tag(views_path)], also_on=ortho.raster,
                     cameras=cameras)

    def errors(o: Any, back: Callable[[Any], tuple[float, float]]) -> list[tuple[float, float]]:
        out = []
        for i, f in enumerate(fr):
            res = _matcher(o, f["camera"], optimiser, _search_opts(options)).locate(
                f["image"], heading_deg=f["prior_deg"], rng=seed + i)
            x, y = back(res)
            out.append((math.hypot(x - f["x"], y - f["y"]),
                        abs(float(angle_diff_deg(res.heading_deg, f["heading_deg"])))))
        return out

    def mean_ok(e: list[tuple[float, float]]) -> tuple[float, float | None]:
        ok = [m for m, d in e if m <= SUCCESS_M and d <= SUCCESS_DEG]
        return len(ok) / len(e), (float(np.mean(ok)) if ok else None)

    base = errors(ortho, lambda r: (float(r.x), float(r.y)))
    rows = []
    with tempfile.TemporaryDirectory(prefix="mapmatch-variants-") as tmp:
        for v in write_variants(map_path, tmp):
            try:
                o = make_ortho(str(v.path), **{**_map_opts(options), **v.options})
            except MapmatchError as exc:
                rows.append({"name": v.name, "located": False, "expected": v.located, "message": str(exc)})
                print(f"variant {v.name}: refused: {exc}", file=sys.stderr)
                continue
            e = errors(o, v.to_source)
            succ, mean = mean_ok(e)
            rows.append({"name": v.name, "located": True, "expected": v.located, "frame": o.raster.frame.reason,
                         "success": succ, "mean_error_m": mean, "original_success": mean_ok(base)[0],
                         "original_mean_error_m": mean_ok(base)[1]})
            print(f"variant {v.name}: {100 * succ:.0f}% (original {100 * mean_ok(base)[0]:.0f}%)", file=sys.stderr)
    return rows
