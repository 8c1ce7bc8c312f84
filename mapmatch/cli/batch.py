"""``mapmatch batch``: many frames, each on its own, on a Dask cluster (pip install 'mapmatch[batch]')."""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from ..errors import MapmatchError
from ..geometry import load_camera
from ..plugins import make_registry
from ..io.frames import image_files
from .common import attitude_keywords, finite, plugin_args, plugin_options, require_user_inputs

__all__ = ["add_parser", "cmd_batch"]


def add_parser(sub: Any) -> None:
    """Add ``batch`` to the subcommands."""
    p = sub.add_parser("batch", help="locate many frames on a Dask cluster (resumable; results in input order)")
    plugin_args(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", metavar="DIR|GLOB", help="image files (natural order)")
    src.add_argument("--bag", metavar="BAG", help="a ROS 2 bag (needs --image-topic; the images travel to the workers)")
    p.add_argument("--image-topic", help="with --bag: the sensor_msgs/Image or CompressedImage topic")
    p.add_argument("--imu-topic", help="with --bag: sensor_msgs/Imu, the camera's tilt and roll")
    p.add_argument("--camera-info-topic", help="with --bag: sensor_msgs/CameraInfo, the camera's intrinsics")
    p.add_argument("--out", required=True, metavar="RESULTS.jsonl|RESULTS.parquet",
                   help="one record per frame, in input order; frames already in it are skipped")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: the cores)")
    p.add_argument("--chunk-size", type=int, default=8, help="frames per task (default 8)")
    p.add_argument("--heading-deg", type=float, help="compass prior of every frame without its own")
    p.add_argument("--frame-data", metavar="FILE.jsonl", help="line i holds input frame i's readings")
    p.add_argument("--optimiser", default="pso", help="pso (default), exhaustive, ...")
    p.add_argument("--preset", help="plugin preset")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0): frame i uses (seed, i)")
    p.add_argument("--prior-lat", type=float, help="prior latitude, degrees (aerial)")
    p.add_argument("--prior-lon", type=float, help="prior longitude, degrees (aerial)")
    p.add_argument("--prior-radius-m", type=float, help="prior window radius, metres (aerial)")
    p.add_argument("--attitude-deg", type=float, nargs=2, metavar=("TILT", "ROLL"), help="every frame's tilt and roll")
    p.add_argument("--attitude-sigma-deg", type=float, default=0.5, help="1-sigma of --attitude-deg (default 0.5)")
    p.add_argument("--frame-id", default="map", help="name of the map frame in the records (default map)")
    p.add_argument("--extrinsics", metavar="X,Y,Z,ROLL,PITCH,YAW|FILE.json", help="the camera on the robot")
    p.add_argument("--allow-failures", action="store_true", help="exit 0 even when frames failed")
    p.set_defaults(func=cmd_batch)


def _progress(total: int | None) -> Any:
    """A tqdm bar on a terminal, else nothing."""
    if not sys.stderr.isatty():
        return None, None
    try:
        from tqdm import tqdm
    except ImportError:
        return None, None
    bar = tqdm(total=total, unit="frame", file=sys.stderr)
    state = {"n": 0}

    def update(written: int, _to_do: int) -> None:
        bar.update(written - state["n"])
        state["n"] = written

    return update, bar


def cmd_batch(args: argparse.Namespace) -> int:
    """``mapmatch batch``."""
    from ..io.batch import BatchSpec, bag_items, image_items, run_batch, throughput
    from ..io.extras import require_extra
    from ..io.poses import Extrinsics

    require_extra("distributed", "batch", "mapmatch batch")  # before anything is read or built
    finite("--heading-deg", args.heading_deg)
    if args.heading_deg is None and args.frame_data is None:
        raise MapmatchError("--heading-deg (the compass prior) or --frame-data is required")
    if args.bag is not None and args.image_topic is None:
        raise MapmatchError("--bag needs --image-topic")
    if args.bag is None and (args.image_topic or args.imu_topic or args.camera_info_topic):
        raise MapmatchError("--image-topic, --imu-topic and --camera-info-topic need --bag")
    if args.scheduler is not None and args.workers is not None:
        raise MapmatchError("--workers sizes the LocalCluster; with --scheduler the cluster has its own")
    extrinsics = Extrinsics.from_spec(args.extrinsics) if args.extrinsics is not None else None
    camera = args.camera
    if args.bag is not None:
        from ..io.ros import BagFrames

        frames = BagFrames(args.bag, image_topic=args.image_topic, imu_topic=args.imu_topic,
                           camera_info_topic=args.camera_info_topic, extrinsics=extrinsics)
        if args.camera_info_topic:
            camera = frames.camera(camera=args.camera)
        items, total = bag_items(frames, frame_data=args.frame_data), None
    else:
        files = image_files(args.images)
        items, total = image_items(files, frame_data=args.frame_data), len(files)
    require_user_inputs(make_registry().map(args.plugin), plugin_options(args), camera=camera,
                        images="--images" if args.bag is None else "--bag")
    camera = load_camera(camera).to_dict()  # checked here, shipped as a mapping
    spec = BatchSpec(plugin=args.plugin, camera=camera, optimiser=args.optimiser, preset=args.preset,
                     options=plugin_options(args), heading_deg=args.heading_deg, attitude=attitude_keywords(args),
                     seed=args.seed, frame_id=args.frame_id, extrinsics=extrinsics)
    spec.build()  # a bad plugin option or camera fails here, once, not on every worker
    update, bar = _progress(total)
    try:
        s = run_batch(items, spec=spec, out=args.out, scheduler=args.scheduler, n_workers=args.workers,
                      chunk_size=args.chunk_size, on_progress=update, total=total,
                      cluster_options={"silence_logs": logging.ERROR})
    finally:
        if bar is not None:
            bar.close()
    rate = throughput(s)
    workers = f"{s.workers} worker" + ("s" if s.workers != 1 else "")
    print(f"mapmatch: {s.written} frames written to {args.out} ({s.skipped} already there, {s.failed} failed, "
          f"{s.lost} lost) on {workers}, {rate:.1f} frames/s", file=sys.stderr)
    for e in s.errors:
        print(f"mapmatch: {e}", file=sys.stderr)
    if s.lost:
        return 1  # rerun: the lost frames are done then, the rest skipped
    return 1 if s.failed and not args.allow_failures else 0
