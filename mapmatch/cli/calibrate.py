"""``mapmatch calibrate``: fit camera.json to images taken at known poses.

The images' feature pixels (the plugin's extractor: what the locator sees) are fitted to the
map's lines, clicked landmarks (``--landmarks``) to their known positions, or both
(:func:`mapmatch.calibration.calibrate_camera`). The fitted camera is written as camera.json,
with the focal length's 1-σ as ``focal_sigma_px`` (the locator carries it into every
answer's covariance); the report (each parameter with its 1-σ, the residuals, each view's
pose correction) goes to stdout.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from ..calibration import (PARAMETERS, CalibrationSettings, calibrate, head_angles, matched_landmarks, read_landmarks,
                           read_views)
from ..errors import MapmatchError
from ..geometry import load_camera
from ..imageio import read_image
from ..io.frames import frame_readings
from ..plugins import make_registry
from .common import finite, plugin_args, plugin_options

__all__ = ["add_parser", "cmd_calibrate"]


def add_parser(sub: Any) -> None:
    """Add ``calibrate`` and its options to the subcommands."""
    p = sub.add_parser("calibrate", help="fit camera.json (height, tilt, roll, focal, distortion) to images at "
                                         "known poses")
    plugin_args(p)
    p.add_argument("--views", metavar="FILE.csv|FILE.jsonl",
                   help="the images and their poses: columns image, x, y, heading_deg (optionally head_pitch_deg, "
                        "head_yaw_deg); image paths relative to the file")
    p.add_argument("--view", nargs=4, action="append", default=[], metavar=("IMAGE", "X", "Y", "HEADING"),
                   help="one image and its pose (metres, degrees CCW from +x); repeatable")
    p.add_argument("--landmarks", metavar="FILE.csv|FILE.jsonl",
                   help="clicked landmarks: columns image, u, v, x, y[, z] (pixels; metres in the map frame)")
    p.add_argument("--frame-data", metavar="FILE.jsonl",
                   help="line i: view i's head angles as {\"head_deg\": [pitch, yaw]} (degrees; pitch positive "
                        "down, yaw positive left): the fitted camera is then the mount, the camera at head angles 0")
    p.add_argument("--no-lines", action="store_true", help="fit the landmarks only, not the images' lines")
    p.add_argument("--free", default=",".join(("height_m", "tilt_deg", "roll_deg", "focal_px")),
                   help="parameters fitted, comma-separated, of: " + ", ".join(PARAMETERS) +
                        " (default height_m,tilt_deg,roll_deg,focal_px)")
    p.add_argument("--distortion", action="store_true", help="also fit the radial distortion k1, k2")
    p.add_argument("--pose-sigma-m", type=float, default=0.05,
                   help="1-sigma of each view's true position about its stated one, metres (default 0.05; 0: exact)")
    p.add_argument("--pose-sigma-deg", type=float, default=2.0,
                   help="1-sigma of each view's true heading, degrees (default 2; 0: exact)")
    p.add_argument("-o", "--output", required=True, metavar="CAMERA.json",
                   help="where to write the fitted camera (with its focal length's 1-sigma, focal_sigma_px)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=cmd_calibrate)


def _views(args: argparse.Namespace) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = read_views(args.views) if args.views else []
    for img, x, y, h in args.view:
        try:
            pose = [float(v) for v in (x, y, h)]
        except ValueError:
            raise MapmatchError(f"--view {img} {x} {y} {h}: X, Y and HEADING must be numbers") from None
        for name, v in zip(("X", "Y", "HEADING"), pose):
            finite(f"--view {name}", v)
        rows.append({"image": Path(img), "x": pose[0], "y": pose[1], "heading_deg": pose[2], "head_deg": None})
    if not rows:
        raise MapmatchError("give the images and their poses: --views FILE or --view IMAGE X Y HEADING")
    if args.frame_data:
        try:
            lines = Path(args.frame_data).read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise MapmatchError(f"cannot read --frame-data {args.frame_data!r}: {exc}") from None
        for i, row in enumerate(rows):
            data = frame_readings(lines[i] if i < len(lines) else None, i, args.frame_data)
            if data.get("head_deg") is not None:
                row["head_deg"] = head_angles(data["head_deg"], where=f"--frame-data line {i + 1}")
    return rows


def _settings(args: argparse.Namespace) -> CalibrationSettings:
    free = tuple(p.strip() for p in args.free.split(",") if p.strip())
    if args.distortion:
        free += tuple(k for k in ("k1", "k2") if k not in free)
    for name in ("pose_sigma_m", "pose_sigma_deg"):
        finite("--" + name.replace("_", "-"), getattr(args, name))
    return CalibrationSettings(free=free, pose_sigma_m=args.pose_sigma_m, pose_sigma_deg=args.pose_sigma_deg)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``mapmatch calibrate``."""
    if args.camera is None:
        raise MapmatchError("--camera GUESS.json is required: the image size and a first guess of the camera")
    out = Path(args.output)
    if not out.parent.is_dir():
        raise MapmatchError(f"cannot write {out}: {out.parent} is not a directory")
    settings = _settings(args)
    rows = _views(args)
    marks = read_landmarks(args.landmarks) if args.landmarks else {}
    lines = not args.no_lines
    images = [read_image(r["image"]) if lines or matched_landmarks(marks, r["image"]) else None for r in rows]
    keep = [i for i, img in enumerate(images) if img is not None]
    if not keep:
        raise MapmatchError("--no-lines: no view has landmarks (--landmarks) to fit")
    res = calibrate(args.plugin, camera=load_camera(args.camera), images=[images[i] for i in keep],
                    poses=[(rows[i]["x"], rows[i]["y"], rows[i]["heading_deg"]) for i in keep],
                    head_deg=[rows[i]["head_deg"] for i in keep] if any(r["head_deg"] for r in rows) else None,
                    landmarks=[matched_landmarks(marks, rows[i]["image"]) for i in keep], lines=lines,
                    settings=settings, registry=make_registry(), **plugin_options(args))
    for v, i in zip(res.views, keep):
        v["source"] = str(rows[i]["image"])
    out.write_text(json.dumps(res.camera.to_dict(), indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(res.to_dict()))
    else:
        _print_report(res)
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _print_report(res: Any) -> None:
    print(f"{'parameter':<10} {'value':>11} {'1-sigma':>9}  ({res.uncertainty})")
    for name, value in res.values.items():
        unit = PARAMETERS[name][0]
        print(f"{name:<10} {value:>11.4f} {res.sigma[name]:>9.4f}  {unit}")
    if not math.isnan(res.line_median_m):
        print(f"lines: median {100 * res.line_median_m:.1f} cm, rms {100 * res.line_rms_m:.1f} cm from the map's "
              f"lines ({100 * res.line_inliers:.0f} % of the points within 3 scales)")
    if not math.isnan(res.landmark_rms_px):
        print(f"landmarks: rms {res.landmark_rms_px:.2f} px")
    for v in res.views:
        corr = (f"pose moved {100 * math.hypot(v['dx_m'], v['dy_m']):.1f} cm, {v['dheading_deg']:+.1f} deg"
                if "dx_m" in v else "pose held")
        line = f", lines {100 * v['line_median_m']:.1f} cm (median of {v['points']})" if "points" in v else ""
        lm = f", landmarks {v['landmark_rms_px']:.1f} px" if "landmark_rms_px" in v else ""
        print(f"  {v['source']}: {corr}{line}{lm}")
