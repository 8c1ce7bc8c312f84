"""``mapmatch locate``: one frame here; streams (``--images``, ``--bag``) in :mod:`.stream`."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from ..errors import MapmatchError, PluginError
from ..geometry import angle_diff_deg
from ..imageio import read_image
from ..io.frames import FRAME_KEYS
from ..io.mavlink import MESSAGES
from ..io.records import geojson_feature, json_line, result_record
from ..locator import Locator
from ..plugins import make_registry
from .common import (attitude_keywords, cli_cache, compass_prior, plugin_args, plugin_options, require_user_inputs,
                     tracker_args)

__all__ = ["add_parser", "cmd_locate"]


def add_parser(sub: Any) -> None:
    """Add ``locate`` and its options (one frame, streams, bags, MAVLink) to the subcommands."""
    p = sub.add_parser("locate", help="locate a camera image (or a stream of them) on a map")
    plugin_args(p)
    p.add_argument("--image", help="camera image; without it a built-in sample frame is rendered and located")
    p.add_argument("--heading-deg", type=float,
                   help="compass prior, degrees (--heading-convention: math, CCW from the map's +x, the default; "
                        "aviation, clockwise from north); without it every heading is searched (soccer: the "
                        "field's twins come back as equal hypotheses)")
    p.add_argument("--heading-convention", choices=("math", "aviation"), default="math",
                   help="how --heading-deg reads: math (CCW from +x/east, default) or aviation (clockwise from the "
                        "map's grid north, +y: a compass)")
    p.add_argument("--compass-deg", type=float,
                   help="compass prior clockwise from the map's grid north (aviation), instead of --heading-deg")
    p.add_argument("--no-compass", action="store_true",
                   help="no compass prior: every heading is searched (the same as giving no --heading-deg)")
    p.add_argument("--prior-from-exif", action="store_true",
                   help="with --image: the photo's own metadata (aerial: EXIF GPS, DJI gimbal yaw/pitch/roll, "
                        "relative altitude) as the prior window, heading prior and camera attitude/height; "
                        "--camera gives the intrinsics, explicit --heading-deg/--prior-* win")
    p.add_argument("--optimiser", default="pso", help="pso (default), exhaustive, ...")
    p.add_argument("--preset", help="plugin preset (soccer_field: default or paper)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON record (docs/output.schema.json)")
    p.add_argument("--geojson", action="store_true",
                   help="print GeoJSON (plugins that give lat/lon): one RFC 7946 Feature, or in a stream an "
                        "RFC 8142 text sequence (each Feature after an RS character)")
    p.add_argument("--prior-lat", type=float, help="prior latitude, degrees (aerial)")
    p.add_argument("--prior-lon", type=float, help="prior longitude, degrees (aerial)")
    p.add_argument("--prior-radius-m", type=float, help="prior window radius, metres (aerial)")
    p.add_argument("--attitude-deg", type=float, nargs=2, metavar=("TILT", "ROLL"),
                   help="the camera's measured tilt and roll (camera.json's convention, degrees; an IMU's); "
                        "in a stream, for every frame")
    p.add_argument("--attitude-sigma-deg", type=float, default=0.5,
                   help="1-sigma error of --attitude-deg, degrees (default 0.5)")
    p.add_argument("--debug-image", metavar="OUT.png",
                   help="with --image: write the image with what the locator saw over it: the feature pixels, the "
                        "map projected at the answer and at its rival, the horizon and the field boundary")
    s = p.add_argument_group("streams (one JSON record per input frame; exit 1 when frames failed)")
    s.add_argument("--images", metavar="DIR|GLOB|VIDEO",
                   help="a stream of frames: a directory or glob (natural order: frame_2 before frame_10) or a video")
    s.add_argument("--track", action="store_true",
                   help="track frame to frame (--heading-deg is the first frame's compass)")
    s.add_argument("--start", metavar="REGION",
                   help="with --track: where the track starts, as a game state knows it: own_half (x below the "
                        "map's middle), opponent_half, XMIN,XMAX,YMIN,YMAX or X,Y,HEADING (metres, degrees); "
                        "without a compass it picks the field's twin")
    s.add_argument("--frame-data", metavar="FILE.jsonl",
                   help="line i holds input frame i's readings as a JSON object, any of " + ", ".join(FRAME_KEYS))
    tracker_args(s)
    s.add_argument("--allow-failures", action="store_true",
                   help="exit 0 even when frames failed (their error records are in the stream)")
    s.add_argument("--frame-id", default="map", help="name of the map frame in the records and messages (default map)")
    s.add_argument("--extrinsics", metavar="X,Y,Z,ROLL,PITCH,YAW|FILE.json",
                   help="the camera body frame (FLU) in the robot's base frame (metres, degrees; or a JSON file with "
                        "xyz_m and rpy_deg or quaternion_xyzw, optionally \"optical\": true): poses become the base's")
    b = p.add_argument_group("ROS 2 bags (pip install 'mapmatch[ros]')")
    b.add_argument("--bag", metavar="BAG", help="a rosbag2 directory, .mcap or .db3 file to read the frames from")
    b.add_argument("--image-topic", help="sensor_msgs/Image or CompressedImage topic")
    b.add_argument("--odom-topic", help="nav_msgs/Odometry topic: the motion between frames")
    b.add_argument("--imu-topic", help="sensor_msgs/Imu topic: the camera's tilt and roll")
    b.add_argument("--camera-info-topic", help="sensor_msgs/CameraInfo topic: the camera's intrinsics")
    b.add_argument("--out-bag", metavar="DIR", help="write geometry_msgs/PoseWithCovarianceStamped to this new bag")
    b.add_argument("--out-topic", default="/mapmatch/pose", help="the pose topic (default /mapmatch/pose)")
    b.add_argument("--out-bag-storage", choices=("mcap", "sqlite3"), default="mcap", help="default mcap")
    m = p.add_argument_group("MAVLink (pip install 'mapmatch[mavlink]')")
    m.add_argument("--mavlink", metavar="URL", help="send each fix, e.g. udpout:127.0.0.1:14550")
    m.add_argument("--mavlink-message", choices=MESSAGES, default="gps_input", help="default gps_input")
    m.add_argument("--mavlink-time", choices=("auto", "stamp", "wall"), default="auto",
                   help="time the fixes by the frames' stamps or the wall clock (auto: stamps from a bag)")
    m.add_argument("--ground-alt-m", type=float,
                   help="GPS_INPUT: ground elevation above mean sea level, metres (without it: a 2-D fix)")
    m.add_argument("--mavlink-origin", metavar="X,Y[,Z]",
                   help="ODOMETRY/VISION: the local NED origin in map metres (default: the first fix, rounded)")
    m.add_argument("--mavlink-unconfident", action="store_true",
                   help="ODOMETRY/VISION: also send fixes that are not confident")
    p.set_defaults(func=cmd_locate)


def _distance(metres: float) -> str:
    """A distance in the unit a reader expects: cm on a field, m from the air."""
    return f"{100 * metres:.1f} cm" if metres < 1.0 else f"{metres:.2f} m"


def _print_result(res: Any, record: dict[str, Any], truth: tuple[float, float, float] | None,
                  args: argparse.Namespace, *, locator: Locator | None = None) -> None:
    d = dict(record)
    if truth is not None:
        tx, ty, th = truth
        d["truth"] = {"x": tx, "y": ty, "heading_deg": th}
        d["position_error_m"] = round(math.hypot(res.x - tx, res.y - ty), 4)
        d["heading_error_deg"] = round(abs(float(angle_diff_deg(res.heading_deg, th))), 3)
    if args.geojson:
        if d.get("lat") is None:
            raise PluginError("--geojson needs a plugin that reports lat/lon (e.g. aerial)")
        feature = geojson_feature(d) if locator is None else locator.geojson(res)
        feature["properties"].update({k: d[k] for k in ("truth", "position_error_m", "heading_error_deg") if k in d})
        print(json.dumps(feature))
        return
    if args.json:
        print(json_line(d))
        return
    print(f"x = {res.x:.3f} m   y = {res.y:.3f} m   heading = {res.heading_deg:.2f} deg   "
          f"score = {res.score:.3f}   evaluations = {res.evaluations}   ({res.timings_ms['total']:.1f} ms)")
    for k in ("lat", "lon"):
        if k in d:
            print(f"{k} = {d[k]:.7f}")
    if truth is not None:
        print(f"truth: x = {truth[0]:.3f} m   y = {truth[1]:.3f} m   heading = {truth[2]:.2f} deg   "
              f"error: {_distance(d['position_error_m'])}, {d['heading_error_deg']:.2f} deg")


def _exif_prior(plugin: Any, args: argparse.Namespace, opts: dict[str, Any]) -> tuple[Any, float, dict[str, Any]]:
    """The camera, heading prior and options of ``--prior-from-exif``: the photo's, then the
    user's explicit ones on top."""
    if plugin.image_prior is None:
        raise PluginError(f"plugin '{plugin.name}' reads no priors from photos (--prior-from-exif)")
    prior = plugin.image_prior(args.image, camera=args.camera, options=opts)
    for note in prior.notes:
        print(f"mapmatch: {note}", file=sys.stderr)
    heading = prior.heading_deg if args.heading_deg is None else args.heading_deg
    return prior.camera, heading, {**prior.options, **opts}


def cmd_locate(args: argparse.Namespace) -> int:
    """``mapmatch locate``."""
    # one convention from here on: degrees counter-clockwise from the map's +x
    args.heading_deg, args.compass_deg = compass_prior(args), None
    reading = attitude_keywords(args)  # checked before any frame is read
    if args.frame_data is not None and args.images is None and args.bag is None:
        raise MapmatchError("--frame-data needs --images DIR|GLOB|VIDEO or --bag")
    if args.start is not None and not args.track:
        raise MapmatchError("--start is where a track starts: it needs --track")
    if args.prior_from_exif and args.image is None:
        raise MapmatchError("--prior-from-exif reads one photo's metadata: give it with --image (many photos: "
                            "mapmatch bench --plugin aerial --cases, or the API mapmatch_aerial.exif)")
    if args.images is not None or args.bag is not None or args.track:
        if args.no_compass:
            raise MapmatchError("--no-compass is for one --image (a stream takes --heading-deg or --frame-data)")
        from .stream import cmd_stream

        return cmd_stream(args, reading)
    for flag in ("out_bag", "mavlink", "image_topic", "extrinsics"):
        if getattr(args, flag) is not None:
            raise MapmatchError(f"--{flag.replace('_', '-')} is for streams: give --images or --bag")
    debug = _debug_path(args.debug_image)
    registry = make_registry()
    plugin = registry.map(args.plugin)
    opts = plugin_options(args)
    plugin.check_options(opts)
    truth = None
    if args.image is None:
        if plugin.sample is None:
            raise PluginError(f"plugin '{args.plugin}' has no built-in sample: pass --image")
        s = plugin.sample(rng=args.seed, **opts)
        image, camera, source = s.image, args.camera or s.camera, f"sample:{args.plugin}"
        opts = {**s.options, **opts}
        heading = None if args.no_compass else s.prior_heading_deg if args.heading_deg is None else args.heading_deg
        truth = (s.x, s.y, s.heading_deg)
        print(f"no --image: located the built-in {args.plugin} sample frame", file=sys.stderr)
    else:
        require_user_inputs(plugin, opts, camera=args.camera, images="--image")
        image, camera, source = read_image(args.image), args.camera, args.image
        heading = args.heading_deg  # None: no compass, every heading is searched
        if args.prior_from_exif:
            camera, heading, opts = _exif_prior(plugin, args, opts)
        if args.no_compass:
            heading = None
    loc = Locator(args.plugin, camera=camera, optimiser=args.optimiser, preset=args.preset,
                  registry=registry, cache=cli_cache(), **opts)
    if debug is None:
        res = loc.locate(image, heading_deg=heading, rng=args.seed, **reading)
    else:
        res = _locate_with_debug(loc, image, heading, args.seed, reading, debug)
    record = result_record(res, index=0, source=source, frame_id=args.frame_id, camera=loc.camera)
    _print_result(res, record, truth, args, locator=loc)
    return 0


def _debug_path(path: str | None) -> Path | None:
    """``--debug-image``'s path, checked before any work (its folder must exist, a PNG or JPEG)."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise MapmatchError(f"--debug-image must name a .png or .jpg file, got {path!r}")
    if not p.parent.is_dir():
        raise MapmatchError(f"--debug-image {path}: {p.parent} is not a directory")
    return p


def _locate_with_debug(loc: Locator, image: Any, heading: float | None, seed: int, reading: dict[str, Any],
                       out: Path) -> Any:
    """Locate with the trace kept and write the debug overlay (also when the locate fails:
    then the features the extractor found, if any, the horizon and the field boundary)."""
    from ..imageio import check_image
    from ..overlay import debug_image
    from ..sensors import attitude_reading

    att = attitude_reading(reading.get("attitude_deg"), reading.get("attitude_sigma_deg", 0.5))
    grid = getattr(loc.matcher, "grid", None)
    try:
        res, trace = loc.trace(image, heading_deg=heading, rng=seed, record=False, attitude_reading=att)
    except MapmatchError as exc:
        feats = None
        extractor = getattr(loc.matcher, "extractor", None)
        if extractor is not None:
            try:
                feats = extractor.extract(check_image(image, loc.camera))
            except MapmatchError:
                feats = None
        _write(out, debug_image(check_image(image, loc.camera), camera=loc.camera, grid=grid, features=feats,
                                note=f"no answer: {exc}"))
        raise
    rival = res.second
    note = (f"x {res.x:.2f} y {res.y:.2f} h {res.heading_deg:.1f} score {res.score:.2f}"
            f"{'' if res.confident else ' (not confident)'}")
    _write(out, debug_image(check_image(image, loc.camera), camera=loc.camera, grid=grid, features=trace.features,
                            answer=res, rival=rival, note=note))
    print(f"wrote {out}", file=sys.stderr)
    return res


def _write(out: Path, img: Any) -> None:
    import cv2

    if not cv2.imwrite(str(out), img):
        raise MapmatchError(f"cannot write --debug-image {out}")
