"""What several ``mapmatch`` commands share: plugin options, tracker options, checks."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from ..errors import MapmatchError, PluginError
from ..io.tables import parse_table
from ..sensors import attitude_reading

__all__ = ["plugin_args", "plugin_options", "require_user_inputs", "parse_key_values", "finite", "attitude_keywords", "tracker_args",
           "tracker_options", "read_tracker_file"]


def cli_cache() -> Any:
    """The map cache of a command: it tells the user (stderr) when a first run prepares a map."""
    from ..cache import MapCache

    return MapCache(notify=lambda message: print(f"mapmatch: {message}", file=sys.stderr, flush=True))


def plugin_args(p: argparse.ArgumentParser) -> None:
    """``--plugin``, ``--camera``, ``--map``, ``--field`` and ``-O KEY=VALUE``."""
    p.add_argument("--plugin", default="soccer_field", help="map plugin (default: soccer_field)")
    p.add_argument("--camera", help="camera.json (required with your own images; without --image the "
                                    "built-in sample's camera)")
    p.add_argument("--map", dest="map_path", help="map file, for plugins that read one (aerial)")
    p.add_argument("--field", help="field model of soccer_field: spl (9 × 6 m), spl2013 (6 × 4 m), kidsize, or a "
                                    "field.toml / field.json of its dimensions")
    p.add_argument("--option", "-O", action="append", default=[], metavar="KEY=VALUE",
                   help="a plugin option (repeatable); VALUE is parsed as JSON when it can be")


def tracker_args(p: argparse.ArgumentParser) -> None:
    """``-T KEY=VALUE`` and ``--tracker-config FILE``."""
    p.add_argument("--tracker-option", "-T", action="append", default=[], metavar="KEY=VALUE",
                   help="with --track: a TrackerConfig option by its flat name (repeatable; VALUE parsed as JSON "
                        "when it can be), e.g. -T lost_score=0.5 -T recheck_every=null")
    p.add_argument("--tracker-config", metavar="FILE.toml|FILE.json",
                   help="with --track: TrackerConfig options, flat names or [group] tables; -T overrides them")


def plugin_options(args: argparse.Namespace) -> dict[str, Any]:
    """The plugin options of ``--map``, ``--field``, the aerial priors and ``-O``."""
    opts: dict[str, Any] = {}
    if getattr(args, "map_path", None):
        opts["map"] = args.map_path
    if getattr(args, "field", None):
        opts["field"] = args.field
    for key in ("prior_lat", "prior_lon", "prior_radius_m"):
        value = getattr(args, key, None)
        if value is not None:
            finite("--" + key.replace("_", "-"), value)
            opts[key] = value
    opts.update(parse_key_values(getattr(args, "option", []), flag="--option"))
    return opts


def require_user_inputs(plugin: Any, options: dict[str, Any], *, camera: Any, images: str) -> None:
    """Refuse a user's images without the inputs only the built-in sample may do without.

    The plugin's default camera and demo map describe its sample frame, not the user's
    camera or place: located with them, a real image gives a pose that looks real and is not.

    Parameters
    ----------
    plugin : MapPlugin
        The plugin (its ``required`` options).
    options : dict
        The plugin options given (``--map``, ``-O``, ...).
    camera : object or None
        The camera given (``--camera``, or one from a bag's CameraInfo).
    images : str
        The option that gave the images, for the message (``--image``, ``--images``, ``--bag``).

    Raises
    ------
    MapmatchError
        Naming the missing option.
    """
    if camera is None:
        raise MapmatchError(f"--camera CAMERA.json is required with {images} (the built-in camera describes "
                            "only the built-in sample; see docs/conventions in the README for camera.json)")
    for key in getattr(plugin, "required", ()):
        if options.get(key) is None:
            flag = "--map" if key == "map" else f"-O {key}=..."
            raise MapmatchError(f"{flag} is required with {images} for plugin '{plugin.name}' (its built-in "
                                f"default serves only the built-in sample)")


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


def finite(name: str, v: float | None) -> None:
    """Raise a one-line :class:`MapmatchError` unless ``v`` is None or finite."""
    if v is not None and not math.isfinite(v):
        raise MapmatchError(f"{name} must be a finite number, got {v}")


def compass_prior(args: argparse.Namespace) -> float | None:
    """The compass prior in mapmatch's convention (degrees counter-clockwise from the map's
    +x), from ``--heading-deg`` read in ``--heading-convention`` or from ``--compass-deg``
    (clockwise from the map's north, +y); None when neither is given.

    Raises
    ------
    MapmatchError
        For a reading that is not finite, or two readings (or one and ``--no-compass``).
    """
    from ..io.conventions import aviation_to_heading_deg

    given = [f for f, v in (("--heading-deg", args.heading_deg), ("--compass-deg", args.compass_deg),
                            ("--no-compass", args.no_compass or None)) if v is not None]
    if len(given) > 1:
        raise MapmatchError(f"give one compass prior: {' or '.join(given)}, not both")
    finite("--heading-deg", args.heading_deg)
    finite("--compass-deg", args.compass_deg)
    if args.compass_deg is not None:
        return aviation_to_heading_deg(args.compass_deg)
    if args.heading_deg is not None and args.heading_convention == "aviation":
        return aviation_to_heading_deg(args.heading_deg)
    return args.heading_deg


def attitude_keywords(args: argparse.Namespace) -> dict[str, Any]:
    """``attitude_deg`` / ``attitude_sigma_deg`` of ``--attitude-deg`` (checked), or none."""
    if getattr(args, "attitude_deg", None) is None:
        return {}
    t, r, sig = attitude_reading(args.attitude_deg, args.attitude_sigma_deg)
    return {"attitude_deg": (t, r), "attitude_sigma_deg": sig}


def read_tracker_file(path: str) -> dict[str, Any]:
    """Tracker options from a TOML or JSON file: flat names, or tables named by group.

    ``lost_score = 0.5`` and ``[gate]`` / ``lost_score = 0.5`` say the same; TOML has no
    null, so a table's ``key = "none"`` is read as None.

    Raises
    ------
    MapmatchError
        When the file cannot be read or parsed, or a group table names an unknown group.
    """
    from ..tracking import TrackerConfig

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MapmatchError(f"cannot read --tracker-config {path!r}: {exc}") from None
    data = parse_table(text, json_format=p.suffix.lower() == ".json", what=f"--tracker-config {path}")
    if not isinstance(data, dict):
        raise MapmatchError(f"--tracker-config {path} must hold a table (an object), got {type(data).__name__}")
    groups = set(TrackerConfig.names().values())
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            if key not in groups:
                raise MapmatchError(f"--tracker-config {path}: unknown group [{key}] (groups: "
                                    f"{', '.join(sorted(groups))})")
            flat.update(value)
        else:
            flat[key] = value
    return {k: (None if v == "none" else tuple(v) if isinstance(v, list) else v) for k, v in flat.items()}


def tracker_options(args: argparse.Namespace, *, tracked: bool | None = None) -> dict[str, Any]:
    """The tracker options of ``--tracker-config`` and ``-T`` (later ones win), unchecked.

    ``tracked``: whether the command tracks anything (None: its ``--track``; a bench whose
    real walks are always tracked says True).

    Raises
    ------
    MapmatchError
        When they are given to a command that tracks nothing (without ``--track``).
    """
    items = getattr(args, "tracker_option", [])
    path = getattr(args, "tracker_config", None)
    if tracked is None:
        tracked = bool(getattr(args, "track", False))
    if (items or path) and not tracked:
        raise MapmatchError("-T / --tracker-config set tracker options: they need --track")
    out = read_tracker_file(path) if path else {}
    try:
        given = parse_key_values(items, flag="-T")
    except PluginError as exc:
        raise MapmatchError(str(exc)) from None
    out.update({k: tuple(v) if isinstance(v, list) else v for k, v in given.items()})
    return out
