"""A simulated humanoid head camera on a RoboCup field: the project's own frame renderer.

Every (super-sampled) pixel is a ray ``camera.pixel_rays(uv, heading_deg=heading)`` of
``conventions.md`` from ``C = (x, y, height_m)``. Rays going down meet ``z = 0`` at
``(x, y) + t·ray`` and take the colour of the field there: white paint where
``field.distance_to_paint == 0``, green carpet over ``field.carpet``, grey floor beyond.
Walls with boards and an audience close the room; goal posts, robots and a ball are
ray-cast analytically, nearest hit first.

Speed comes from two caches. Per camera (:func:`_ray_grid`): the rays at heading 0 and
their ground offsets, which do not depend on the heading except for a rotation about z.
Per field and venue (:func:`_ground_texture`, :func:`_room`): the carpet and its paint
baked into a 5 mm texture (plus a 2 cm level for far rows, against aliasing). A frame is
then one affine transform and one ``cv2.remap`` of that texture, a few ray casts inside
the screen boxes of the objects in view, a downsample and the photometric chain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from statistics import NormalDist
from typing import Any, Iterable, Sequence

import cv2
import numpy as np

from mapmatch.geometry import Camera

from .field import FieldModel

__all__ = ["Scene", "render_frame", "visible_line_points"]

# Colours are BGR (OpenCV order), 8-bit.
_CARPET_BGR = (52.0, 138.0, 44.0)
_PAINT_BGR = (232.0, 238.0, 236.0)
_FLOOR_BGR = (112, 110, 106)
_CEILING_BGR = (58, 56, 54)
_WHITE = (236.0, 238.0, 238.0)
_GREY = (96.0, 98.0, 100.0)
_LIGHT_GREY = (196.0, 198.0, 200.0)
_NET_BGR = (225.0, 228.0, 228.0)

_TEXEL = 0.005          # ground texture resolution, m (a 5 cm line is 10 texels wide)
_COARSE = 4             # the far level is 4× coarser (2 cm)
_COARSE_FOOTPRINT = 0.012  # rows whose median pixel footprint exceeds this (m) use it
_MARGIN = 0.3           # texture margin of floor around the carpet, m
_ROOM_GAP = 1.5         # floor between the carpet edge and the walls, m
_WALL_HEIGHT = 3.2      # m; above it the ceiling
_WALL_TEXEL = 0.01      # m
_LIGHT = np.array([-0.35, 0.3, 0.89]) / np.linalg.norm([-0.35, 0.3, 0.89])
_AMBIENT, _DIFFUSE = 0.78, 0.3
_NET_ALPHA = 0.22
_BALL_RADIUS = 0.05


@dataclass(frozen=True)
class Scene:
    """Every knob of a frame's difficulty; the defaults give a clean but believable frame.

    Attributes
    ----------
    carpet_texture : float
        Relative amplitude of the carpet's brightness variation (fibre grain, blotches,
        mowing stripes); 0 gives a flat green.
    noise_sigma : float
        Sensor noise, standard deviation in 8-bit levels (per channel, per pixel).
    brightness : float
        Global lighting gain (1 = nominal exposure).
    illumination_gradient : float
        Peak-to-peak relative gain of a smooth lighting ramp across the image, in a
        direction drawn from ``rng``.
    vignetting : float
        Relative darkening in the image corners.
    white_balance : float
        Standard deviation of random per-channel gains (colour cast), drawn from ``rng``.
    robots : int
        Number of white robots placed at random on the carpet (ignored when
        ``obstacles`` are given to :func:`render_frame`); some may be in view.
    ball : bool
        Whether a ball (Ø 0.1 m, white with black patches) lies somewhere on the field.
    line_wear : float
        Fraction of the line paint missing in worn patches, 0..1.
    blur_px : float
        Motion blur length in pixels (direction drawn from ``rng``); 0 for none.
    background : bool
        Walls with advertising boards and an audience (with white-ish areas) around
        the floor; ``False`` leaves a uniform grey beyond the carpet and above the horizon.
    shadows : bool
        Soft contact shadows under robots and the ball.
    supersample : int
        Anti-aliasing factor: ``supersample²`` rays per pixel, 1..4.
    world_seed : int
        Seed of the venue: carpet texture, worn patches and walls. They are properties of
        the room, the same in every frame (and cached); everything that changes between
        frames is drawn from ``rng``.
    """

    carpet_texture: float = 0.06
    noise_sigma: float = 2.0
    brightness: float = 1.0
    illumination_gradient: float = 0.12
    vignetting: float = 0.12
    white_balance: float = 0.02
    robots: int = 3
    ball: bool = True
    line_wear: float = 0.0
    blur_px: float = 0.0
    background: bool = True
    shadows: bool = True
    supersample: int = 2
    world_seed: int = 0

    def __post_init__(self) -> None:
        checks = {
            "carpet_texture": 0 <= self.carpet_texture <= 1,
            "noise_sigma": 0 <= self.noise_sigma <= 100,
            "brightness": 0 < self.brightness <= 10,
            "illumination_gradient": 0 <= self.illumination_gradient <= 1,
            "vignetting": 0 <= self.vignetting <= 1,
            "white_balance": 0 <= self.white_balance <= 0.5,
            "robots": isinstance(self.robots, (int, np.integer)) and 0 <= self.robots <= 50,
            "line_wear": 0 <= self.line_wear <= 1,
            "blur_px": 0 <= self.blur_px <= 100,
            "supersample": isinstance(self.supersample, (int, np.integer)) and 1 <= self.supersample <= 4,
            "world_seed": isinstance(self.world_seed, (int, np.integer)) and self.world_seed >= 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"Scene: out-of-range value for {', '.join(bad)}")


# ====================================================================== public API
def render_frame(
    field: FieldModel,
    camera: Camera,
    *,
    x: float,
    y: float,
    heading_deg: float,
    scene: Scene | None = None,
    rng: Any = None,
    obstacles: Iterable[Sequence[float]] | None = None,
) -> np.ndarray:
    """Render the camera's view of the field at a pose.

    Parameters
    ----------
    field : FieldModel
        Field geometry (lines, carpet, goals).
    camera : Camera
        Intrinsics, distortion, height, tilt and roll; the image size comes from it.
    x, y : float, keyword-only
        Ground point below the camera in the field frame, metres.
    heading_deg : float, keyword-only
        Heading of the optical axis, degrees counter-clockwise from +x.
    scene : Scene, optional, keyword-only
        Difficulty knobs; ``Scene()`` when omitted.
    rng : optional, keyword-only
        Anything ``numpy.random.default_rng`` accepts; same seed, same image.
    obstacles : iterable of (x, y) or (x, y, yaw_deg), optional, keyword-only
        Robot positions in the field frame (metres, yaw in degrees); given, they replace
        the ``scene.robots`` random ones (an empty list means no robots).

    Returns
    -------
    image : ndarray of uint8, shape (camera.height, camera.width, 3)
        BGR image.

    Notes
    -----
    The first frame of a camera (about 1 s: its ray grid) and of a field and venue (under
    1 s: the baked carpet) pay for caches that later frames reuse; a frame then takes a
    few tens of milliseconds. Objects stand where they are in the field frame; occlusion
    is resolved per sub-pixel, nearest hit first (ground, walls, posts, robots, ball).
    """
    scene = scene or Scene()
    # Separate streams, so that e.g. adding the ball does not change the sensor noise.
    objects_rng, photo_rng = np.random.default_rng(rng).spawn(2)
    x, y, heading = float(x), float(y), float(heading_deg)
    grid = _ray_grid(camera, int(scene.supersample))
    buf = np.empty((grid.rows, grid.cols, 4), np.uint8)
    _draw_ground(buf, grid, _ground_texture(field, scene.carpet_texture, scene.line_wear,
                                            scene.world_seed), x, y, heading)
    if scene.background:
        _draw_walls(buf, grid, _room(field, scene.world_seed), x, y, heading, camera.height_m)
    groups = list(_goal_groups(field)) + _random_objects(field, scene, objects_rng, x, y, obstacles)
    _draw_objects(buf, grid, camera, groups, x, y, heading, shadows=scene.shadows)
    if scene.supersample > 1:
        buf = cv2.resize(buf, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    return _photometric(cv2.cvtColor(buf, cv2.COLOR_BGRA2BGR), scene, photo_rng)


def visible_line_points(
    field: FieldModel,
    camera: Camera,
    *,
    x: float,
    y: float,
    heading_deg: float,
    spacing_m: float = 0.025,
    max_range_m: float = 4.5,
    occluders: Iterable[Sequence[float]] | None = None,
) -> np.ndarray:
    """Ground-truth points on the painted line centres that the camera sees.

    Parameters
    ----------
    field : FieldModel
        Field geometry.
    camera : Camera
        The camera.
    x, y, heading_deg : float, keyword-only
        Camera pose (field frame, metres and degrees).
    spacing_m : float, keyword-only
        Sampling step along each line centre, metres.
    max_range_m : float, keyword-only
        Points farther than this from ``(x, y)`` are left out, metres.
    occluders : iterable of (x, y) or (x, y, yaw_deg), optional, keyword-only
        Robots standing on the field (as :func:`render_frame`'s ``obstacles``): points whose
        line of sight one of them blocks are left out. None: occlusion ignored.

    Returns
    -------
    points : ndarray, shape (n, 2)
        Exact line-centre points in the camera's ground frame (+x forward along the
        heading, +y left, metres) that project inside the image
        (``0 ≤ u ≤ width − 1``, ``0 ≤ v ≤ height − 1``).
    """
    if not spacing_m > 0:
        raise ValueError(f"spacing_m must be positive, got {spacing_m}")
    pts = _line_samples(field, float(spacing_m))
    rel = pts - [x, y]
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    local = np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])
    keep = (np.hypot(local[:, 0], local[:, 1]) <= max_range_m) & (local[:, 0] > 0)
    pts, local = pts[keep], local[keep]
    uv, front = camera.project(pts, x=x, y=y, heading_deg=heading_deg)
    with np.errstate(invalid="ignore"):
        inside = front & (uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1) \
            & (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1)
    if camera.has_distortion and inside.any():
        # A distortion polynomial can fold points from outside the field of view back
        # into the image; keep only those whose pixel maps back to the same ground point.
        idx = np.flatnonzero(inside)
        back, ok = camera.pixels_to_ground(uv[idx], heading_deg=heading_deg)
        err = np.hypot(*(back - rel[keep][idx]).T)
        inside[idx] = ok & (err <= 1e-3 * (1 + np.hypot(*local[idx].T)))
    if occluders is not None and inside.any():
        idx = np.flatnonzero(inside)
        inside[idx[_hidden(pts[idx], (x, y, camera.height_m), occluders)]] = False
    return local[inside]


def _hidden(ground: np.ndarray, eye: tuple[float, float, float], robots: Iterable[Sequence[float]]) -> np.ndarray:
    """Which ground points (k, 2) a robot's solids hide from ``eye`` (x, y, z), shape (k,), bool."""
    o = np.asarray(eye, float)
    d = (ground[:, 0] - o[0], ground[:, 1] - o[1], np.full(len(ground), -o[2]))
    hidden = np.zeros(len(ground), bool)
    for ob in robots:
        ob = [float(v) for v in ob]
        for prim in _robot(ob[0], ob[1], ob[2] if len(ob) > 2 else 0.0).prims:
            hidden |= prim.intersect(o, d) < 1.0 - 1e-9  # t = 1 is the ground point itself
    return hidden


@lru_cache(maxsize=8)
def _line_samples(field: FieldModel, spacing: float) -> np.ndarray:
    """Points along every line centre, about ``spacing`` apart, field frame, shape (n, 2)."""
    out = []
    for x0, y0, x1, y1 in field.segments():
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing))
        f = np.linspace(0.0, 1.0, n + 1)[:, None]
        out.append(np.array([x0, y0]) * (1 - f) + np.array([x1, y1]) * f)
    for cx, cy, r in field.circles():
        n = max(8, math.ceil(2 * math.pi * r / spacing))
        a = np.arange(n) * (2 * math.pi / n)
        out.append(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
    pts = np.unique(np.round(np.vstack(out), 9), axis=0)  # shared segment ends once
    pts.setflags(write=False)
    return pts


# ====================================================================== per-camera cache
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


# ====================================================================== venue caches
@dataclass(frozen=True)
class _GroundTexture:
    """Carpet, paint and floor, BGRA uint8, rows along +y and columns along +x.

    ``levels[k]`` has texels ``texels[k]`` metres wide; texel (i, j) of a level is centred
    at ``origin + ((j + ½)·texel, (i + ½)·texel)``.
    """

    levels: tuple[np.ndarray, ...]
    texels: tuple[float, ...]
    origin: tuple[float, float]


@lru_cache(maxsize=4)
def _ground_texture(field: FieldModel, carpet_texture: float, line_wear: float,
                    seed: int) -> _GroundTexture:
    rng = np.random.default_rng([seed, 1])
    (cx0, cx1), (cy0, cy1) = field.carpet
    x0, y0 = cx0 - _MARGIN, cy0 - _MARGIN
    step = _TEXEL * _COARSE  # sizes in whole coarse texels, so both levels align
    nx = _COARSE * math.ceil((cx1 - cx0 + 2 * _MARGIN) / step)
    ny = _COARSE * math.ceil((cy1 - cy0 + 2 * _MARGIN) / step)
    xs = x0 + (np.arange(nx) + 0.5) * _TEXEL
    ys = y0 + (np.arange(ny) + 0.5) * _TEXEL
    cover = _paint_coverage(field, xs, ys)
    if line_wear > 0:
        cover *= _wear(rng, cover, line_wear)
    col = _carpet(rng, xs, ys, carpet_texture)
    paint = np.asarray(_PAINT_BGR, np.float32) * (1 + 0.02 * _smooth_noise(rng, cover.shape, 20))[..., None]
    col += cover[..., None] * (paint - col)
    on = ((xs >= cx0) & (xs <= cx1))[None, :] & ((ys >= cy0) & (ys <= cy1))[:, None]
    col[~on] = _FLOOR_BGR
    fine = np.dstack([np.clip(col + 0.5, 0, 255).astype(np.uint8), np.full(on.shape, 255, np.uint8)])
    coarse = cv2.resize(fine, (nx // _COARSE, ny // _COARSE), interpolation=cv2.INTER_AREA)
    for a in (fine, coarse):
        a.setflags(write=False)
    return _GroundTexture((fine, coarse), (_TEXEL, _TEXEL * _COARSE), (x0, y0))


def _paint_coverage(field: FieldModel, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Fraction of each texel covered by paint, shape (len(ys), len(xs)), float32.

    Paint is where ``field.distance_to_paint == 0``, i.e. within ``line_width / 2`` of a
    line centre. The coverage is linear in that signed distance across one texel, so a
    bilinear lookup puts the 50 % edge on the true edge to a small fraction of a texel.
    Only texels near some line are evaluated (the exact distance is costly).
    """
    half = field.line_width / 2
    reach = half + 2 * _TEXEL
    near = np.zeros((len(ys), len(xs)), bool)
    boxes = [(min(a, c), max(a, c), min(b, d), max(b, d)) for a, b, c, d in field.segments()]
    boxes += [(cx - r, cx + r, cy - r, cy + r) for cx, cy, r in field.circles()]
    for bx0, bx1, by0, by1 in boxes:
        j0, j1 = np.searchsorted(xs, [bx0 - reach, bx1 + reach])
        i0, i1 = np.searchsorted(ys, [by0 - reach, by1 + reach])
        near[i0:i1, j0:j1] = True
    ii, jj = np.nonzero(near)
    d = field.distance_to_centrelines(np.column_stack([xs[jj], ys[ii]])) - half
    cover = np.zeros(near.shape, np.float32)
    cover[ii, jj] = np.clip(0.5 - d / _TEXEL, 0.0, 1.0)
    return cover


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cell: float) -> np.ndarray:
    """Smooth random field with features about ``cell`` texels across, unit std, float32."""
    small = rng.standard_normal((int(shape[0] / cell) + 3, int(shape[1] / cell) + 3)).astype(np.float32)
    big = cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return (big - big.mean()) / (big.std() + 1e-9)


def _carpet(rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray, amp: float) -> np.ndarray:
    """Carpet colour per texel, float32 (ny, nx, 3): grain, blotches, patches and stripes."""
    shape = (len(ys), len(xs))
    base = np.asarray(_CARPET_BGR, np.float32)
    if amp == 0:
        return np.broadcast_to(base, shape + (3,)).copy()
    grain = rng.standard_normal(shape).astype(np.float32)
    grain = cv2.GaussianBlur(grain, (0, 0), sigmaX=0.9, sigmaY=0.7)  # fibre tufts, ~1 cm
    grain /= grain.std() + 1e-9
    blotch = _smooth_noise(rng, shape, 0.10 / _TEXEL)
    patch = _smooth_noise(rng, shape, 0.8 / _TEXEL)
    # Mowing / roll stripes: soft bands across one axis of the field.
    width = rng.uniform(0.5, 1.0)
    along_x = rng.random() < 0.5
    coord = xs[None, :] if along_x else ys[:, None]
    stripes = np.tanh(2.5 * np.sin(np.pi * (coord - coord.min()) / width)).astype(np.float32)
    lum = 1 + amp * (0.45 * grain + 0.5 * blotch + 0.5 * patch + 0.7 * stripes)
    hue = amp * _smooth_noise(rng, shape, 0.4 / _TEXEL)  # a little yellow/blue drift
    col = base * lum[..., None]
    col[..., 2] += 25 * hue
    col[..., 0] -= 15 * hue
    return col


def _wear(rng: np.random.Generator, cover: np.ndarray, fraction: float) -> np.ndarray:
    """Multiplier removing about ``fraction`` of the painted texels in blotchy patches."""
    if fraction >= 1:
        return np.zeros_like(cover)
    n = 0.75 * _smooth_noise(rng, cover.shape, 0.06 / _TEXEL) \
        + 0.25 * _smooth_noise(rng, cover.shape, 0.015 / _TEXEL)
    painted = cover > 0.5
    q = float(np.quantile(n[painted], fraction)) if painted.any() else 0.0
    return np.clip((n - q) / 0.2 + 0.5, 0.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class _Room:
    """Walls at ``x = ±rx``, ``y = ±ry``; ``tex`` BGRA unrolled along the perimeter.

    Perimeter coordinate ``s`` runs anticlockwise (seen from above) from the corner
    ``(rx, −ry)``; texture row 0 is the wall top ``height``.
    """

    rx: float
    ry: float
    height: float
    tex: np.ndarray


@lru_cache(maxsize=4)
def _room(field: FieldModel, seed: int) -> _Room:
    rx = float(field.carpet[0, 1]) + _ROOM_GAP
    ry = float(field.carpet[1, 1]) + _ROOM_GAP
    rng = np.random.default_rng([seed, 2])
    w, h = math.ceil(4 * (rx + ry) / _WALL_TEXEL), math.ceil(_WALL_HEIGHT / _WALL_TEXEL)
    tex = np.empty((h, w, 3), np.uint8)
    tex[:] = (150, 160, 170)  # plain wall above the audience
    _audience(tex, rng, z0=0.95, z1=2.5)
    _boards(tex, rng, z0=0.05, z1=0.9)
    tex[_zrows(0.0, 0.05, h)] = (30, 30, 30)  # skirting
    tex[_zrows(0.9, 0.95, h)] = (40, 40, 40)  # top rail of the boards
    tex = cv2.GaussianBlur(tex, (0, 0), 1.2)
    out = np.dstack([tex, np.full((h, w), 255, np.uint8)])
    out.setflags(write=False)
    return _Room(rx, ry, _WALL_HEIGHT, out)


def _zrows(z0: float, z1: float, h: int) -> slice:
    """Texture rows of the heights [z0, z1) (row 0 is the wall top)."""
    return slice(max(0, int((_WALL_HEIGHT - z1) / _WALL_TEXEL)), min(h, int((_WALL_HEIGHT - z0) / _WALL_TEXEL)))


def _boards(tex: np.ndarray, rng: np.random.Generator, *, z0: float, z1: float) -> None:
    """Advertising boards, a third of them white with dark lettering (line-like clutter)."""
    # No carpet-like greens: a green board above the field would merge with the carpet
    # for any field-boundary detector, a harder case than these defaults are meant to be.
    palette = [(235, 235, 235), (235, 235, 235), (230, 232, 225), (160, 60, 20), (30, 30, 190),
               (30, 30, 30), (120, 120, 120), (20, 160, 230), (120, 40, 110)]
    rows = _zrows(z0, z1, tex.shape[0])
    c = 0
    while c < tex.shape[1]:
        wd = int(rng.uniform(1.2, 3.5) / _WALL_TEXEL)
        bg = palette[rng.integers(len(palette))]
        tex[rows, c:c + wd] = bg
        ink = (40, 40, 40) if sum(bg) > 500 else (235, 235, 235)
        for _ in range(rng.integers(1, 5)):  # lettering blocks and stripes
            lx, lw = c + int(rng.uniform(0, 0.7) * wd), int(rng.uniform(0.05, 0.4) * wd)
            a, b = sorted(rng.uniform(rows.start, rows.stop, 2).astype(int))
            tex[a:b + 3, lx:min(lx + lw, c + wd)] = ink
        c += wd + int(rng.uniform(0.0, 0.1) / _WALL_TEXEL)


def _audience(tex: np.ndarray, rng: np.random.Generator, *, z0: float, z1: float) -> None:
    """Rows of spectators: dark stands, shirts of every colour (many white), heads."""
    rows = _zrows(z0, z1, tex.shape[0])
    tex[rows] = (45, 42, 40)
    shirts = [(235, 235, 235), (240, 240, 240), (30, 30, 30), (150, 40, 20), (40, 40, 170),
              (130, 60, 120), (40, 180, 220), (120, 120, 120), (200, 200, 205)]
    skins = [(150, 180, 220), (110, 140, 190), (60, 90, 140), (90, 120, 160)]
    n = int(tex.shape[1] * _WALL_TEXEL * rng.uniform(4.0, 7.0))  # spectators per metre
    u = rng.uniform(0, tex.shape[1], n).astype(int)
    zb = rng.uniform(z0, z1 - 0.5, n)
    for ui, z in zip(u, zb):
        r_body = int(rng.uniform(0.17, 0.24) / _WALL_TEXEL)
        vb = int((_WALL_HEIGHT - z - 0.2) / _WALL_TEXEL)
        cv2.ellipse(tex, (int(ui), vb), (r_body, int(0.22 / _WALL_TEXEL)), 0, 180, 360,
                    shirts[rng.integers(len(shirts))], -1)
        cv2.rectangle(tex, (int(ui) - r_body, vb), (int(ui) + r_body, vb + int(0.25 / _WALL_TEXEL)),
                      shirts[rng.integers(len(shirts))], -1)
        cv2.circle(tex, (int(ui), vb - int(0.3 / _WALL_TEXEL)), int(0.1 / _WALL_TEXEL),
                   skins[rng.integers(len(skins))], -1)
    tex[: rows.start] = (150, 160, 170)  # keep heads inside the stands band


# ====================================================================== drawing stages
def _draw_ground(buf: np.ndarray, grid: _RayGrid, tex: _GroundTexture, x: float, y: float,
                 heading: float) -> None:
    """Carpet/paint/floor for every sub-pixel: one affine map and a remap per row band."""
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    border = (*_FLOOR_BGR, 255)
    for r0, r1, level in grid.bands:
        if level < 0:
            buf[r0:r1] = border
            continue
        img, res = tex.levels[level], tex.texels[level]
        # world = (x, y) + Rz(heading)·g0, then to texel coordinates of this level
        M = np.array([[c / res, -s / res, (x - tex.origin[0]) / res - 0.5],
                      [s / res, c / res, (y - tex.origin[1]) / res - 0.5]])
        maps = cv2.transform(grid.g0[r0:r1], M)
        buf[r0:r1] = cv2.remap(img, maps, None, cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=border)


def _draw_walls(buf: np.ndarray, grid: _RayGrid, room: _Room, x: float, y: float,
                heading: float, h: float) -> None:
    """Walls where they are nearer than the ground, in the rows that can reach a wall.

    Walls are far and soft, so they are cast once per output pixel (not per sub-pixel)
    and spread over its sub-pixels; only the wall-or-ground test is per sub-pixel.
    """
    d_min = min(room.rx - x, room.rx + x, room.ry - y, room.ry + y)
    if d_min <= 0:  # camera outside the room: no walls to see
        return
    rows = np.flatnonzero(grid.row_range_max > d_min)
    if not len(rows):
        return
    ss = grid.ss
    r0, r1 = rows[0] // ss * ss, -(-(rows[-1] + 1) // ss) * ss
    ray = grid.ray0[r0 + ss // 2:r1:ss, ss // 2::ss]
    t, col = _wall_cast(ray, room, x, y, heading, h)
    size = (grid.cols, r1 - r0)
    if ss > 1:
        t = cv2.resize(t, size, interpolation=cv2.INTER_NEAREST)
        col = cv2.resize(col, size, interpolation=cv2.INTER_NEAREST)
    seen = t < grid.t_ground[r0:r1]
    # one 32-bit word per BGRA pixel: a 2-D masked copy is much cheaper than a 3-D one
    np.copyto(buf[r0:r1].view(np.uint32)[..., 0], col.view(np.uint32)[..., 0], where=seen)


def _wall_cast(ray: np.ndarray, room: _Room, x: float, y: float, heading: float,
               h: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameter (rows, cols) and BGRA colour (rows, cols, 4) of the wall hit of each ray."""
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    X, Y, Z = ray[..., 0], ray[..., 1], ray[..., 2]
    dx, dy = c * X - s * Y, s * X + c * Y
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = (np.copysign(np.float32(room.rx), dx) - np.float32(x)) / dx
        ty = (np.copysign(np.float32(room.ry), dy) - np.float32(y)) / dy
    on_x = tx < ty
    t = np.where(on_x, tx, ty)
    along = np.where(on_x, y + t * dy, x + t * dx)
    # perimeter offset and direction of the four walls: +x, +y, −x, −y
    wall = np.where(on_x, np.where(dx > 0, 0, 2), np.where(dy > 0, 1, 3))
    off = np.array([room.ry, 2 * room.ry + room.rx, 3 * room.ry + 2 * room.rx,
                    4 * room.ry + 3 * room.rx], np.float32)
    sign = np.array([1, -1, -1, 1], np.float32)
    mx = (off[wall] + sign[wall] * along) / np.float32(_WALL_TEXEL) - np.float32(0.5)
    my = (np.float32(room.height - h) - t * Z) / np.float32(_WALL_TEXEL) - np.float32(0.5)
    col = cv2.remap(room.tex, mx, my, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=(*_CEILING_BGR, 255))
    return t, col


# ====================================================================== objects
class _Prim:
    """A ray-castable solid: ``aabb`` (2, 3) world box, ``colour`` BGR, ``alpha`` (1 = opaque).

    ``intersect`` runs on many rays (a whole screen box), so it returns only the ray
    parameter; ``normal`` and ``shade`` are then evaluated at the hit points alone.
    """

    aabb: np.ndarray
    colour: np.ndarray
    alpha: float = 1.0
    bands: tuple[tuple[float, float, tuple[float, float, float]], ...] = ()  # (z0, z1, colour)

    def intersect(self, o: np.ndarray, d: tuple[np.ndarray, ...]) -> np.ndarray:
        """Ray parameter of the nearest hit of rays ``o + t·d`` (inf on a miss)."""
        raise NotImplementedError

    def normal(self, p: np.ndarray) -> np.ndarray:
        """Unit outward normals (k, 3) at surface points ``p`` (k, 3)."""
        raise NotImplementedError

    def shade(self, p: np.ndarray) -> np.ndarray:
        """Colours (k, 3) at surface points ``p`` (k, 3): base colour (or that of the height
        band the point is in) with Lambert shading."""
        n = self.normal(p)
        lam = np.maximum(n[:, 0] * _LIGHT[0] + n[:, 1] * _LIGHT[1] + n[:, 2] * _LIGHT[2], 0.0)
        base = np.empty((len(p), 3), np.float32)
        base[:] = self.colour
        for z0, z1, col in self.bands:
            base[(p[:, 2] >= z0) & (p[:, 2] < z1)] = col
        return base * (_AMBIENT + _DIFFUSE * lam)[:, None].astype(np.float32)


class _Cylinder(_Prim):
    """Cylinder along world axis ``axis`` through ``centre``, between ``lo`` and ``hi`` on it."""

    def __init__(self, axis: int, centre: Sequence[float], radius: float, lo: float, hi: float,
                 colour: Sequence[float], cap: bool = False) -> None:
        self.axis, self.c, self.r, self.lo, self.hi = axis, np.asarray(centre, float), radius, lo, hi
        self.cap = cap and axis == 2  # a top disc, for solids seen from above
        self.p, self.q = [k for k in range(3) if k != axis]
        box = np.array([self.c - radius, self.c + radius])
        box[:, axis] = lo, hi
        self.aabb, self.colour = box, np.asarray(colour, float)

    def intersect(self, o, d):
        p, q, ax = self.p, self.q, self.axis
        op, oq = float(o[p] - self.c[p]), float(o[q] - self.c[q])
        dp, dq = d[p], d[q]
        a = dp * dp + dq * dq
        b = dp * op + dq * oq
        disc = b * b - a * (op * op + oq * oq - self.r ** 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-b - np.sqrt(disc)) / a
            z = o[ax] + t * d[ax]
            t[~((t > 0) & (z >= self.lo) & (z <= self.hi))] = np.inf  # NaN (no root) too
            if self.cap and o[2] > self.hi:
                tc = (self.hi - o[2]) / d[2]
                on = (tc > 0) & (tc < t) & ((op + tc * dp) ** 2 + (oq + tc * dq) ** 2 <= self.r ** 2)
                t[on] = tc[on]
        return t

    def normal(self, p):
        n = np.zeros_like(p)
        n[:, self.p] = (p[:, self.p] - self.c[self.p]) / self.r
        n[:, self.q] = (p[:, self.q] - self.c[self.q]) / self.r
        if self.cap:
            top = p[:, 2] >= self.hi - 1e-6
            n[top] = (0.0, 0.0, 1.0)
        return n


class _Box(_Prim):
    """Box standing on its base: centre (cx, cy), half sizes (hx, hy), z in [z0, z1], yaw."""

    def __init__(self, cx: float, cy: float, hx: float, hy: float, z0: float, z1: float,
                 yaw: float, colour: Sequence[float]) -> None:
        self.cx, self.cy, self.cs, self.sn = cx, cy, math.cos(yaw), math.sin(yaw)
        self.lo, self.hi = np.array([-hx, -hy, z0]), np.array([hx, hy, z1])
        ext = abs(hx * self.cs) + abs(hy * self.sn), abs(hx * self.sn) + abs(hy * self.cs)
        self.aabb = np.array([[cx - ext[0], cy - ext[1], z0], [cx + ext[0], cy + ext[1], z1]])
        self.colour = np.asarray(colour, float)

    def _local(self, x: Any, y: Any) -> tuple[Any, Any]:
        return self.cs * x + self.sn * y, -self.sn * x + self.cs * y

    def intersect(self, o, d):
        lo_ = (*self._local(float(o[0] - self.cx), float(o[1] - self.cy)), float(o[2]))
        ld = (*self._local(d[0], d[1]), d[2])
        with np.errstate(divide="ignore", invalid="ignore"):
            tn, tf = None, None
            for k in range(3):  # slab method
                t1, t2 = (self.lo[k] - lo_[k]) / ld[k], (self.hi[k] - lo_[k]) / ld[k]
                n_, f_ = np.minimum(t1, t2), np.maximum(t1, t2)
                tn = n_ if tn is None else np.maximum(tn, n_)
                tf = f_ if tf is None else np.minimum(tf, f_)
            tn[~((tn <= tf) & (tn > 0))] = np.inf
        return tn

    def normal(self, p):
        lx, ly = self._local(p[:, 0] - self.cx, p[:, 1] - self.cy)
        loc = np.column_stack([lx, ly, p[:, 2]])
        mid, half = (self.lo + self.hi) / 2, (self.hi - self.lo) / 2
        rel = (loc - mid) / half  # ±1 on the face that was hit
        k = np.abs(rel).argmax(axis=1)
        nl = np.zeros_like(p)
        nl[np.arange(len(p)), k] = np.sign(rel[np.arange(len(p)), k])
        return np.column_stack([self.cs * nl[:, 0] - self.sn * nl[:, 1],
                                self.sn * nl[:, 0] + self.cs * nl[:, 1], nl[:, 2]])


class _Sphere(_Prim):
    """Sphere; with ``rot`` (3, 3) it wears black pentagons (a soccer ball) in that orientation."""

    def __init__(self, centre: Sequence[float], radius: float, colour: Sequence[float],
                 rot: np.ndarray | None = None) -> None:
        self.c, self.r, self.rot = np.asarray(centre, float), radius, rot
        self.aabb, self.colour = np.array([self.c - radius, self.c + radius]), np.asarray(colour, float)

    def intersect(self, o, d):
        oc = o - self.c
        a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        b = d[0] * oc[0] + d[1] * oc[1] + d[2] * oc[2]
        disc = b * b - a * float(oc @ oc - self.r ** 2)
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / a
            t[~(t > 0)] = np.inf
        return t

    def normal(self, p):
        return (p - self.c) / self.r

    def shade(self, p):
        col = super().shade(p)
        if self.rot is not None:
            nb = np.abs(self.normal(p) @ self.rot)
            col[(nb @ _PENTAGONS.T).max(axis=1) > 0.95] *= 0.12  # black patches
        return col


# The 12 vertex directions of an icosahedron (pentagon centres of a truncated icosahedron),
# folded to one octant by |·|: enough to pattern the ball.
_PHI = (1 + 5 ** 0.5) / 2
_PENTAGONS = np.array([[0, 1, _PHI], [1, _PHI, 0], [_PHI, 0, 1]]) / math.sqrt(1 + _PHI ** 2)


class _Plane(_Prim):
    """Axis-aligned rectangle ``coord[axis] = value`` within ``box`` (a translucent net)."""

    def __init__(self, axis: int, box: Any, colour: Sequence[float], alpha: float) -> None:
        self.axis, self.aabb = axis, np.asarray(box, float)
        self.value = float(self.aabb[0, axis])
        self.colour, self.alpha = np.asarray(colour, float), alpha

    def intersect(self, o, d):
        k = self.axis
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.value - o[k]) / d[k]
            ok = t > 0
            for j in range(3):
                if j != k:
                    pj = o[j] + t * d[j]
                    ok &= (pj >= self.aabb[0, j]) & (pj <= self.aabb[1, j])
        t[~ok] = np.inf
        return t

    def shade(self, p):
        return np.broadcast_to(np.asarray(self.colour, np.float32), p.shape)  # unlit haze


@dataclass(frozen=True)
class _Group:
    """Primitives culled together; ``shadow`` = (x, y, radius, strength) on the ground or None."""

    prims: tuple[_Prim, ...]
    aabb: np.ndarray
    boxes: np.ndarray  # (k, 2, 3) the primitives' boxes
    shadow: tuple[float, float, float, float] | None = None


def _group(prims: list[_Prim], shadow: tuple[float, float, float, float] | None = None) -> _Group:
    boxes = np.array([p.aabb for p in prims])
    return _Group(tuple(prims), np.array([boxes[:, 0].min(0), boxes[:, 1].max(0)]), boxes, shadow)


@lru_cache(maxsize=8)
def _goal_groups(field: FieldModel) -> tuple[_Group, ...]:
    """Both goals: white posts and crossbar, thin frame bars and a translucent net."""
    L, g, gh, dp = field.length / 2, field.goal_width / 2, field.goal_height, field.goal_depth
    r, rf = field.post_diameter / 2, field.goal_bar_diameter / 2
    out = []
    for sx in (-1.0, 1.0):
        xb = sx * (L + dp)
        xa, xz = sorted((sx * L, xb))
        prims: list[_Prim] = [_Cylinder(2, (sx * L, sy * g, 0), r, 0, gh, _WHITE, cap=True) for sy in (-1, 1)]
        prims.append(_Cylinder(1, (sx * L, 0, gh - r), r, -g - r, g + r, _WHITE))
        for sy in (-1, 1):
            prims.append(_Cylinder(2, (xb, sy * g, 0), rf, 0, gh, _LIGHT_GREY, cap=True))
            prims.append(_Cylinder(0, (0, sy * g, gh - rf), rf, xa, xz, _LIGHT_GREY))
            prims.append(_Cylinder(0, (0, sy * g, rf), rf, xa, xz, _WHITE))
        prims.append(_Cylinder(1, (xb, 0, gh - rf), rf, -g, g, _LIGHT_GREY))
        prims.append(_Cylinder(1, (xb, 0, rf), rf, -g, g, _WHITE))
        prims.append(_Plane(0, [[xb, -g, 0], [xb, g, gh]], _NET_BGR, _NET_ALPHA))
        for sy in (-1, 1):
            prims.append(_Plane(1, [[xa, sy * g, 0], [xz, sy * g, gh]], _NET_BGR, _NET_ALPHA))
        prims.append(_Plane(2, [[xa, -g, gh], [xz, g, gh]], _NET_BGR, _NET_ALPHA))
        out.append(_group(prims))
    return tuple(out)


# Humanoid robot parts in the robot's frame (x forward, y left): kind, lx, ly, dims,
# colour, grey height bands (joints). About 0.31 m across the arms and 0.555 m tall.
# Few parts on purpose: each costs a fixed overhead per frame.
_ROBOT_PARTS = (
    ("box", 0.02, 0.055, (0.08, 0.045, 0.0, 0.035), _LIGHT_GREY, ()),            # feet
    ("cyl", 0.0, 0.055, (0.043, 0.035, 0.29), _WHITE, ((0.15, 0.19, _GREY),)),   # legs, knees
    ("box", 0.0, 0.0, (0.06, 0.09, 0.29, 0.47), _WHITE, ((0.29, 0.33, _GREY),)), # hips, torso
    ("cyl", 0.0, 0.125, (0.031, 0.23, 0.46), _WHITE, ((0.23, 0.37, _GREY),)),    # arms
    ("cyl", 0.0, 0.0, (0.030, 0.46, 0.49), _GREY, ()),                           # neck
    ("sph", 0.0, 0.0, (0.055, 0.50), _WHITE, ()),                                # head
)


def _robot(x: float, y: float, yaw_deg: float) -> _Group:
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    prims: list[_Prim] = []
    for kind, lx, ly, dims, colour, bands in _ROBOT_PARTS:
        for side in ((1, -1) if ly else (1,)):
            wx, wy = x + c * lx - s * ly * side, y + s * lx + c * ly * side
            if kind == "box":
                part: _Prim = _Box(wx, wy, dims[0], dims[1], dims[2], dims[3], yaw, colour)
            elif kind == "cyl":
                part = _Cylinder(2, (wx, wy, 0), dims[0], dims[1], dims[2], colour, cap=True)
            else:
                part = _Sphere((wx, wy, dims[1]), dims[0], colour)
            part.bands = bands
            prims.append(part)
    return _group(prims, shadow=(x, y, 0.24, 0.4))


def _random_objects(field: FieldModel, scene: Scene, rng: np.random.Generator, x: float, y: float,
                    obstacles: Iterable[Sequence[float]] | None) -> list[_Group]:
    """Robots (given, or at random on the carpet) and the ball, none on top of the camera."""
    taken = [(x, y, 0.45)]  # keep-out discs: the camera's own robot
    groups = []
    if obstacles is not None:
        for ob in obstacles:
            ob = [float(v) for v in ob]
            groups.append(_robot(ob[0], ob[1], ob[2] if len(ob) > 2 else 0.0))
            taken.append((ob[0], ob[1], 0.3))
    else:
        (ax0, ax1), (ay0, ay1) = field.carpet - [[-0.2, 0.2]]
        for _ in range(scene.robots):
            px, py = _free_spot(rng, (ax0, ax1), (ay0, ay1), taken, 0.3)
            groups.append(_robot(px, py, rng.uniform(-180, 180)))
            taken.append((px, py, 0.3))
    if scene.ball:
        (bx0, bx1), (by0, by1) = field.bounds
        px, py = _free_spot(rng, (bx0, bx1), (by0, by1), taken, 0.1)
        q, _ = np.linalg.qr(rng.standard_normal((3, 3)))  # random orientation of the pattern
        groups.append(_group([_Sphere((px, py, _BALL_RADIUS), _BALL_RADIUS, _WHITE, rot=q)],
                             shadow=(px, py, 0.06, 0.5)))
    return groups


def _free_spot(rng: np.random.Generator, xr: tuple[float, float], yr: tuple[float, float],
               taken: list[tuple[float, float, float]], radius: float) -> tuple[float, float]:
    """A uniform random point in the box clear of the keep-out discs (last draw if none is)."""
    for _ in range(50):
        px, py = rng.uniform(*xr), rng.uniform(*yr)
        if all(math.hypot(px - tx, py - ty) > r + radius for tx, ty, r in taken):
            break
    return float(px), float(py)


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


def _draw_objects(buf: np.ndarray, grid: _RayGrid, camera: Camera, groups: list[_Group],
                  x: float, y: float, heading: float, *, shadows: bool) -> None:
    """Shadows, then opaque parts nearest-first by depth test, then translucent nets."""
    if not groups:
        return
    R = camera.rotation(heading)
    C = np.array([x, y, camera.height_m])
    greg = _regions(grid, R, C, np.array([g.aabb for g in groups]))
    seen = [(g, r) for g, r in zip(groups, greg) if r is not None]
    if not seen:
        return
    if shadows:
        for g, _ in seen:
            if g.shadow is not None:
                _draw_shadow(buf, grid, R, C, g.shadow, heading)
    caster = _Caster(grid, buf, C, heading)
    jobs = [(p, reg) for g, _ in seen for p, reg in zip(g.prims, _regions(grid, R, C, g.boxes))
            if reg is not None]
    for p, reg in sorted(jobs, key=lambda j: j[0].alpha < 1):  # nets last, over what they veil
        caster.cast(p, reg)


class _Caster:
    """Ray-casts primitives into the sub-pixel buffers with a depth test.

    A primitive is cast once per output pixel (at one of its sub-pixels); pixels within
    one pixel of its silhouette are cast again at every sub-pixel. Interior pixels copy
    their sample to all their sub-pixels, which the final area downsample averages back.
    (A bar narrower than a pixel is still hit by most per-pixel samples, and each hit
    refines its neighbourhood, so thin goal-frame bars stay continuous.)
    """

    def __init__(self, grid: _RayGrid, buf: np.ndarray, C: np.ndarray, heading: float) -> None:
        self.grid, self.buf, self.C, self.ss = grid, buf, C, grid.ss
        self.cs, self.sn = math.cos(math.radians(heading)), math.sin(math.radians(heading))
        self.depth = grid.t_ground.copy()  # the ground hit is the first thing to beat
        self.buf32 = buf.view(np.uint32)[..., 0]
        self.flat = (buf.reshape(-1, 4), self.depth.reshape(-1), grid.ray0.reshape(-1, 3))

    def _rot(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ray directions at this heading from heading-0 ones (..., 3)."""
        X, Y = r[..., 0], r[..., 1]
        return self.cs * X - self.sn * Y, self.sn * X + self.cs * Y, r[..., 2]

    def cast(self, p: _Prim, reg: tuple[slice, slice]) -> None:
        rr, cc = reg
        ss, o = self.ss, self.ss // 2
        if ss == 1:
            self._fine_box(p, rr, cc)
            return
        d = self._rot(self.grid.ray0[rr.start + o:rr.stop:ss, cc.start + o:cc.stop:ss])
        t = p.intersect(self.C, d)
        hit = np.isfinite(t)
        if not hit.any():
            return
        h, w = t.shape
        D = self.depth[rr, cc]
        B = self.buf32[rr, cc]  # one 32-bit word per BGRA sub-pixel: long 2-D inner loops
        if p.alpha < 1:  # an unlit translucent net: blend in place, edges do not matter
            near = _upsample(t, ss) < D
            veiled = cv2.convertScaleAbs(self.buf[rr, cc], alpha=1 - p.alpha,
                                         beta=p.alpha * float(np.mean(p.colour)))
            np.copyto(B, veiled.view(np.uint32)[..., 0], where=near)
            return
        u8, k3 = hit.view(np.uint8), np.ones((3, 3), np.uint8)
        inner = cv2.erode(u8, k3, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)
        edge = cv2.dilate(u8, k3).view(bool) & ~inner
        if inner.any():
            ri, ci = np.nonzero(inner)
            pts = self.C + t[ri, ci, None] * np.column_stack([a[ri, ci] for a in d])
            col = np.zeros((h, w, 4), np.uint8)
            col[ri, ci, :3] = np.clip(p.shade(pts) + 0.5, 0, 255).astype(np.uint8)
            col[..., 3] = 255
            tb = _upsample(np.where(inner, t, np.inf).astype(np.float32), ss)
            near = tb < D
            np.copyto(D, tb, where=near)
            np.copyto(B, _upsample(col, ss).view(np.uint32)[..., 0], where=near)
        if edge.any():
            ri, ci = np.nonzero(edge)
            sub = np.arange(ss)
            rows = (rr.start + ri * ss)[:, None, None] + sub[None, :, None]
            cols = (cc.start + ci * ss)[:, None, None] + sub[None, None, :]
            self._fine(p, (rows * self.grid.cols + cols).reshape(-1))

    def _fine_box(self, p: _Prim, rr: slice, cc: slice) -> None:
        """Cast at every sub-pixel of a screen box."""
        d = self._rot(self.grid.ray0[rr, cc])
        t = p.intersect(self.C, d)
        ri, ci = np.nonzero(t < self.depth[rr, cc])
        if len(ri):
            pts = self.C + t[ri, ci, None] * np.column_stack([a[ri, ci] for a in d])
            self._write(p, (ri + rr.start) * self.grid.cols + (ci + cc.start), t[ri, ci], pts)

    def _fine(self, p: _Prim, idx: np.ndarray) -> None:
        """Cast at the sub-pixels with flat indices ``idx``."""
        d = self._rot(self.flat[2][idx])
        t = p.intersect(self.C, d)
        ok = t < self.flat[1][idx]
        if ok.any():
            pts = self.C + t[ok, None] * np.column_stack([a[ok] for a in d])
            self._write(p, idx[ok], t[ok], pts)

    def _write(self, p: _Prim, idx: np.ndarray, t: np.ndarray, pts: np.ndarray) -> None:
        """Shade depth-tested hits at flat sub-pixels ``idx`` and write colour and depth."""
        colour, depth, _ = self.flat
        col = p.shade(pts)
        if p.alpha < 1:
            col = colour[idx, :3] * np.float32(1 - p.alpha) + col * np.float32(p.alpha)
        else:
            depth[idx] = t
        colour[idx, :3] = np.clip(col + 0.5, 0, 255).astype(np.uint8)


def _upsample(a: np.ndarray, ss: int) -> np.ndarray:
    """Each element of ``a`` (h, w[, c]) repeated over an ss × ss block."""
    return cv2.resize(a, (a.shape[1] * ss, a.shape[0] * ss), interpolation=cv2.INTER_NEAREST)


def _draw_shadow(buf: np.ndarray, grid: _RayGrid, R: np.ndarray, C: np.ndarray,
                 shadow: tuple[float, float, float, float], heading: float) -> None:
    """Darken the ground around an object's foot (soft contact shadow of overhead lights)."""
    sx, sy, rad, k = shadow
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    reg = _regions(grid, R, C, np.array([[[sx - rad, sy - rad, 0], [sx + rad, sy + rad, 0.001]]]))[0]
    if reg is None:
        return
    g = grid.g0[reg]
    ex = C[0] + c * g[..., 0] - s * g[..., 1] - sx
    ey = C[1] + s * g[..., 0] + c * g[..., 1] - sy
    f = 1 - k * np.exp(-(ex * ex + ey * ey) * (2.0 / rad ** 2))
    sub = buf[reg]
    sub[..., :3] = (sub[..., :3] * f[..., None]).astype(np.uint8)


# ====================================================================== photometry
def _photometric(img: np.ndarray, scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Lighting gain and gradient, vignetting, colour cast, motion blur and sensor noise."""
    H, W = img.shape[:2]
    u = np.linspace(-1, 1, W, dtype=np.float32)
    v = np.linspace(-1, 1, H, dtype=np.float32) * (H / W)
    phi = rng.uniform(0, 2 * math.pi)
    a = 0.5 * scene.illumination_gradient
    gain = (1 + a * math.cos(phi) * u)[None, :] + (a * math.sin(phi) * v)[:, None]
    r2 = ((u * u)[None, :] + (v * v)[:, None]) / (1 + (H / W) ** 2)  # 1 in the corners
    gain *= (1 - scene.vignetting * r2) * scene.brightness
    wb = 1 + scene.white_balance * rng.standard_normal(3)
    # cv2 element-wise ops on float32: several times faster than numpy's on one core
    out = cv2.multiply(img.astype(np.float32), cv2.merge([gain * float(w) for w in wb]))
    if scene.blur_px > 0:
        out = cv2.filter2D(out, -1, _line_kernel(scene.blur_px, rng.uniform(0, math.pi)),
                           borderType=cv2.BORDER_REFLECT)
    if scene.noise_sigma > 0:
        # Gaussian noise by table lookup on random bytes: 10× cheaper than standard_normal.
        idx = np.frombuffer(rng.bytes(out.size), np.uint8).reshape(out.shape)
        noise = cv2.LUT(idx, _NOISE_TABLE * np.float32(scene.noise_sigma))
    else:
        noise = np.zeros_like(out)
    return cv2.addWeighted(out, 1.0, noise, 1.0, 0.0, dtype=cv2.CV_8U)  # rounds, saturates


def _noise_table() -> np.ndarray:
    # normal quantiles of 256 equal-probability bins
    z = np.array([NormalDist().inv_cdf((k + 0.5) / 256) for k in range(256)])
    return (z / z.std()).astype(np.float32)


_NOISE_TABLE = _noise_table()


def _line_kernel(length: float, angle: float) -> np.ndarray:
    """Normalised motion-blur kernel: a segment of ``length`` px at ``angle`` rad, splatted."""
    k = 2 * math.ceil(length / 2) + 1
    ker = np.zeros((k, k), np.float32)
    f = np.linspace(-0.5, 0.5, max(2, int(length * 4) + 1)) * length
    px, py = k // 2 + f * math.cos(angle), k // 2 + f * math.sin(angle)
    x0, y0 = np.floor(px).astype(int), np.floor(py).astype(int)
    wx, wy = px - x0, py - y0
    for dx_, dy_, w in ((0, 0, (1 - wx) * (1 - wy)), (1, 0, wx * (1 - wy)),
                        (0, 1, (1 - wx) * wy), (1, 1, wx * wy)):
        np.add.at(ker, (np.clip(y0 + dy_, 0, k - 1), np.clip(x0 + dx_, 0, k - 1)), w)
    return ker / ker.sum()
