"""A simulated RoboCup match for the bench: where the robot is, and what troubles each frame.

:func:`simulate_match` walks a humanoid (and the other robots) over the field at the
camera's frame rate and returns one :class:`MatchFrame` per frame: the true pose, the
compass prior, the camera's unannounced attitude, the lighting, blur and noise of that
frame, the other robots, the (noisy) odometry since the previous frame and any event
(a fall, a kidnap). Every knob is a field of :class:`MatchScenario`, documented in
``docs/benchmarks.md``. Everything is drawn from one ``rng``: same seed, same match.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera

from ..field import FieldModel
from .scene import Scene

__all__ = ["MatchScenario", "MatchFrame", "simulate_match"]


@dataclass(frozen=True)
class MatchScenario:
    """Every knob of the simulated match (defaults: the bench's default scenario).

    Motion (humanoid walking; the body carries the camera, no head pan)
        ``fps`` frame rate (the paper: 12.5); ``walk_speed_mps`` range of walking speeds;
        ``accel_mps2`` how fast the walk speed changes; ``walk_turn_dps`` largest turn rate
        while walking; ``turn_rate_dps`` range of turn-in-place rates; ``turn_deg`` range of
        turn-in-place angles; ``stop_s`` range of standing times; ``p_walk, p_turn, p_stop``
        how the next behaviour is chosen; ``walk_margin_m`` how far outside the outer lines
        robots walk; ``keepout_m`` distance kept from the carpet's edge.
    Falls
        ``falls_per_min`` rate of falls; a fall turns the robot by up to ``fall_turn_deg``
        and shifts it by up to ``fall_shift_m``; the ``fall_down_s`` spent lying and getting
        up produce no frames (the camera sees the sky; nobody localises then).
    Other robots and the ball
        ``other_robots`` robots walking with the same model (drawn when in view); a ball
        at a random spot on the field in every frame (``ball``).
    Venue and light
        ``line_wear`` share of paint missing in worn patches; ``carpet_texture``;
        lighting segments change every ``lighting_change_s`` on average (exponential):
        each draws a gain in ``brightness``, a gradient in ``illumination_gradient`` and
        a sensor noise σ in ``noise_sigma`` (8-bit levels); a per-frame flicker of
        ``flicker`` (relative σ); ``vignetting``; ``white_balance`` (σ of channel gains).
    Motion blur
        ``exposure_s``: blur length = fx · |turn rate| · exposure (pixels), plus a walking
        shake of ``shake_blur_px`` (half-normal σ) while the robot moves.
    Camera jitter (not told to the locator)
        ``tilt_sigma_deg``, ``roll_sigma_deg``, ``height_sigma_m``: stationary σ of an
        AR(1) wobble with correlation time ``attitude_tau_s``, clipped at 3 σ.
    Compass
        ``compass_sigma_deg`` stationary σ of an AR(1) compass error with correlation time
        ``compass_tau_s`` (the paper: a compass good to about 15°).
    Odometry (sequence mode)
        walked distance scaled by a per-match factor within ``odo_bias`` and per-frame
        ``odo_scale_sigma``, plus ``odo_trans_sigma_m`` per axis; turns scaled by
        ``1 + N(0, odo_rot_scale_sigma)`` plus ``odo_rot_sigma_deg``. Falls and kidnaps are
        not in the odometry.
    Kidnaps
        ``kidnaps`` teleports of the robot to a uniform random pose, spread over the match
        (:func:`simulate_match`'s ``place_check`` may ask for a pose it can see from, as
        it may for the start).
    Realism (off by default; the bench's ``--realism``)
        ``sun_patches`` windows' worth of sunlight and ``hard_shadows`` sharp shadows on the
        carpet (:mod:`.light`, fixed in the venue), ``extra_balls`` more balls on the field.
    Rendering
        ``supersample`` anti-aliasing factor; ``world_seed`` the venue (carpet, wear, walls).
    """

    fps: float = 12.5
    walk_speed_mps: tuple[float, float] = (0.1, 0.3)
    accel_mps2: float = 0.3
    walk_turn_dps: float = 40.0
    turn_rate_dps: tuple[float, float] = (30.0, 60.0)
    turn_deg: tuple[float, float] = (45.0, 180.0)
    stop_s: tuple[float, float] = (0.5, 4.0)
    p_walk: float = 0.6
    p_turn: float = 0.2
    p_stop: float = 0.2
    walk_margin_m: float = 0.35
    keepout_m: float = 0.2
    falls_per_min: float = 0.4
    fall_turn_deg: float = 90.0
    fall_shift_m: float = 0.25
    fall_down_s: tuple[float, float] = (4.0, 8.0)
    other_robots: int = 7
    ball: bool = True
    line_wear: float = 0.25
    carpet_texture: float = 0.08
    lighting_change_s: float = 45.0
    brightness: tuple[float, float] = (0.7, 1.3)
    illumination_gradient: tuple[float, float] = (0.05, 0.35)
    noise_sigma: tuple[float, float] = (1.5, 5.0)
    flicker: float = 0.02
    vignetting: float = 0.15
    white_balance: float = 0.03
    exposure_s: float = 0.012
    shake_blur_px: float = 0.6
    tilt_sigma_deg: float = 1.0
    roll_sigma_deg: float = 1.0
    height_sigma_m: float = 0.01
    attitude_tau_s: float = 0.4
    compass_sigma_deg: float = 15.0
    compass_tau_s: float = 2.0
    odo_bias: tuple[float, float] = (0.9, 1.1)
    odo_scale_sigma: float = 0.1
    odo_trans_sigma_m: float = 0.003
    odo_rot_scale_sigma: float = 0.1
    odo_rot_sigma_deg: float = 0.5
    kidnaps: int = 0
    sun_patches: int = 0
    hard_shadows: int = 0
    extra_balls: int = 0
    supersample: int = 2
    world_seed: int = 0

    @classmethod
    def realistic(cls, **knobs: Any) -> "MatchScenario":
        """The bench's ``--realism``: a hall with windows (five sun patches, six hard shadows)
        and two more balls on the field; ``knobs`` over them."""
        return cls(**{"sun_patches": 5, "hard_shadows": 6, "extra_balls": 2, **knobs})

    def knobs(self) -> dict[str, Any]:
        """All knobs as a JSON-ready mapping."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class MatchFrame:
    """One frame of the match: the truth, what the robot is told, and the frame's trouble.

    Attributes
    ----------
    index : int
        Frame number.
    t_s : float
        Match time, seconds (jumps over the time spent lying after a fall).
    x, y, heading_deg : float
        True camera pose (field frame, metres, degrees in (−180, 180]).
    prior_deg : float
        Compass reading given to the locator, degrees.
    tilt_deg, roll_deg, height_m : float
        The camera's actual attitude and height (the locator assumes the nominal ones).
    turn_dps : float
        True turn rate, degrees per second.
    motion : str
        ``"walk"``, ``"turn"`` or ``"stop"``.
    event : str
        ``""``, ``"fall"`` (first frame after getting up) or ``"kidnap"``.
    odometry : (float, float, float) or None
        Noisy motion since the previous frame in the previous robot frame:
        ``(dx forward m, dy left m, dθ degrees)``; None on the first frame.
    scene : dict
        Keyword arguments of :class:`~mapmatch_soccer_field.sim.scene.Scene` for this frame.
    obstacles : tuple of (x, y, yaw_deg)
        The other robots.
    render_seed, locate_seed : int
        Seeds of the frame's rendering and of the locator's optimiser.
    """

    index: int
    t_s: float
    x: float
    y: float
    heading_deg: float
    prior_deg: float
    tilt_deg: float
    roll_deg: float
    height_m: float
    turn_dps: float
    motion: str
    event: str
    odometry: tuple[float, float, float] | None
    scene: dict[str, Any] = field(default_factory=dict)
    obstacles: tuple[tuple[float, float, float], ...] = ()
    render_seed: int = 0
    locate_seed: int = 0

    def make_scene(self) -> Scene:
        """The frame's :class:`Scene`."""
        return Scene(**self.scene)


def _wrap(a: float) -> float:
    return -((-a + 180.0) % 360.0 - 180.0)


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v  # np.clip costs microseconds per scalar


class _Walker:
    """A humanoid's behaviour: walk to a target, turn in place, or stand; body-frame motion."""

    def __init__(self, sc: MatchScenario, area: np.ndarray, clamp: np.ndarray, rng: np.random.Generator) -> None:
        self.sc, self.area, self.rng = sc, area, rng
        self.clamp = tuple(tuple(float(v) for v in r) for r in clamp)
        self.x, self.y = (float(rng.uniform(*area[0])), float(rng.uniform(*area[1])))
        self.yaw = float(rng.uniform(-180, 180))
        self.speed = 0.0
        self._choose()

    def _choose(self) -> None:
        sc, r = self.sc, self.rng
        u = r.random() * (sc.p_walk + sc.p_turn + sc.p_stop)
        self.mode = "walk" if u < sc.p_walk else "turn" if u < sc.p_walk + sc.p_turn else "stop"
        self.left = 40.0  # a walk gives up after this long (a robot re-plans)
        if self.mode == "walk":
            self.target = (float(r.uniform(*self.area[0])), float(r.uniform(*self.area[1])))
            self.vmax = float(r.uniform(*sc.walk_speed_mps))
        elif self.mode == "turn":
            self.turn_left = float(r.uniform(*sc.turn_deg)) * (1 if r.random() < 0.5 else -1)
            self.rate = float(r.uniform(*sc.turn_rate_dps))
        else:
            self.left = float(r.uniform(*sc.stop_s))

    def stand(self, seconds: float) -> None:
        """Stand still for a while (after getting up)."""
        self.mode, self.left, self.speed = "stop", seconds, 0.0

    def step(self, dt: float) -> tuple[float, float, float]:
        """Advance ``dt`` seconds; returns the body-frame motion ``(dx m, dy m, dθ deg)``."""
        sc = self.sc
        w, v_goal = 0.0, 0.0
        self.left -= dt
        if self.mode == "walk":
            dx, dy = self.target[0] - self.x, self.target[1] - self.y
            err = _wrap(math.degrees(math.atan2(dy, dx)) - self.yaw)
            w = _clip(2.0 * err, -sc.walk_turn_dps, sc.walk_turn_dps)
            v_goal = self.vmax * max(0.0, math.cos(math.radians(err))) if abs(err) < 60 else 0.03
            if math.hypot(dx, dy) < 0.15 or self.left <= 0:
                self._choose()
        elif self.mode == "turn":
            w = math.copysign(min(self.rate, abs(self.turn_left) / dt), self.turn_left)
            self.turn_left -= w * dt
            if abs(self.turn_left) < 1e-6:
                self._choose()
        elif self.left <= 0:
            self._choose()
        dv = _clip(v_goal - self.speed, -sc.accel_mps2 * dt, sc.accel_mps2 * dt)
        self.speed += dv
        fwd = self.speed * dt
        c, s = math.cos(math.radians(self.yaw)), math.sin(math.radians(self.yaw))
        nx = _clip(self.x + c * fwd, *self.clamp[0])
        ny = _clip(self.y + s * fwd, *self.clamp[1])
        moved = (c * (nx - self.x) + s * (ny - self.y), -s * (nx - self.x) + c * (ny - self.y), w * dt)
        self.x, self.y, self.yaw = nx, ny, _wrap(self.yaw + w * dt)
        return moved


class _AR1:
    """A stationary AR(1) process of standard deviation ``sigma`` and correlation time ``tau``."""

    def __init__(self, sigma: float, tau: float, dt: float, rng: np.random.Generator, clip: float = np.inf) -> None:
        self.a = math.exp(-dt / tau) if tau > 0 else 0.0
        self.sigma, self.clip, self.rng = sigma, clip, rng
        self.value = float(rng.normal(0.0, sigma)) if sigma > 0 else 0.0

    def step(self) -> float:
        if self.sigma > 0:
            e = self.rng.normal(0.0, self.sigma * math.sqrt(1 - self.a * self.a))
            self.value = self.a * self.value + float(e)
        return _clip(self.value, -self.clip, self.clip)


def simulate_match(field_: FieldModel, camera: Camera, *, frames: int, scenario: MatchScenario | None = None,
                   rng: Any = None, place_check: Callable[[float, float, float], bool] | None = None,
                   place_draws: int = 100) -> list[MatchFrame]:
    """Simulate a match of ``frames`` frames.

    Parameters
    ----------
    field_ : FieldModel
        The field (its lines bound where robots walk; its carpet where they may be).
    camera : Camera
        The nominal camera (its height, tilt and fx set the jitter's centre and the blur).
    frames : int, keyword-only
        Number of frames.
    scenario : MatchScenario, optional, keyword-only
        The knobs (default: ``MatchScenario()``).
    rng : seed or Generator, keyword-only
        All randomness.
    place_check : callable or None, keyword-only
        ``place_check(x, y, heading_deg) -> bool``: whether the robot may start there, or
        a kidnap put it there (the bench's: the view alone locates it). A rejected pose is
        drawn again from a stream of its own, so a match whose start and kidnaps are all
        accepted at the first draw is the match without a check. None: every pose is
        accepted.
    place_draws : int, keyword-only
        Most poses drawn per placement; when all are rejected, the last one stands.

    Returns
    -------
    list of MatchFrame
        In time order; the robot is always on the carpet, at least ``keepout_m`` from its
        edge, and walks no faster than ``max(walk_speed_mps)``.
    """
    sc = scenario or MatchScenario()
    if frames < 0:
        raise MapmatchError(f"frames must be >= 0, got {frames}")
    gen = np.random.default_rng(rng)
    motion_rng, robots_rng, trouble_rng, odo_rng, seed_rng = gen.spawn(5)
    place_rng = gen.spawn(1)[0]  # spawned after the others: it leaves their streams as they were
    dt = 1.0 / sc.fps
    area = field_.bounds + np.array([[-1, 1], [-1, 1]]) * sc.walk_margin_m
    clamp = field_.carpet + np.array([[1, -1], [1, -1]]) * sc.keepout_m
    me = _Walker(sc, area, clamp, motion_rng)
    if place_check is not None and not place_check(me.x, me.y, me.yaw):
        # the walker's first choice (drawn after its pose) stays: only where it starts changes
        me.x, me.y, me.yaw = _placed(area, place_rng, place_rng, place_check, place_draws)
    others = [_Walker(sc, area, clamp, robots_rng) for _ in range(sc.other_robots)]
    tilt = _AR1(sc.tilt_sigma_deg, sc.attitude_tau_s, dt, trouble_rng, 3 * sc.tilt_sigma_deg)
    roll = _AR1(sc.roll_sigma_deg, sc.attitude_tau_s, dt, trouble_rng, 3 * sc.roll_sigma_deg)
    height = _AR1(sc.height_sigma_m, sc.attitude_tau_s, dt, trouble_rng, 3 * sc.height_sigma_m)
    compass = _AR1(sc.compass_sigma_deg, sc.compass_tau_s, dt, trouble_rng)
    light = _light(sc, trouble_rng)
    odo_bias = float(odo_rng.uniform(*sc.odo_bias))
    kidnap_at = _kidnap_frames(sc.kidnaps, frames, motion_rng)
    out: list[MatchFrame] = []
    t = 0.0
    for i in range(frames):
        event, moved = "", None
        if i > 0:
            moved = me.step(dt)
            for o in others:
                o.step(dt)
            t += dt
            if i in kidnap_at:
                event = "kidnap"
                me.x, me.y, me.yaw = _placed(area, motion_rng, place_rng, place_check, place_draws)
                me._choose()
            elif motion_rng.random() < sc.falls_per_min / 60.0 * dt:
                event = "fall"
                t += _fall(me, sc, clamp, motion_rng)
        if trouble_rng.random() < dt / sc.lighting_change_s:
            light = _light(sc, trouble_rng)
        turn = moved[2] / dt if moved is not None else 0.0
        out.append(MatchFrame(
            index=i, t_s=t, x=me.x, y=me.y, heading_deg=me.yaw,
            prior_deg=_wrap(me.yaw + compass.step()),
            tilt_deg=camera.tilt_deg + tilt.step(), roll_deg=camera.roll_deg + roll.step(),
            height_m=camera.height_m + height.step(),
            turn_dps=turn, motion=me.mode if me.speed > 0.02 or me.mode != "walk" else "stop", event=event,
            odometry=None if moved is None else _odometry(moved, sc, odo_bias, odo_rng),
            scene=_scene(sc, light, turn, me.speed, camera.fx, trouble_rng),
            obstacles=tuple((o.x, o.y, o.yaw) for o in others if math.hypot(o.x - me.x, o.y - me.y) > 0.5),
            render_seed=int(seed_rng.integers(2 ** 62)), locate_seed=int(seed_rng.integers(2 ** 62)),
        ))
    return out


def _kidnap_frames(k: int, frames: int, rng: np.random.Generator) -> set[int]:
    """``k`` frames spread over the match: one at a random place in each of ``k`` equal slices."""
    if k <= 0 or frames < 2:
        return set()
    edges = np.linspace(1, frames, k + 1)
    return {int(rng.uniform(a + 0.2 * (b - a), b - 0.2 * (b - a))) for a, b in zip(edges[:-1], edges[1:])}


def _placed(area: np.ndarray, first: np.random.Generator, again: np.random.Generator,
            check: Callable[[float, float, float], bool] | None, draws: int) -> tuple[float, float, float]:
    """Where the robot is put: a uniform pose in ``area`` (first drawn from ``first``,
    redrawn from ``again``) that ``check`` accepts, or the last of ``draws`` poses."""
    gen = first
    for _ in range(max(int(draws), 1)):
        pose = float(gen.uniform(*area[0])), float(gen.uniform(*area[1])), float(gen.uniform(-180, 180))
        if check is None or check(*pose):
            break
        gen = again
    return pose


def _fall(me: _Walker, sc: MatchScenario, clamp: np.ndarray, rng: np.random.Generator) -> float:
    """Knock the robot over: it gets up turned and shifted; returns the seconds lost."""
    a = rng.uniform(0, 2 * math.pi)
    d = rng.uniform(0, sc.fall_shift_m)
    me.x = float(np.clip(me.x + d * math.cos(a), *clamp[0]))
    me.y = float(np.clip(me.y + d * math.sin(a), *clamp[1]))
    me.yaw = _wrap(me.yaw + float(rng.uniform(-sc.fall_turn_deg, sc.fall_turn_deg)))
    me.stand(1.0)
    return float(rng.uniform(*sc.fall_down_s))


def _light(sc: MatchScenario, rng: np.random.Generator) -> dict[str, float]:
    return {"brightness": float(rng.uniform(*sc.brightness)),
            "illumination_gradient": float(rng.uniform(*sc.illumination_gradient)),
            "noise_sigma": float(rng.uniform(*sc.noise_sigma))}


def _scene(sc: MatchScenario, light: dict[str, float], turn_dps: float, speed: float, fx: float,
           rng: np.random.Generator) -> dict[str, Any]:
    blur = fx * math.radians(abs(turn_dps)) * sc.exposure_s
    if speed > 0.02:
        blur += abs(float(rng.normal(0.0, sc.shake_blur_px)))
    gain = light["brightness"] * (1 + sc.flicker * float(rng.standard_normal()))
    return {
        "carpet_texture": sc.carpet_texture, "noise_sigma": light["noise_sigma"],
        "brightness": float(np.clip(gain, 0.05, 10.0)), "illumination_gradient": light["illumination_gradient"],
        "vignetting": sc.vignetting, "white_balance": sc.white_balance, "robots": 0, "ball": sc.ball,
        "line_wear": sc.line_wear, "blur_px": float(min(blur, 100.0)), "supersample": sc.supersample,
        "world_seed": sc.world_seed, "sun_patches": sc.sun_patches, "hard_shadows": sc.hard_shadows,
        "extra_balls": sc.extra_balls,
    }


def _odometry(moved: tuple[float, float, float], sc: MatchScenario, bias: float,
              rng: np.random.Generator) -> tuple[float, float, float]:
    dx, dy, dth = moved
    k = bias * (1 + sc.odo_scale_sigma * float(rng.standard_normal()))
    return (k * dx + sc.odo_trans_sigma_m * float(rng.standard_normal()),
            k * dy + sc.odo_trans_sigma_m * float(rng.standard_normal()),
            dth * (1 + sc.odo_rot_scale_sigma * float(rng.standard_normal()))
            + sc.odo_rot_sigma_deg * float(rng.standard_normal()))
