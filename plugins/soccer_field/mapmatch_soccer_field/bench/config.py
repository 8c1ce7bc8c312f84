"""What one bench run does: :class:`BenchConfig`, the command line that fills it, the
command that reproduces a run and the settings block of its report."""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mapmatch.bench.arguments import BenchArgumentParser, non_negative_int, output_dir, positive_int
from mapmatch.bench.metrics import SUCCESS_DEG, SUCCESS_M
from mapmatch.cli.common import tracker_args

from mapmatch.geometry import Camera

from ..sim.match import MatchScenario
from ..sim.profiles import PROFILES, camera_profile

__all__ = ["SUMMARY", "BenchConfig", "config_from_args", "command_line"]

# the first line of the bench's help
SUMMARY = "``mapmatch bench --plugin soccer_field``: the paper's Tables 1–2 on a simulated match."


@dataclass(frozen=True)
class BenchConfig:
    """What one bench run does (the parsed command line).

    Attributes
    ----------
    frames : int
        Frames of the match.
    seed : int
        Seed of everything (match, rendering, optimisers).
    preset : str
        Locator preset (``"default"`` or ``"paper"``).
    optimisers : tuple of str
        Optimisers run on the same frames (``("pso",)``, ``("exhaustive",)`` or both).
    workers : int
        Worker processes.
    out : Path
        Report folder.
    track : bool
        Sequence mode (needs ``mapmatch.tracking``).
    kidnaps : int
        Teleports of the robot during the match.
    placement : {"view", "anywhere"}
        Where the robot starts and where a kidnap puts it: ``"view"``, a uniform pose
        redrawn until the oracle locates the robot from the view there (nominal camera,
        no other robots; :func:`view_check`), as a referee puts a robot down facing the
        field; ``"anywhere"``, any uniform pose (also facing out of the field, where no
        view locates the robot until it turns back).
    field : str
        Field model name.
    imu_deg : float or None
        Each frame, the tracker (sequence mode) or the locator (single frames) gets an
        attitude reading (an IMU's with the head's joints, :mod:`.imu`) off the true tilt
        and roll by about this 1-σ (degrees): a constant bias and white noise of
        ``imu_deg / √2`` each. None: no reading (the attitude comes from the lines).
    integrity : bool
        The integrity run (:mod:`.integrity`) instead.
    compass : bool
        Single frames: locate with the compass prior (False: ``heading_deg=None``; a frame
        counts when the truth is among the answer's hypotheses, its twin included).
    profile : str
        The camera profile (:data:`~mapmatch_soccer_field.sim.profiles.PROFILES`): the camera
        and how it sways.
    realism : bool
        Add the renderer's sunlight, hard shadows and more balls
        (:meth:`~mapmatch_soccer_field.sim.match.MatchScenario.realistic`).
    tilt_deg : float or None
        The profile's camera at this nominal tilt instead (negative: looking up).
    told_sigma : (float, float) or None
        With ``integrity``: the locators' camera.json states its tilt and roll σ (degrees)
        and its height σ (a fraction of the height). None: the camera is told exact.
    tracker_options : tuple of (str, value)
        With ``track``: :class:`~mapmatch.tracking.TrackerConfig` options by their flat names,
        over the plugin's (``-T`` and ``--tracker-config``).
    """

    frames: int = 2000
    seed: int = 0
    preset: str = "default"
    optimisers: tuple[str, ...] = ("pso",)
    workers: int = 1
    out: Path = Path("bench-out")
    track: bool = False
    kidnaps: int = 0
    placement: str = "view"
    field: str = "spl"
    imu_deg: float | None = None
    integrity: bool = False
    compass: bool = True
    profile: str = "default"
    realism: bool = False

    tilt_deg: float | None = None
    told_sigma: tuple[float, float] | None = None
    tracker_options: tuple[tuple[str, Any], ...] = ()

    def scenario(self) -> MatchScenario:
        """The match scenario of this run (the profile's sway; with ``realism``, the hall's)."""
        p = camera_profile(self.profile)
        knobs = {"kidnaps": self.kidnaps, "tilt_sigma_deg": p.tilt_sigma_deg, "roll_sigma_deg": p.roll_sigma_deg,
                 "height_sigma_m": p.height_sigma_m}
        return MatchScenario.realistic(**knobs) if self.realism else MatchScenario(**knobs)

    def camera(self) -> Camera:
        """The run's nominal camera: the profile's, at ``tilt_deg`` when given."""
        return camera_profile(self.profile).nominal(tilt_deg=self.tilt_deg)


def _parser() -> argparse.ArgumentParser:
    ap = BenchArgumentParser(prog="mapmatch bench --plugin soccer_field",
                             description=SUMMARY)
    ap.add_argument("--frames", type=positive_int, default=2000, help="frames of the match (default 2000)")
    ap.add_argument("--seed", type=non_negative_int, default=0, help="seed of the match and the optimisers (default 0)")
    ap.add_argument("--preset", choices=("default", "paper"), default="default", help="locator preset")
    ap.add_argument("--optimiser", choices=("pso", "exhaustive", "both"), default="pso",
                    help="optimiser(s); 'both' runs them on the same frames (default pso)")
    ap.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", type=output_dir, default=Path("bench-out"), help="report folder (default ./bench-out)")
    ap.add_argument("--track", action="store_true", help="sequence mode: track with odometry and kidnaps")
    ap.add_argument("--kidnaps", type=non_negative_int, default=None,
                    help="teleports of the robot (default: 0, or 3 with --track)")
    ap.add_argument("--placement", choices=("view", "anywhere"), default=None,
                    help="with --track: where the robot starts and kidnaps put it: where its view alone "
                         "locates it (default, view), or anywhere")
    ap.add_argument("--field", choices=("spl", "kidsize"), default="spl", help="field model (default spl)")
    ap.add_argument("--integrity", action="store_true",
                    help="the ways an answer goes wrong: cameras not as told, the wrong field, images of something "
                         "else, views off the field, tracking without or with bad odometry (--frames split over them)")
    ap.add_argument("--told-sigma", type=float, nargs=2, default=None, metavar=("DEG", "FRACTION"),
                    help="with --integrity: the camera.json the locators are given states tilt and roll 1-sigma "
                         "DEG and height 1-sigma FRACTION of its height (default: told exact)")
    ap.add_argument("--imu", type=float, default=None, metavar="DEG",
                    help="give the tracker (--track) or the locator the camera's tilt and roll each frame, "
                         "DEG 1-sigma off (half bias, half noise), as a robot's IMU and joint angles give it; "
                         "default: none")
    ap.add_argument("--camera-profile", choices=tuple(PROFILES), default="default",
                    help="the robot's camera: " + "; ".join(f"{k}: {p.summary}" for k, p in PROFILES.items()))
    ap.add_argument("--tilt-deg", type=float, default=None,
                    help="the profile's camera at this nominal tilt (degrees; negative looks up)")
    ap.add_argument("--realism", action="store_true",
                    help="a hall with windows: sunlight patches and hard shadows on the carpet, more balls")
    ap.add_argument("--no-compass", action="store_true",
                    help="single frames: locate without a compass (heading_deg=None); success up to the field's "
                         "symmetry, the twin among the hypotheses")
    tracker_args(ap)
    r = ap.add_argument_group("real images (--real)")
    r.add_argument("--real", type=Path, metavar="DIR",
                   help="instead of the simulated match: the real NAO images of robocup_dnt2013 in DIR (calibrate, "
                        "locate the static images, track the walks)")
    r.add_argument("--camera", type=Path, metavar="CAMERA.json",
                   help="with --real: the mount to use instead of calibrating one")
    r.add_argument("--calibration-images", metavar="N,N,...",
                   help="with --real: the static images to calibrate on (default: the bench's eight)")
    r.add_argument("--option", "-O", action="append", default=[], metavar="KEY=VALUE",
                   help="with --real: a locator option (repeatable; VALUE parsed as JSON when it can be), as "
                        "`mapmatch locate -O` takes it")
    r.add_argument("--frame-s", type=float, default=1.0, metavar="S",
                   help="with --real: the time between the walks' frames, seconds (the tracker's frame_s; the "
                        "walks' frames lie 20 cm apart, about a second of a NAO's walk; default 1.0)")
    return ap


def config_from_args(args: argparse.Namespace) -> BenchConfig:
    """The :class:`BenchConfig` of parsed arguments."""
    opts = ("pso", "exhaustive") if args.optimiser == "both" else (args.optimiser,)
    kidnaps = args.kidnaps if args.kidnaps is not None else (3 if args.track else 0)
    return BenchConfig(frames=args.frames, seed=args.seed, preset=args.preset, optimisers=opts,
                       workers=args.workers, out=args.out, track=args.track, kidnaps=kidnaps,
                       placement=args.placement or "view", field=args.field, imu_deg=args.imu,
                       integrity=args.integrity, compass=not args.no_compass, profile=args.camera_profile,
                       realism=args.realism, tilt_deg=args.tilt_deg,
                       told_sigma=None if args.told_sigma is None else tuple(args.told_sigma))


def command_line(cfg: BenchConfig) -> str:
    """The command that reproduces this run."""
    opt = "both" if len(cfg.optimisers) > 1 else cfg.optimisers[0]
    s = (f"mapmatch bench --plugin soccer_field --frames {cfg.frames} --seed {cfg.seed} --preset {cfg.preset} "
         f"--optimiser {opt} --workers {cfg.workers} --out {cfg.out}")
    if cfg.field != "spl":
        s += f" --field {cfg.field}"
    if cfg.track:
        s += " --track"
    if cfg.kidnaps != (3 if cfg.track else 0):
        s += f" --kidnaps {cfg.kidnaps}"
    if cfg.track and cfg.placement != "view":
        s += f" --placement {cfg.placement}"
    if cfg.imu_deg is not None:
        s += f" --imu {cfg.imu_deg:g}"
    if not cfg.compass:
        s += " --no-compass"
    if cfg.profile != "default":
        s += f" --camera-profile {cfg.profile}"
    if cfg.tilt_deg is not None:
        s += f" --tilt-deg {cfg.tilt_deg:g}"
    if cfg.realism:
        s += " --realism"
    return s + tracker_flags(dict(cfg.tracker_options))


def tracker_flags(options: dict[str, Any]) -> str:
    """The ``-T KEY=VALUE`` flags of tracker ``options`` (values as JSON), each after a space."""
    return "".join(f" -T {k}={json.dumps(list(v) if isinstance(v, tuple) else v, separators=(',', ':'))}"
                   for k, v in options.items())


def _settings(cfg: BenchConfig, wall_s: float, n: int) -> dict[str, Any]:
    return {"frames": n, "seed": cfg.seed, "preset": cfg.preset, "optimisers": list(cfg.optimisers),
            "workers": cfg.workers, "field": cfg.field, "track": cfg.track, "kidnaps": cfg.kidnaps,
            "placement": cfg.placement, "imu_deg": cfg.imu_deg, "compass": cfg.compass,
            "camera_profile": cfg.profile, "camera": cfg.camera().to_dict(), "realism": cfg.realism,
            "tracker_options": dict(cfg.tracker_options),
            "success": f"position error <= {SUCCESS_M * 100:g} cm and heading error <= {SUCCESS_DEG:g} deg",
            "wall_s": wall_s, "date": _dt.datetime.now().isoformat(timespec="seconds"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
            "python": platform.python_version(), "command": command_line(cfg), "scenario": cfg.scenario().knobs()}
