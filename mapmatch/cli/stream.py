"""``mapmatch locate --images DIR|GLOB|VIDEO`` and ``--bag BAG``: one record per input frame.

Every input frame gives one record on stdout (JSON lines, or with ``--geojson`` an RFC 8142
GeoJSON text sequence), in input order, with its ``index`` and ``source``; a frame that
cannot be read or located gives an error record and the stream goes on. The same records
go to ``--out-bag`` (ROS 2 poses) and ``--mavlink`` (an autopilot). The exit status is 1
when any frame failed (``--allow-failures``: 0), 2 on bad input before the stream.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import Any, Callable

from ..errors import MapmatchError
from ..io.frames import frame_readings, frame_source
from ..io.poses import Extrinsics
from ..io.records import geojson_sequence_item, json_line
from ..io.stream import StreamLocator
from ..locator import Locator
from ..plugins import make_registry
from .common import cli_cache, plugin_options, require_user_inputs, tracker_options

__all__ = ["cmd_stream", "open_frame_data"]


def open_frame_data(path: str | None) -> Any:
    """``--frame-data`` opened, its lines read as the frames come (a robot's log can be
    long); a context holding None without it."""
    if path is None:
        return contextlib.nullcontext(None)
    try:
        # undecodable bytes become U+FFFD: that line's JSON fails, as an error record
        return open(path, encoding="utf-8", errors="replace")
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise MapmatchError(f"cannot read --frame-data {path!r}: {exc}") from None


def _check(args: argparse.Namespace) -> None:
    if args.images is None and args.bag is None:
        raise MapmatchError("--track needs --images DIR|GLOB|VIDEO or --bag")
    if args.images is not None and args.bag is not None:
        raise MapmatchError("give either --images or --bag, not both")
    if args.image is not None:
        raise MapmatchError("give either --image or a stream (--images, --bag), not both")
    if args.bag is not None and args.image_topic is None:
        raise MapmatchError("--bag needs --image-topic")
    if args.bag is None:
        for flag in ("image_topic", "odom_topic", "imu_topic", "camera_info_topic"):
            if getattr(args, flag) is not None:
                raise MapmatchError(f"--{flag.replace('_', '-')} needs --bag")
    if args.heading_deg is None and args.frame_data is None:
        raise MapmatchError("--heading-deg (the compass prior) or --frame-data is required with a stream")


def _check_outputs(args: argparse.Namespace) -> None:
    """The outputs' extras and paths, before any map is built (one line each)."""
    from pathlib import Path

    from ..io.extras import require_extra

    if args.out_bag is not None:
        require_extra("rosbags.rosbag2", "ros", "writing a ROS bag")
        if Path(args.out_bag).exists():
            raise MapmatchError(f"--out-bag {args.out_bag} exists already (a new bag is written)")
    if args.mavlink is not None:
        require_extra("pymavlink.dialects.v20.common", "mavlink", "--mavlink")


def _frames_and_camera(args: argparse.Namespace, extrinsics: Extrinsics | None) -> tuple[Any, Any, bool]:
    """The frame source, the camera (None: the plugin's default) and whether the frames come
    with absolute stamps (a bag's)."""
    if args.bag is None:
        return frame_source(args.images), args.camera, False
    from ..io.ros import BagFrames

    frames = BagFrames(args.bag, image_topic=args.image_topic, odom_topic=args.odom_topic, imu_topic=args.imu_topic,
                       camera_info_topic=args.camera_info_topic, extrinsics=extrinsics)
    camera = frames.camera(camera=args.camera) if args.camera_info_topic else args.camera
    return frames, camera, True


def _note_placement(loc: Locator, extrinsics: Extrinsics | None) -> None:
    """A note on stderr when camera.json and the extrinsics place the camera differently."""
    if extrinsics is None:
        return
    keys, cam = extrinsics.camera_keys(), loc.camera
    if abs(keys["tilt_deg"] - cam.tilt_deg) > 0.5 or abs(keys["height_m"] - cam.height_m) > 0.01:
        print(f"mapmatch: note: --extrinsics place the camera at {keys['height_m']:.3f} m, tilt "
              f"{keys['tilt_deg']:.2f}°; camera.json says {cam.height_m:.3f} m, {cam.tilt_deg:.2f}° "
              "(poses use both: the search camera.json, the base the extrinsics)", file=sys.stderr)


def _sinks(args: argparse.Namespace, stamped: bool) -> tuple[list[Callable[[dict], Any]], list[Callable[[], Any]]]:
    """Where records go (stdout always; a bag; an autopilot) and how each is closed."""
    out: list[Callable[[dict], Any]] = []
    closers: list[Callable[[], Any]] = []
    if args.geojson:
        out.append(lambda rec: (sys.stdout.write(geojson_sequence_item(rec)), sys.stdout.flush()))
    else:
        out.append(lambda rec: print(json_line(rec), flush=True))  # consumers read it as it comes
    if args.out_bag is not None:
        from ..io.ros import PoseBagWriter

        writer = PoseBagWriter(args.out_bag, topic=args.out_topic, storage=args.out_bag_storage)
        out.append(writer.write)
        closers.append(writer.close)
    if args.mavlink is not None:
        from ..io.mavlink import MavlinkSender

        origin = None
        if args.mavlink_origin is not None:
            try:
                origin = [float(v) for v in args.mavlink_origin.split(",")]
            except ValueError:
                origin = []
            if len(origin) not in (2, 3):
                raise MapmatchError(f"--mavlink-origin needs X,Y[,Z] in map metres, got {args.mavlink_origin!r}")
            origin = (origin + [0.0])[:3]
        time_from = args.mavlink_time if args.mavlink_time != "auto" else ("stamp" if stamped else "wall")
        sender = MavlinkSender(args.mavlink, message=args.mavlink_message, time_from=time_from,
                               ground_alt_m=args.ground_alt_m, origin_m=origin,
                               send_unconfident=args.mavlink_unconfident)
        out.append(sender.send)
        closers.append(sender.close)
    return out, closers


def cmd_stream(args: argparse.Namespace, reading: dict[str, Any]) -> int:
    """``mapmatch locate --images ...`` / ``--bag ...`` [``--track``]: one record per input frame.

    With ``--frame-data``, line i of that file gives input frame i's compass, odometry,
    timestamp, attitude reading and extrinsics (over ``--heading-deg``, ``--attitude-deg``,
    ``--extrinsics`` and a bag's own readings).
    """
    _check(args)
    _check_outputs(args)
    extrinsics = Extrinsics.from_spec(args.extrinsics) if args.extrinsics is not None else None
    options = tracker_options(args)
    registry = make_registry()
    opts = plugin_options(args)
    require_user_inputs(registry.map(args.plugin), opts, camera=args.camera if args.bag is None or
                        not args.camera_info_topic else "camera_info", images="--images" if args.bag is None else "--bag")
    frames, camera, stamped = _frames_and_camera(args, extrinsics)
    loc = Locator(args.plugin, camera=camera, optimiser=args.optimiser, preset=args.preset,
                  registry=registry, cache=cli_cache(), **opts)
    config = loc.tracker_config(**options) if args.track else None  # checked before the first frame
    _note_placement(loc, extrinsics)
    engine = StreamLocator(loc, track=args.track, tracker_config=config, heading_deg=args.heading_deg,
                           attitude=reading, seed=args.seed, frame_id=args.frame_id, extrinsics=extrinsics)
    sinks, closers = _sinks(args, stamped)
    total = failed = 0
    try:
        with open_frame_data(args.frame_data) as per_frame:
            for frame in frames:
                readings = None
                if per_frame is not None:
                    line = next(per_frame, None)
                    readings = (lambda line=line, i=frame.index: frame_readings(line, i, args.frame_data))
                record = engine.process(frame, readings)
                total += 1
                failed += "error" in record
                for sink in sinks:
                    sink(record)
    finally:
        for close in closers:
            close()
    if failed:
        tail = "" if args.allow_failures else " (exit status 1; --allow-failures for 0)"
        print(f"mapmatch: {failed} of {total} frames failed{tail}", file=sys.stderr)
    return 1 if failed and not args.allow_failures else 0
