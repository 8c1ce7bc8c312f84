"""``mapmatch render``, ``mapmatch plugins`` and ``mapmatch bench``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..errors import ImageError, MapmatchError, PluginError
from ..plugins import make_registry
from .common import finite, plugin_args, plugin_options

__all__ = ["add_parsers", "cmd_render", "cmd_plugins", "cmd_bench"]


def add_parsers(sub: Any) -> None:
    """Add ``render``, ``plugins`` and ``bench`` to the subcommands."""
    p = sub.add_parser("render", help="render a camera frame at a pose")
    plugin_args(p)
    p.add_argument("--x", type=float, help="ground point x, metres (or --lat/--lon)")
    p.add_argument("--y", type=float, help="ground point y, metres")
    p.add_argument("--lat", type=float, help="ground point latitude, degrees (plugins with lat/lon: aerial)")
    p.add_argument("--lon", type=float, help="ground point longitude, degrees")
    p.add_argument("--heading-deg", type=float, required=True, help="heading, degrees CCW from +x")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("-o", "--output", required=True, help="output image file (.png)")
    p.set_defaults(func=cmd_render)
    p = sub.add_parser("plugins", help="list installed map plugins and optimisers")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_plugins)
    p = sub.add_parser("bench", help="benchmark a plugin (options: mapmatch bench --plugin NAME --help)",
                       add_help=False)
    p.add_argument("--plugin", default="soccer_field", help="map plugin (default: soccer_field)")
    p.set_defaults(func=cmd_bench)


def cmd_render(args: argparse.Namespace) -> int:
    """``mapmatch render``."""
    import cv2

    for name in ("x", "y", "lat", "lon", "heading_deg"):
        finite(f"--{name.replace('_', '-')}", getattr(args, name))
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
    opts = plugin_options(args)
    plugin.check_options(opts)
    img = plugin.render(camera, heading_deg=args.heading_deg, rng=args.seed, **place, **opts)
    out = Path(args.output)
    if not cv2.haveImageWriter(str(out)):
        raise ImageError(f"cannot write {out}: not an image format OpenCV writes (use .png, .jpg, .tif, ...)")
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
