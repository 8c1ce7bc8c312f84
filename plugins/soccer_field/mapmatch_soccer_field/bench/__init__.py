"""``mapmatch bench --plugin soccer_field``: the paper's Tables 1–2 on a simulated match.

A humanoid walks a simulated match (:mod:`mapmatch_soccer_field.sim.match`) at 12.5 fps;
every frame is rendered with that frame's trouble (other robots, ball, worn lines,
lighting, noise, motion blur, unannounced camera tilt/roll/height jitter;
:mod:`mapmatch_soccer_field.sim.jittered_camera`) and located from scratch with a compass
prior of σ ≈ 15°. An oracle (exact visible line points, exact heading, exhaustive search;
:mod:`.oracle`) marks the frames that one image can locate at all. The report (Markdown +
JSON + PNG figures; :mod:`.report`) puts the result beside the paper's numbers.

With ``--track`` the match runs as one sequence through ``mapmatch.tracking.Tracker``
with noisy odometry and kidnaps (:mod:`.track`); the robot starts, and a kidnap puts it,
where its view alone locates it (``--placement view``, the default) or anywhere on the
field (``--placement anywhere``).

The parts: :mod:`.config` (what a run does, and its command line), :mod:`.oracle`,
:mod:`.frames` (render, judge and locate one frame), :mod:`.single` (independent frames
and their summary), :mod:`.track` (sequence mode) and :mod:`.report`.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

from mapmatch.bench.arguments import parse_or_exit_code
from mapmatch.errors import MapmatchError
from mapmatch.sensors import attitude_reading

from .config import _parser, config_from_args
from .single import run
from .track import run_track

__all__ = ["main"]


def main(argv: Sequence[str]) -> int:
    """Run the soccer-field bench; returns the exit status (2 on bad arguments)."""
    parsed = parse_or_exit_code(_parser(), argv)
    if isinstance(parsed, int):
        return parsed
    if parsed.real is not None:
        return _real(parsed)
    if parsed.camera is not None or parsed.calibration_images is not None:
        print("mapmatch bench: error: --camera and --calibration-images need --real", file=sys.stderr)
        return 2
    cfg = config_from_args(parsed)
    try:
        tracker = _tracker_options(parsed)
    except MapmatchError as exc:
        print(f"mapmatch bench: error: {exc}", file=sys.stderr)
        return 2
    if tracker and cfg.integrity:
        print("mapmatch bench: error: -T / --tracker-config apply to --track and --real, not --integrity "
              "(its groups set their own trackers)", file=sys.stderr)
        return 2
    cfg = replace(cfg, tracker_options=tuple(tracker.items()))
    if parsed.placement is not None and not cfg.track:
        print("mapmatch bench: error: --placement needs --track (single frames are placed one by one)",
              file=sys.stderr)
        return 2
    if cfg.told_sigma is not None:
        if not cfg.integrity:
            print("mapmatch bench: error: --told-sigma needs --integrity", file=sys.stderr)
            return 2
        from .integrity import told_camera

        try:
            told_camera(cfg.told_sigma)
        except MapmatchError as exc:
            print(f"mapmatch bench: error: --told-sigma: {exc}", file=sys.stderr)
            return 2
    if cfg.imu_deg is not None:
        if cfg.integrity:
            print("mapmatch bench: error: --imu does not apply to --integrity (its groups set their own sensors)",
                  file=sys.stderr)
            return 2
        try:
            attitude_reading((0.0, 0.0), cfg.imu_deg)  # the σ the locator is told
        except MapmatchError as exc:
            print(f"mapmatch bench: error: --imu: {exc}", file=sys.stderr)
            return 2
    if cfg.track:
        try:
            from mapmatch.tracking import Tracker  # noqa: F401  (written by another module's owner)
        except ImportError:
            print("mapmatch bench: error: tracking is not available (mapmatch.tracking is missing)",
                  file=sys.stderr)
            return 2
    try:
        if cfg.integrity:
            from .integrity import run_integrity

            report = run_integrity(cfg)
        else:
            report = run_track(cfg) if cfg.track else run(cfg)
    except MapmatchError as exc:
        print(f"mapmatch bench: error: {exc}", file=sys.stderr)
        return 2
    print(report["markdown_path"])
    return 0


def _real(parsed) -> int:
    """``--real DIR``: the real images' bench (:mod:`.real`)."""
    from mapmatch.cli.common import parse_key_values

    from .real import CALIBRATION_IMAGES, RealConfig, run_real

    names = CALIBRATION_IMAGES if parsed.calibration_images is None else tuple(
        n.strip() for n in parsed.calibration_images.split(",") if n.strip())
    out = parsed.out if parsed.out != Path("bench-out") else Path("bench-real")
    try:
        tracker = _tracker_options(parsed, tracked=True)  # the walks are tracked without --track
        cfg = RealConfig(root=parsed.real, out=out, camera=parsed.camera, calibration=names, seed=parsed.seed,
                         options=parse_key_values(parsed.option, flag="-O"), frame_s=parsed.frame_s,
                         tracker_options=tracker)
        report = run_real(cfg)
    except MapmatchError as exc:
        print(f"mapmatch bench: error: {exc}", file=sys.stderr)
        return 2
    print(report["markdown_path"])
    return 0


def _tracker_options(parsed: argparse.Namespace, *, tracked: bool | None = None) -> dict[str, Any]:
    """``-T`` and ``--tracker-config`` (:func:`mapmatch.cli.common.tracker_options`), checked
    against :class:`~mapmatch.tracking.TrackerConfig` before any frame is rendered (a bad name
    or value is one clear error)."""
    from mapmatch.cli.common import tracker_options

    options = tracker_options(parsed, tracked=tracked)
    if options:
        from mapmatch.tracking import TrackerConfig

        TrackerConfig().with_values(**options)
    return options
