"""``mapmatch bench --plugin aerial --integrity``: the ways an aerial answer goes wrong.

Each group is a set of views a drone engineer meets outside the bench's comfort, with its
truth (views from one NAIP epoch located on another's map):

* ``ordinary`` — one year apart (the cross-epoch bench);
* ``wrong_epoch`` — seven years apart, fields and roads changed;
* ``altitude_off`` — the told altitude 15–30 % off the true one;
* ``tilt_off`` — the told tilt 3–10° off;
* ``off_map`` — views of a place the map does not hold (the tile's other half);
* ``prior_miss`` — a prior window that does not hold the truth;
* ``something_else`` — images of no ortho-photographed ground (noise, a wall, a real
  drone photo of another place at another scale).

An answer is right within 25 m and 5°; a view that shows no place of the map (off the map,
a prior that misses, something else) is wrong whenever it is found.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np

from mapmatch.bench.integrity import row_of
from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera
from mapmatch.testing import shared_data

from ..georef import GeoRaster, read_geotiff
from ..sim import render_view, sample_pose
from .crossepoch import SUCCESS_DEG, SUCCESS_M, bench_camera, jitter

__all__ = ["GROUPS", "run_integrity", "integrity_rows"]

GROUPS = ("ordinary", "wrong_epoch", "altitude_off", "tilt_off", "off_map", "prior_miss", "something_else")

MAP, NEAR, FAR = "m_4709963_se_14_1_20160816.tif", "m_4709963_se_14_1_20150926.tif", "m_4709963_se_14_1_20090818.tif"


def _half(r: GeoRaster, side: str) -> GeoRaster:
    """The west or east half of a raster."""
    cols = r.shape[1] // 2
    if side == "west":
        return replace(r, data=r.data[:, :cols], valid=r.valid[:, :cols], name=f"{r.name} west")
    return replace(r, data=r.data[:, cols:], valid=r.valid[:, cols:], left=r.left + cols * r.cell_m,
                   name=f"{r.name} east")


def _view(view_map: GeoRaster, gen: np.random.Generator, *, on: GeoRaster | None,
          cameras: dict[str, Any]) -> tuple[np.ndarray, Camera, tuple[float, float, float]]:
    from .crossepoch import _inside

    while True:
        cam = bench_camera(gen, **cameras)
        try:
            x, y, h = sample_pose(view_map, cam, rng=gen)
        except MapmatchError:
            continue
        if on is not None and not _inside(on, cam, x, y, h):
            continue
        img = jitter(render_view(view_map, cam, x=x, y=y, heading_deg=h), gen)
        return img, cam, (x, y, h)


def _something_else(gen: np.random.Generator, cam: Camera) -> tuple[np.ndarray, str]:
    """An image of no orthophotographed ground: noise, a plain wall, a real photo of elsewhere."""
    kind = int(gen.integers(4))
    size = (cam.width, cam.height)
    photos = sorted((shared_data(__file__) / "brighton_dji2016" / "images").glob("*.[jJ][pP]*[gG]"))
    if kind == 0 and photos:
        img = cv2.imread(str(photos[int(gen.integers(len(photos)))]), cv2.IMREAD_COLOR)
        if img is not None:
            return cv2.resize(img, size, interpolation=cv2.INTER_AREA), "a real drone photo of another place"
    if kind <= 1:
        noise = gen.integers(0, 256, (cam.height // 6, cam.width // 6, 3), dtype=np.uint8)
        return cv2.resize(noise, size, interpolation=cv2.INTER_LINEAR), "smooth colour noise"
    if kind == 2:
        img = np.full((cam.height, cam.width, 3), gen.integers(60, 200, 3), np.uint8)
        img = (img.astype(np.float32) + gen.normal(0, 6, img.shape)).clip(0, 255).astype(np.uint8)
        return img, "a plain surface with sensor noise"
    img = np.full((cam.height, cam.width, 3), (90, 120, 100), np.uint8)
    for _ in range(int(gen.integers(3, 12))):
        p0 = (int(gen.integers(0, cam.width)), int(gen.integers(0, cam.height)))
        p1 = (int(gen.integers(0, cam.width)), int(gen.integers(0, cam.height)))
        cv2.line(img, p0, p1, tuple(int(v) for v in gen.integers(0, 256, 3)), int(gen.integers(2, 9)))
    return img, "random stripes"


def frames(group: str, n: int, *, naip: Path, rng: Any = 0) -> Iterator[dict[str, Any]]:
    """``n`` frames of ``group``: image, the camera told, the truth (or None), the options
    of the locate (prior window), and the map to locate on (``"full"`` or ``"west"``)."""
    gen = np.random.default_rng(rng)
    near, far = read_geotiff(str(naip / NEAR)), read_geotiff(str(naip / FAR))
    full = read_geotiff(str(naip / MAP))
    cams = {"tilt_deg": (60.0, 90.0), "altitude_m": (600.0, 1500.0)}
    for _ in range(n):
        opts: dict[str, Any] = {}
        if group in ("ordinary", "altitude_off", "tilt_off", "prior_miss"):
            img, cam, truth = _view(near, gen, on=full, cameras=cams)
            told, where = cam, "full"
            if group == "altitude_off":
                k = float(gen.choice([-1, 1]) * gen.uniform(0.15, 0.30))
                told = cam.with_(height_m=cam.height_m * (1 + k))
            elif group == "tilt_off":
                d = float(gen.choice([-1, 1]) * gen.uniform(3.0, 10.0))
                told = cam.with_(tilt_deg=min(cam.tilt_deg + d, 90.0) if d > 0 else cam.tilt_deg + d)
            elif group == "prior_miss":
                # a 600 m window centred 1.5–3 km from the truth, inside the map
                (x0, x1), (y0, y1) = full.bounds
                for _ in range(100):
                    a, r = float(gen.uniform(-math.pi, math.pi)), float(gen.uniform(1500.0, 3000.0))
                    cx, cy = truth[0] + r * math.cos(a), truth[1] + r * math.sin(a)
                    if x0 + 600 < cx < x1 - 600 and y0 + 600 < cy < y1 - 600:
                        break
                opts = {"prior_x": cx, "prior_y": cy, "prior_radius_m": 600.0}
                truth = None
            yield {"group": group, "image": img, "camera": told, "truth": truth, "options": opts, "map": where,
                   "prior_deg": (truth or (0, 0, 0))[2] + float(gen.normal(0, 5.0)) if truth else
                   float(gen.uniform(-180, 180))}
        elif group == "wrong_epoch":
            img, cam, truth = _view(far, gen, on=full, cameras=cams)
            yield {"group": group, "image": img, "camera": cam, "truth": truth, "options": {}, "map": "full",
                   "prior_deg": truth[2] + float(gen.normal(0, 5.0))}
        elif group == "off_map":
            # views of the tile's east half, located on a map of its west half
            small = {"tilt_deg": (75.0, 90.0), "altitude_m": (600.0, 1000.0)}
            img, cam, truth = _view(_half(near, "east"), gen, on=None, cameras=small)
            yield {"group": group, "image": img, "camera": cam, "truth": None, "options": {}, "map": "west",
                   "prior_deg": truth[2] + float(gen.normal(0, 5.0))}
        elif group == "something_else":
            cam = bench_camera(gen, **cams)
            img, _ = _something_else(gen, cam)
            yield {"group": group, "image": img, "camera": cam, "truth": None, "options": {}, "map": "full",
                   "prior_deg": float(gen.uniform(-180, 180))}
        else:
            raise MapmatchError(f"unknown integrity group {group!r}; known: {', '.join(GROUPS)}")


def integrity_rows(n: int, *, seed: int, naip: Path, options: dict[str, Any] | None = None,
                   progress_bar: Any = None) -> list[dict[str, Any]]:
    """Every group, ``n`` frames each, located; one row per answer."""
    from ..plugin import make_ortho
    from .crossepoch import _matcher

    maps = {"full": make_ortho(str(naip / MAP)), "west": None}
    rows = []
    for gi, g in enumerate(GROUPS):
        it = frames(g, n, naip=naip, rng=(seed, gi))
        for k, fr in enumerate(it if progress_bar is None else progress_bar(it, total=n, desc=g)):
            if maps.get(fr["map"]) is None:
                full = read_geotiff(str(naip / MAP))
                maps["west"] = make_ortho(str(naip / MAP), bounds=_half(full, "west").bounds)
            try:
                m = _matcher(maps[fr["map"]], fr["camera"], "pso", {**(options or {}), **fr["options"]})
                r = m.locate(fr["image"], heading_deg=fr["prior_deg"], rng=(seed, gi, k))
            except MapmatchError as exc:
                rows.append(row_of(g, fr["truth"], None, success_m=SUCCESS_M, success_deg=SUCCESS_DEG,
                                   error=type(exc).__name__))
                continue
            rows.append(row_of(g, fr["truth"], r, success_m=SUCCESS_M, success_deg=SUCCESS_DEG))
    return rows


def run_integrity(*, frames_per_group: int, seed: int, out: Path | None, options: dict[str, Any]) -> dict[str, Any]:
    """``mapmatch bench --plugin aerial --integrity``: every group, the report (Markdown + JSON)."""
    from mapmatch.bench.integrity import integrity_markdown, summarise_integrity
    from mapmatch.bench.progress import progress
    from mapmatch.bench.report import write_report

    naip = shared_data(__file__) / "naip"
    if not (naip / MAP).is_file():
        raise MapmatchError(f"the integrity bench needs the NAIP tiles of ../shared/data/naip ({naip / MAP} not found)")
    rows = integrity_rows(frames_per_group, seed=seed, naip=naip, options=options, progress_bar=progress)
    summary = summarise_integrity(rows, ordinary=("ordinary",))
    summary["settings"] = {"frames_per_group": frames_per_group, "seed": seed, "options": options}
    command = f"mapmatch bench --plugin aerial --integrity --frames {frames_per_group} --seed {seed}"
    md = integrity_markdown(summary, title="aerial: integrity", command=command + (f" --out {out}" if out else ""),
                            success="25 m and 5°")
    summary["markdown"] = md
    if out is not None:
        write_report(out, markdown=md, data={**summary, "rows": rows}, name="integrity")
    return summary
