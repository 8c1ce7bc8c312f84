"""Simulated flights over an orthophoto: a lawn-mower survey or a straight transect.

A survey aircraft flies its lines at a constant airspeed through a steady wind: to hold a
line it crabs into the wind, so the camera (fixed to the airframe) looks off the line by
the crab angle, and the ground speed changes with the line's direction. Its height above
the ground wanders slowly (a barometer holds the pressure altitude, not the height over
the terrain), the gimbal wobbles by a degree or two, and each frame carries what the
navigation system reports: the motion since the previous frame in the previous camera
frame (velocity × dt from VIO or the autopilot, with noise and a small scale bias), a
compass reading and a timestamp. Views are rendered from one orthophoto (another epoch
than the map the flight is tracked on, for a cross-epoch bench).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mapmatch.errors import MapError
from mapmatch.geometry import Camera, wrap_deg

from ..footprint import footprint
from ..georef import GeoRaster
from .render import _on_data, render_view

__all__ = ["FlightPlan", "FlightFrame", "flight_path", "simulate_flight"]


@dataclass(frozen=True)
class FlightPlan:
    """What the aircraft flies and how well it knows its motion.

    Attributes
    ----------
    kind : {"lawnmower", "transect"}
        Parallel lines joined by half-circle turns, or one straight line across the map.
    airspeed_mps : float
        Speed through the air, m/s.
    frame_s : float
        Seconds between frames.
    line_spacing_m : float
        Distance between the survey's lines (lawn-mower), metres.
    lines : int
        Survey lines (lawn-mower).
    wind_mps : float
        Steady wind speed, m/s (its direction is drawn per flight).
    height_change : float
        The height above ground wanders by up to this fraction (one slow sine per flight).
    wobble_deg : float
        1-σ of the gimbal's tilt and roll about their nominal values, degrees.
    odometry_noise : (float, float, float)
        1-σ of each frame's reported motion: metres, fraction of the distance, degrees.
    odometry_bias : float
        Largest scale bias of the reported distances (uniform in ± this, per flight).
    compass_sigma_deg : float
        1-σ of each compass reading, degrees.
    """

    kind: str = "lawnmower"
    airspeed_mps: float = 45.0
    frame_s: float = 2.0
    line_spacing_m: float = 500.0
    lines: int = 3
    wind_mps: float = 8.0
    height_change: float = 0.08
    wobble_deg: float = 1.0
    odometry_noise: tuple[float, float, float] = (0.5, 0.02, 0.3)
    odometry_bias: float = 0.02
    compass_sigma_deg: float = 3.0


@dataclass(frozen=True)
class FlightFrame:
    """One frame of a flight: the image, its truth and what the aircraft reported.

    Attributes
    ----------
    image : ndarray, shape (height, width, 3)
        BGR uint8.
    x, y, heading_deg : float
        True camera ground point (map metres) and heading (degrees CCW from +x).
    camera : Camera
        The true camera (its height and attitude this frame).
    odometry : (float, float, float) or None
        Reported motion since the previous frame ``(dx, dy, dtheta_deg)`` in the previous
        camera frame (+x along its heading, +y to its left); None on the first frame.
    compass_deg : float
        Reported heading, degrees CCW from +x.
    timestamp : float
        Seconds since the flight's start.
    """

    image: np.ndarray
    x: float
    y: float
    heading_deg: float
    camera: Camera
    odometry: tuple[float, float, float] | None
    compass_deg: float
    timestamp: float


def flight_path(plan: FlightPlan, region: np.ndarray, *, wind: np.ndarray, rng: Any) -> np.ndarray:
    """The true ground points and headings of every frame, shape (n, 3): ``(x, y, heading_deg)``.

    The lines run along the region's longer side (lawn-mower: ``lines`` of them, centred,
    ``line_spacing_m`` apart, joined by half circles; transect: the diagonal), flown at
    the ground speed the wind leaves and crabbed into it.

    Parameters
    ----------
    plan : FlightPlan
    region : ndarray, shape (2, 2)
        ``[[xmin, xmax], [ymin, ymax]]`` the camera's ground point stays in, metres.
    wind : ndarray, shape (2,)
        Wind velocity, m/s.
    rng : seed or Generator
        Which way round the lines are flown.

    Raises
    ------
    MapError
        When the region cannot hold the plan's lines.
    """
    gen = np.random.default_rng(rng)
    (x0, x1), (y0, y1) = np.asarray(region, float)
    along_x = (x1 - x0) >= (y1 - y0)
    length, width = (x1 - x0, y1 - y0) if along_x else (y1 - y0, x1 - x0)
    if length <= 0 or width < 0:
        raise MapError("the map is too small for this camera's flight")
    pts: list[np.ndarray] = []
    if plan.kind == "transect":
        pts = [np.array([0.0, 0.0]), np.array([length, width])]
        path = _densify(pts, 1.0)
    elif plan.kind == "lawnmower":
        span = plan.line_spacing_m * (plan.lines - 1)
        if span > width or plan.lines < 1:
            raise MapError(f"{plan.lines} lines {plan.line_spacing_m:g} m apart do not fit the map's "
                           f"{width:.0f} m (fewer lines or a lower camera)")
        r = plan.line_spacing_m / 2.0
        v0 = (width - span) / 2.0
        segs: list[np.ndarray] = []
        for i in range(plan.lines):
            v = v0 + i * plan.line_spacing_m
            a, b = (r, length - r) if i % 2 == 0 else (length - r, r)
            segs.append(_densify([np.array([a, v]), np.array([b, v])], 1.0))
            if i + 1 < plan.lines:  # a half circle to the next line
                t = np.linspace(-math.pi / 2, math.pi / 2, 200)
                cx = b
                side = 1.0 if i % 2 == 0 else -1.0
                segs.append(np.column_stack([cx + side * r * np.cos(t), v + r + r * np.sin(t)]))
        path = np.concatenate(segs)
    else:
        raise MapError(f"unknown flight kind {plan.kind!r}; valid: lawnmower, transect")
    if gen.random() < 0.5:  # start from either end
        path = path[::-1]
    xy = np.column_stack([x0 + path[:, 0], y0 + path[:, 1]]) if along_x else \
        np.column_stack([x0 + path[:, 1], y0 + path[:, 0]])
    return _fly(xy, plan, np.asarray(wind, float))


def _densify(pts: list[np.ndarray], step: float) -> np.ndarray:
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(int(np.hypot(*(b - a)) / step), 1)
        out.append(a + (b - a) * np.linspace(0, 1, n, endpoint=False)[:, None])
    out.append(pts[-1][None])
    return np.concatenate(out)


def _fly(xy: np.ndarray, plan: FlightPlan, wind: np.ndarray) -> np.ndarray:
    """Walk the polyline ``xy`` at the ground speed the wind leaves on each direction;
    a pose every ``frame_s``, crabbed into the wind."""
    seg = np.diff(xy, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    poses, pos = [], 0.0
    while pos <= s[-1]:
        i = min(int(np.searchsorted(s, pos, side="right")) - 1, len(seg) - 1)
        u = seg[i] / max(np.hypot(*seg[i]), 1e-9)
        p = xy[i] + u * (pos - s[i])
        # hold the track u: the air velocity's cross-track part cancels the wind's
        cross = u[0] * wind[1] - u[1] * wind[0]
        crab = math.asin(max(-0.9, min(0.9, -cross / plan.airspeed_mps)))
        track = math.atan2(u[1], u[0])
        heading = track + crab
        ground = plan.airspeed_mps * math.cos(crab) + float(u @ wind)
        poses.append((float(p[0]), float(p[1]), math.degrees(heading)))
        pos += max(ground, 1.0) * plan.frame_s
    return np.array(poses)


def simulate_flight(view_map: GeoRaster, camera: Camera, plan: FlightPlan = FlightPlan(), *, rng: Any,
                    also_on: GeoRaster | None = None, max_frames: int | None = None,
                    jitter: Any = None) -> list[FlightFrame]:
    """Fly ``plan`` over ``view_map`` with ``camera`` (its nominal height and attitude).

    Parameters
    ----------
    view_map : GeoRaster
        The orthophoto the views are rendered from.
    camera : Camera
        The nominal camera (what the aircraft would tell a matcher).
    plan : FlightPlan
    rng : seed or Generator, keyword-only
        Wind direction, noise and the flight's direction.
    also_on : GeoRaster or None, keyword-only
        The map the flight is tracked on: the lines are kept where both maps have data.
    max_frames : int or None, keyword-only
        At most this many frames (the first ones).
    jitter : callable or None, keyword-only
        ``jitter(image, generator) -> image``: a photometric change per frame.

    Returns
    -------
    list of FlightFrame

    Raises
    ------
    MapError
        When the maps cannot hold the flight.
    """
    gen = np.random.default_rng(rng)
    fp = np.concatenate([footprint(camera, heading_deg=float(h)) for h in range(0, 360, 30)])
    reach = float(np.max(np.hypot(fp[:, 0], fp[:, 1]))) * (1.0 + plan.height_change) + 3 * plan.wobble_deg * \
        camera.height_m * math.pi / 180
    (x0, x1), (y0, y1) = view_map.bounds
    if also_on is not None:
        (a0, a1), (b0, b1) = also_on.bounds
        x0, x1, y0, y1 = max(x0, a0), min(x1, a1), max(y0, b0), min(y1, b1)
    region = np.array([[x0 + reach, x1 - reach], [y0 + reach, y1 - reach]])
    wa = gen.uniform(-math.pi, math.pi)
    wind = plan.wind_mps * np.array([math.cos(wa), math.sin(wa)])
    poses = flight_path(plan, region, wind=wind, rng=gen)
    if max_frames is not None:
        poses = poses[:max_frames]
    phase, period = gen.uniform(0, 2 * math.pi), gen.uniform(0.5, 1.0) * len(poses)
    bias = 1.0 + gen.uniform(-plan.odometry_bias, plan.odometry_bias)
    tilt0, roll0 = camera.attitude_deg
    frames: list[FlightFrame] = []
    for k, (x, y, h) in enumerate(poses):
        height = camera.height_m * (1.0 + plan.height_change * math.sin(phase + 2 * math.pi * k / period))
        true = camera.with_(height_m=height).with_attitude(
            min(tilt0 + float(gen.normal(0, plan.wobble_deg)), 90.0), roll0 + float(gen.normal(0, plan.wobble_deg)))
        odo = None
        if k > 0:
            px, py, ph = poses[k - 1]
            a = math.radians(ph)
            dx, dy = x - px, y - py
            fwd, left = dx * math.cos(a) + dy * math.sin(a), -dx * math.sin(a) + dy * math.cos(a)
            dist = math.hypot(fwd, left)
            m0, mf, mdeg = plan.odometry_noise
            sig = m0 + mf * dist
            odo = (float(bias * fwd + gen.normal(0, sig)), float(bias * left + gen.normal(0, sig)),
                   float(wrap_deg(h - ph) + gen.normal(0, mdeg)))
        pts = footprint(true, heading_deg=float(h)) + [x, y]
        if not _on_data(view_map, pts) or (also_on is not None and not _on_data(also_on, pts)):
            raise MapError(f"frame {k} of the flight leaves the map's data at ({x:.0f}, {y:.0f})")
        img = render_view(view_map, true, x=float(x), y=float(y), heading_deg=float(h))
        if jitter is not None:
            img = jitter(img, gen)
        frames.append(FlightFrame(img, float(x), float(y), float(wrap_deg(h)), true, odo,
                                  float(wrap_deg(h + gen.normal(0, plan.compass_sigma_deg))), k * plan.frame_s))
    return frames
