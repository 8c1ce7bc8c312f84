"""A simulated humanoid head camera on a RoboCup field: the project's own frame renderer.

Every (super-sampled) pixel is a ray ``camera.pixel_rays(uv, heading_deg=heading)`` of
``conventions.md`` from ``C = (x, y, height_m)``. Rays going down meet ``z = 0`` at
``(x, y) + t·ray`` and take the colour of the field there: white paint where
``field.distance_to_paint == 0``, green carpet over ``field.carpet``, grey floor beyond
(:mod:`.texture`). Walls with boards and an audience close the room (:mod:`.room`); goal
posts, robots and a ball (:mod:`.shapes`) are ray-cast analytically, nearest hit first
(:mod:`.caster`); lighting, blur and sensor noise come last (:mod:`.photometric`).

Speed comes from two caches. Per camera (:mod:`.rays`): the rays at heading 0 and their
ground offsets, which do not depend on the heading except for a rotation about z. Per
field and venue (:mod:`.texture`, :mod:`.room`): the carpet and its paint baked into a
5 mm texture (plus a 2 cm level for far rows, against aliasing). A frame is then one
affine transform and one ``cv2.remap`` of that texture, a few ray casts inside the screen
boxes of the objects in view, a downsample and the photometric chain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Iterable, Sequence

import cv2
import numpy as np

from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera

from ..field import FieldModel
from .caster import _draw_objects
from .light import draw_light, light_texture
from .photometric import _photometric
from .rays import _ray_grid
from .room import _draw_walls, _room
from .shapes import _goal_groups, _random_objects, _robot
from .texture import _draw_ground, _ground_texture

__all__ = ["Scene", "render_frame", "visible_line_points"]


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
    sun_patches : int
        Windows' worth of sunlight on the carpet (:mod:`.light`): bright striped
        parallelograms, gain 1.7–2.5, overexposing the paint in them; fixed in the venue.
    hard_shadows : int
        Long shadows with sharp edges on the carpet (gain 0.35–0.6); fixed in the venue.
    extra_balls : int
        Balls besides ``ball`` lying on the field (a practice session's).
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
    sun_patches: int = 0
    hard_shadows: int = 0
    extra_balls: int = 0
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
            "sun_patches": isinstance(self.sun_patches, (int, np.integer)) and 0 <= self.sun_patches <= 20,
            "hard_shadows": isinstance(self.hard_shadows, (int, np.integer)) and 0 <= self.hard_shadows <= 50,
            "extra_balls": isinstance(self.extra_balls, (int, np.integer)) and 0 <= self.extra_balls <= 20,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise MapmatchError(f"Scene: out-of-range value for {', '.join(bad)}")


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
    light = light_texture(field, int(scene.sun_patches), int(scene.hard_shadows), scene.world_seed)
    if light is not None:
        draw_light(buf, grid, light, x, y, heading)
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
        raise MapmatchError(f"spacing_m must be positive, got {spacing_m}")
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
