"""The per-camera ray grid: every sub-pixel's ray at heading 0, and what follows from it.

A camera's rays depend on its heading only through a rotation about z, so the grid (rays,
ground hits, texture bands, the image-coordinate ranges of rows and columns) is built once
per camera and super-sampling factor and cached; :func:`_regions` uses it to find the
sub-pixels that can see a box in the world.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from mapmatch.geometry import Camera

# rows whose median pixel footprint exceeds this (m) use the coarse texture level
_COARSE_FOOTPRINT = 0.012


@dataclass(frozen=True)
class _RayGrid:
    """Rays of every sub-pixel at heading 0 and what follows from them (heading-free).

    ``ray0`` (rows, cols, 3) world directions; ``t_ground`` (rows, cols) ray parameter of
    the ground hit (inf when the ray does not go down); ``g0`` (rows, cols, 2) ground
    offsets from the camera's ground point (a far sentinel when no hit); ``row_range_max``
    (rows,) farthest ground range in each row (inf with an upward ray); ``bands`` runs of
    rows ``(r0, r1, level)`` sharing a texture level (-1: no ground at all);
    ``row_ny``, ``col_nx`` (rows, 2) / (cols, 2) ranges of the undistorted normalised image
    coordinates per row / column, to find the sub-pixels an object can cover.
    """

    rows: int
    cols: int
    ss: int
    ray0: np.ndarray
    t_ground: np.ndarray
    g0: np.ndarray
    row_range_max: np.ndarray
    bands: tuple[tuple[int, int, int], ...]
    row_ny: np.ndarray
    col_nx: np.ndarray


_FAR = 1.0e4  # m: ground offset standing for "no ground hit"; falls outside every texture


@lru_cache(maxsize=4)
def _ray_grid(camera: Camera, ss: int) -> _RayGrid:
    rows, cols = camera.height * ss, camera.width * ss
    # Sub-pixel centres: pixel (u, v) spans [u − ½, u + ½] (conventions: (0, 0) is a centre).
    us = (np.arange(cols) + 0.5) / ss - 0.5
    vs = (np.arange(rows) + 0.5) / ss - 0.5
    uv = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
    rays = camera.pixel_rays(uv, heading_deg=0.0)
    n = _mul(rays, camera.rotation(0.0).T)  # back to camera axes: (nx, ny, 1)
    n = (n[:, :2] / n[:, 2:3]).reshape(rows, cols, 2)
    down = -rays[:, 2]
    with np.errstate(divide="ignore"):
        t = np.where(down > 1e-9, camera.height_m / down, np.inf)
    g0 = rays[:, :2] * np.where(np.isfinite(t), t, 0.0)[:, None]
    rng_ = np.hypot(g0[:, 0], g0[:, 1])
    far = ~np.isfinite(t) | (rng_ > _FAR)
    g0[far] = _FAR
    rng_[~np.isfinite(t)] = np.inf
    g0 = g0.reshape(rows, cols, 2).astype(np.float32)
    grid = _RayGrid(
        rows=rows, cols=cols, ss=ss,
        ray0=rays.reshape(rows, cols, 3).astype(np.float32),
        t_ground=t.reshape(rows, cols).astype(np.float32),
        g0=g0,
        row_range_max=rng_.reshape(rows, cols).max(axis=1),
        bands=_texture_bands(g0, far.reshape(rows, cols)),
        row_ny=np.column_stack([n[..., 1].min(axis=1), n[..., 1].max(axis=1)]),
        col_nx=np.column_stack([n[..., 0].min(axis=0), n[..., 0].max(axis=0)]),
    )
    for a in (grid.ray0, grid.t_ground, grid.g0):
        a.setflags(write=False)
    return grid


def _mul(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``v @ M.T`` for many 3-vectors without BLAS (whose threads crawl on a busy machine)."""
    return v[:, 0:1] * M[:, 0] + v[:, 1:2] * M[:, 1] + v[:, 2:3] * M[:, 2]


def _texture_bands(g0: np.ndarray, far: np.ndarray) -> tuple[tuple[int, int, int], ...]:
    """Runs of rows sharing a texture level, chosen by the median ground footprint per row."""
    dv = np.hypot(*np.moveaxis(np.diff(g0, axis=0, append=g0[-1:] * 2 - g0[-2:-1]), -1, 0))
    du = np.hypot(*np.moveaxis(np.diff(g0, axis=1, append=g0[:, -1:] * 2 - g0[:, -2:-1]), -1, 0))
    foot = np.where(far, np.nan, np.maximum(du, dv))
    level = np.full(len(g0), -1)
    has = ~far.all(axis=1)
    with np.errstate(invalid="ignore"):
        med = np.nanmedian(foot[has], axis=1) if has.any() else np.array([])
    level[has] = (med > _COARSE_FOOTPRINT).astype(int)
    cuts = np.flatnonzero(np.diff(level)) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [len(level)]])
    return tuple((int(a), int(b), int(level[a])) for a, b in zip(starts, ends))


_EDGES = np.array([(a, b) for a in range(8) for b in range(8) if a < b and bin(a ^ b).count("1") == 1])
_CORNER_BITS = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], bool)


def _regions(grid: _RayGrid, R: np.ndarray, C: np.ndarray,
             boxes: np.ndarray) -> list[tuple[slice, slice] | None]:
    """Sub-pixel rows and columns that can see each world box (k, 2, 3); None if out of view.

    Each box is clipped against a near plane in camera coordinates, so boxes beside or
    partly behind the camera still get a correct (conservative) screen rectangle.
    """
    corners = np.where(_CORNER_BITS, boxes[:, 1:2], boxes[:, 0:1])  # (k, 8, 3)
    pc = (corners - C) @ R
    eps = 1e-3
    a, b = pc[:, _EDGES[:, 0]], pc[:, _EDGES[:, 1]]  # (k, 12, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = (eps - a[..., 2]) / (b[..., 2] - a[..., 2])
        cut = a + f[..., None] * (b - a)  # where each edge crosses the near plane
    cross = (a[..., 2] > eps) != (b[..., 2] > eps)
    pts = np.concatenate([pc, cut], axis=1)
    ok = np.concatenate([pc[..., 2] > eps, cross], axis=1)
    z = np.where(ok, pts[..., 2], 1.0)
    n = pts[..., :2] / z[..., None]
    lo = np.where(ok[..., None], n, np.inf).min(axis=1)   # (k, 2)
    hi = np.where(ok[..., None], n, -np.inf).max(axis=1)
    rows = (grid.row_ny[None, :, 1] >= lo[:, 1:2]) & (grid.row_ny[None, :, 0] <= hi[:, 1:2])
    cols = (grid.col_nx[None, :, 1] >= lo[:, 0:1]) & (grid.col_nx[None, :, 0] <= hi[:, 0:1])
    out: list[tuple[slice, slice] | None] = []
    ss = grid.ss
    for r, c in zip(rows, cols):  # whole output pixels (blocks of ss × ss sub-pixels)
        ri, ci = np.flatnonzero(r), np.flatnonzero(c)
        out.append((slice(ri[0] // ss * ss, -(-(ri[-1] + 1) // ss) * ss),
                    slice(ci[0] // ss * ss, -(-(ci[-1] + 1) // ss) * ss)) if len(ri) and len(ci) else None)
    return out
