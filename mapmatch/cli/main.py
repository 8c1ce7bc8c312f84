"""The ``mapmatch`` command line: ``locate``, ``render``, ``plugins``.

Results go to stdout, messages to stderr; a bad input ends with a one-line error and
exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

import cv2

from .. import __version__
from ..errors import ImageError, MapmatchError, PluginError
from ..geometry import angle_diff_deg
from ..imageio import read_image
from ..locator import Locator
from ..plugins import make_registry
from ..sensors import attitude_reading

__all__ = ["main", "build_parser", "parse_key_values"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mapmatch`` command."""
    ap = argparse.ArgumentParser(prog="mapmatch", description="Find where a camera is by matching its view to a map.")
    ap.add_argument("--version", action="version", version=f"mapmatch {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _locate_parser(sub)
    _render_parser(sub)
    p = sub.add_parser("plugins", help="list installed map plugins and optimisers")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_plugins)
    p = sub.add_parser("bench", help="benchmark a plugin (options: mapmatch bench --plugin NAME --help)",
                       add_help=False)
    p.add_argument("--plugin", default="soccer_field", help="map plugin (default: soccer_field)")
    p.set_defaults(func=cmd_bench)
    return ap


def _plugin_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plugin", default="soccer_field", help="map plugin (default: soccer_field)")
    p.add_argument("--camera", help="camera.json (default: the plugin's default camera)")
    p.add_argument("--map", dest="map_path", help="map file, for plugins that read one (aerial)")
    p.add_argument("--field", help="field model of soccer_field: spl or kidsize")
    p.add_argument("--option", "-O", action="append", default=[], metavar="KEY=VALUE",
                   help="a plugin option (repeatable); VALUE is parsed as JSON when it can be")


def _locate_parser(sub: Any) -> None:
    p = sub.add_parser("locate", help="locate a camera image on a map")
    _plugin_args(p)
    p.add_argument("--image", help="camera image; without it a built-in sample frame is rendered and located")
    p.add_argument("--heading-deg", type=float, help="compass prior, degrees CCW from +x")
    p.add_argument("--optimiser", default="pso", help="pso (default), exhaustive, ...")
    p.add_argument("--preset", help="plugin preset (soccer_field: default or paper)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--geojson", action="store_true",
                   help="print an RFC 7946 GeoJSON Feature (plugins that give lat/lon)")
    p.add_argument("--prior-lat", type=float, help="prior latitude, degrees (aerial)")
    p.add_argument("--prior-lon", type=float, help="prior longitude, degrees (aerial)")
    p.add_argument("--prior-radius-m", type=float, help="prior window radius, metres (aerial)")
    p.add_argument("--images", metavar="DIR|GLOB|VIDEO",
                   help="a stream of frames (a directory, a glob or a video file): one JSON line per frame")
    p.add_argument("--track", action="store_true",
                   help="with --images: track frame to frame (--heading-deg is the first frame's compass)")
    p.add_argument("--attitude-deg", type=float, nargs=2, metavar=("TILT", "ROLL"),
                   help="the camera's measured tilt and roll (camera.json's convention, degrees; an IMU's); "
                        "with --images, for every frame")
    p.add_argument("--attitude-sigma-deg", type=float, default=0.5,
                   help="1-sigma error of --attitude-deg, degrees (default 0.5)")
    p.add_argument("--frame-data", metavar="FILE.jsonl",
                   help="with --images: line i holds frame i's readings as a JSON object, any of "
                        + ", ".join(FRAME_KEYS) + " (e.g. from a robot's log)")
    p.set_defaults(func=cmd_locate)


def _render_parser(sub: Any) -> None:
    p = sub.add_parser("render", help="render a camera frame at a pose")
    _plugin_args(p)
    p.add_argument("--x", type=float, help="ground point x, metres (or --lat/--lon)")
    p.add_argument("--y", type=float, help="ground point y, metres")
    p.add_argument("--lat", type=float, help="ground point latitude, degrees (plugins with lat/lon: aerial)")
    p.add_argument("--lon", type=float, help="ground point longitude, degrees")
    p.add_argument("--heading-deg", type=float, required=True, help="heading, degrees CCW from +x")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("-o", "--output", required=True, help="output image file (.png)")
    p.set_defaults(func=cmd_render)


# ------------------------------------------------------------------ helpers
def _attitude(args: argparse.Namespace) -> dict[str, Any]:
    """``attitude_deg`` / ``attitude_sigma_deg`` keywords of ``--attitude-deg`` (checked), or none."""
    if getattr(args, "attitude_deg", None) is None:
        return {}
    t, r, sig = attitude_reading(args.attitude_deg, args.attitude_sigma_deg)
    return {"attitude_deg": (t, r), "attitude_sigma_deg": sig}


def _options(args: argparse.Namespace) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    if getattr(args, "map_path", None):
        opts["map"] = args.map_path
    if getattr(args, "field", None):
        opts["field"] = args.field
    for key in ("prior_lat", "prior_lon", "prior_radius_m"):
        value = getattr(args, key, None)
        if value is not None:
            _finite("--" + key.replace("_", "-"), value)
            opts[key] = value
    opts.update(parse_key_values(args.option, flag="--option"))
    return opts


def parse_key_values(items: Sequence[str], *, flag: str = "--option") -> dict[str, Any]:
    """``KEY=VALUE`` strings to a dict; VALUE is parsed as JSON when it can be.

    Raises
    ------
    PluginError
        For an item without ``=`` or without a key.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise PluginError(f"{flag} needs KEY=VALUE, got '{item}'")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def _finite(name: str, v: float | None) -> None:
    if v is not None and not math.isfinite(v):
        raise MapmatchError(f"{name} must be a finite number, got {v}")


def _distance(metres: float) -> str:
    """A distance in the unit a reader expects: cm on a field, m from the air."""
    return f"{100 * metres:.1f} cm" if metres < 1.0 else f"{metres:.2f} m"


def _print_result(res: Any, truth: tuple[float, float, float] | None, as_json: bool,
                  geojson: dict[str, Any] | None = None) -> None:
    d = res.to_dict()
    checked: dict[str, Any] = {}
    if truth is not None:
        tx, ty, th = truth
        checked["truth"] = {"x": tx, "y": ty, "heading_deg": th}
        checked["position_error_m"] = round(math.hypot(res.x - tx, res.y - ty), 4)
        checked["heading_error_deg"] = round(abs(float(angle_diff_deg(res.heading_deg, th))), 3)
        d.update(checked)
    if geojson is not None:
        geojson["properties"].update(checked)
        print(json.dumps(geojson))
        return
    if as_json:
        print(json.dumps(d))
        return
    print(f"x = {res.x:.3f} m   y = {res.y:.3f} m   heading = {res.heading_deg:.2f} deg   "
          f"score = {res.score:.3f}   evaluations = {res.evaluations}   ({res.timings_ms['total']:.1f} ms)")
    for k in ("lat", "lon"):
        if k in d:
            print(f"{k} = {d[k]:.7f}")
    if truth is not None:
        print(f"truth: x = {truth[0]:.3f} m   y = {truth[1]:.3f} m   heading = {truth[2]:.2f} deg   "
              f"error: {_distance(d['position_error_m'])}, {d['heading_error_deg']:.2f} deg")


# ----------------------------------------------------------------- commands
def cmd_locate(args: argparse.Namespace) -> int:
    """``mapmatch locate``."""
    _finite("--heading-deg", args.heading_deg)
    reading = _attitude(args)  # checked before any frame is read
    if args.frame_data is not None and args.images is None:
        raise MapmatchError("--frame-data needs --images DIR|GLOB|VIDEO")
    if args.images is not None or args.track:
        return cmd_stream(args, reading)
    registry = make_registry()
    plugin = registry.map(args.plugin)
    opts = _options(args)
    truth = None
    if args.image is None:
        if plugin.sample is None:
            raise PluginError(f"plugin '{args.plugin}' has no built-in sample: pass --image")
        s = plugin.sample(rng=args.seed, **opts)
        image, camera = s.image, args.camera or s.camera
        opts = {**s.options, **opts}
        heading = s.prior_heading_deg if args.heading_deg is None else args.heading_deg
        truth = (s.x, s.y, s.heading_deg)
        print(f"no --image: located the built-in {args.plugin} sample frame", file=sys.stderr)
    else:
        image, camera = read_image(args.image), args.camera
        if args.heading_deg is None:
            raise MapmatchError("--heading-deg (the compass prior) is required with --image")
        heading = args.heading_deg
    loc = Locator(args.plugin, camera=camera, optimiser=args.optimiser, preset=args.preset,
                  registry=registry, **opts)
    res = loc.locate(image, heading_deg=heading, rng=args.seed, **reading)
    _print_result(res, truth, args.json, loc.geojson(res) if args.geojson else None)
    return 0


# ---------------------------------------------------------------- streaming
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm")
# what one line of --frame-data may say about its frame (Tracker.step's keywords)
FRAME_KEYS = ("heading_deg", "heading_sigma_deg", "odometry", "timestamp", "attitude_deg", "attitude_sigma_deg")


def cmd_stream(args: argparse.Namespace, reading: dict[str, Any]) -> int:
    """``mapmatch locate --images DIR|GLOB|VIDEO [--track]``: one JSON object per line, per frame.

    A frame that cannot be read or located gives ``{"frame": i, "source": ..., "error": ...}``
    and the stream goes on; the exit status is 0 once the stream has started. With
    ``--frame-data``, line i of that file gives frame i's compass, odometry, timestamp and
    attitude reading (they override ``--heading-deg`` and ``--attitude-deg``).
    """
    if args.images is None:
        raise MapmatchError("--track needs --images DIR|GLOB|VIDEO")
    if args.image is not None:
        raise MapmatchError("give either --image or --images, not both")
    if args.heading_deg is None and args.frame_data is None:
        raise MapmatchError("--heading-deg (the compass prior) or --frame-data is required with --images")
    frames = _frames(args.images)
    loc = Locator(args.plugin, camera=args.camera, optimiser=args.optimiser, preset=args.preset,
                  registry=make_registry(), **_options(args))
    tracker = None
    if args.track:
        from ..tracking import Tracker

        tracker = Tracker(loc, rng=args.seed)
    with _frame_lines(args.frame_data) as per_frame:
        for i, (source, read) in enumerate(frames):
            line = None if per_frame is None else next(per_frame, None)
            _emit(_stream_record(i, source, read, loc, tracker, args, reading, line))
    return 0


def _stream_record(i: int, source: str, read: Any, loc: Locator, tracker: Any, args: argparse.Namespace,
                   reading: dict[str, Any], line: str | None = None) -> dict[str, Any]:
    """One frame's JSON record: the result, or the error that frame raised (``reading``:
    the attitude keywords of every frame; ``line``: its ``--frame-data`` line, if any)."""
    head: dict[str, Any] = {"frame": i, "source": source}
    try:
        data = _frame_keywords(line, i, args.frame_data) if args.frame_data is not None else {}
        image = read()
        kw = {**reading, **{k: data[k] for k in ("attitude_deg", "attitude_sigma_deg") if k in data}}
        if tracker is None:
            heading = data.get("heading_deg", args.heading_deg)
            if heading is None:
                raise MapmatchError(f"frame {i} has no compass reading (heading_deg) to locate with")
            res = loc.locate(image, heading_deg=heading, rng=(args.seed, i), **kw)
        else:
            # without a compass reading per frame, --heading-deg seeds the track and the track
            # carries the heading (a constant reading would fight a turning robot)
            compass = data.get("heading_deg", args.heading_deg if not tracker.hypotheses else None)
            kw.update({k: data[k] for k in ("heading_sigma_deg", "odometry", "timestamp") if k in data})
            res = tracker.step(image, heading_deg=compass, **kw)
    except MapmatchError as exc:
        return {**head, "error": str(exc)}
    return {**head, **res.to_dict()}


def _frame_lines(path: str | None) -> Any:
    """``--frame-data`` opened, its lines read as the frames come (a robot's log can be
    long); a context holding None without it."""
    if path is None:
        return contextlib.nullcontext(None)
    try:
        # undecodable bytes become U+FFFD: that line's JSON fails, as an error record
        return open(path, encoding="utf-8", errors="replace")
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise MapmatchError(f"cannot read --frame-data {path!r}: {exc}") from None


def _frame_keywords(line: str | None, i: int, path: str) -> dict[str, Any]:
    """Frame ``i``'s readings from its ``--frame-data`` line (an empty line: none)."""
    if line is None:
        raise MapmatchError(f"--frame-data {path} has no line for frame {i}")
    if not line.strip():
        return {}
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        raise MapmatchError(f"--frame-data line {i + 1} is not JSON: {exc.msg}") from None
    if not isinstance(data, dict):
        raise MapmatchError(f"--frame-data line {i + 1} must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(FRAME_KEYS))
    if unknown:
        raise MapmatchError(f"--frame-data line {i + 1} has unknown key(s) {', '.join(unknown)} "
                            f"(known: {', '.join(FRAME_KEYS)})")
    return data


def _emit(record: dict[str, Any]) -> None:
    print(json.dumps(record), flush=True)  # consumers read it as it comes


def _frames(spec: str) -> Any:
    """``(source, read)`` pairs for a directory, a glob or a video; ``read()`` gives the image."""
    p = Path(spec)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and not f.name.startswith("."))
    elif p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
        return _video_frames(p)
    elif p.is_file():
        files = [p]
    else:
        import glob

        files = sorted(Path(f) for f in glob.glob(spec) if Path(f).is_file())
    if not files:
        raise ImageError(f"--images {spec}: no frames found (a directory, a glob or a video file)")
    return [(str(f), (lambda f=f: read_image(f))) for f in files]


def _video_frames(path: Path) -> Any:
    """Frames of a video, read one at a time (a long video is never held in memory)."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise ImageError(f"cannot open video {path}")

    def frames():
        try:
            i = 0
            while True:
                ok, img = cap.read()
                if not ok:
                    return
                yield f"{path}#{i}", (lambda img=img: img)
                i += 1
        finally:
            cap.release()

    return frames()


def cmd_render(args: argparse.Namespace) -> int:
    """``mapmatch render``."""
    for name in ("x", "y", "lat", "lon", "heading_deg"):
        _finite(f"--{name.replace('_', '-')}", getattr(args, name))
    registry = make_registry()
    plugin = registry.map(args.plugin)
    if plugin.render is None:
        raise PluginError(f"plugin '{args.plugin}' has no renderer")
    place: dict[str, Any] = {"x": args.x, "y": args.y}
    if args.lat is not None or args.lon is not None:
        if not plugin.render_lonlat:
            raise PluginError(f"plugin '{args.plugin}' renders at --x/--y only (no --lat/--lon)")
        if args.x is not None or args.y is not None:
            raise MapmatchError("give the position as --x/--y or as --lat/--lon, not both")
        if args.lat is None or args.lon is None:
            raise MapmatchError("--lat needs --lon (and --lon needs --lat)")
        place = {"x": None, "y": None, "lat": args.lat, "lon": args.lon}
    elif args.x is None or args.y is None:
        raise MapmatchError("render needs --x and --y" + (" (or --lat and --lon)" if plugin.render_lonlat else ""))
    camera = args.camera or plugin.default_camera()
    img = plugin.render(camera, heading_deg=args.heading_deg, rng=args.seed, **place, **_options(args))
    out = Path(args.output)
    ok = cv2.imwrite(str(out), img) if out.parent.is_dir() else False
    if not ok:
        raise ImageError(f"cannot write image to {out}")
    print(f"wrote {out} ({img.shape[1]}x{img.shape[0]})", file=sys.stderr)
    return 0


def cmd_plugins(args: argparse.Namespace) -> int:
    """``mapmatch plugins``."""
    reg = make_registry()
    maps = {n: {"summary": m.summary, "presets": list(m.presets), "options": m.options,
                "distribution": reg.distributions.get(n, "")} for n, m in reg.maps().items()}
    opts = {n: o.summary for n, o in reg.optimisers().items()}
    failed = {f.name: f.error for f in reg.failures}
    if args.json:
        print(json.dumps({"maps": maps, "optimisers": opts, "failed": failed}))
        return 0
    print("map plugins:")
    for n, m in maps.items():
        print(f"  {n:<14} {m['summary']}  [presets: {', '.join(m['presets'])}]")
    print("optimisers:")
    for n, s in opts.items():
        print(f"  {n:<14} {s}")
    for n, e in failed.items():
        print(f"failed to load: {n}: {e}")
    return 0


def cmd_bench(args: argparse.Namespace, rest: list[str]) -> int:
    """``mapmatch bench --plugin NAME ...``: the plugin parses and runs its own benchmark."""
    plugin = make_registry().map(args.plugin)
    if plugin.bench is None:
        raise PluginError(f"plugin '{args.plugin}' has no benchmark")
    return int(plugin.bench(rest) or 0)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``mapmatch`` command; returns the exit status."""
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if args.command == "bench":
        args.func = lambda a: cmd_bench(a, rest)
    elif rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    try:
        return int(args.func(args) or 0)
    except MapmatchError as exc:
        print(f"mapmatch: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mapmatch: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
