"""Exception types raised by mapmatch.

Every error the library raises on bad input derives from :class:`MapmatchError`,
so callers can catch one type; the CLI turns these into one-line messages.
"""

from __future__ import annotations

__all__ = [
    "MapmatchError",
    "CameraError",
    "ImageError",
    "MapError",
    "NoFeaturesError",
    "PluginError",
    "OptimiserError",
]


class MapmatchError(Exception):
    """Base class of every error mapmatch raises on bad input or an impossible request."""


class CameraError(MapmatchError, ValueError):
    """A camera description is missing keys, has unknown or non-finite keys, or sees no ground."""


class ImageError(MapmatchError, ValueError):
    """An image is missing, unreadable, empty, of the wrong size or of an unsupported type."""


class MapError(MapmatchError, ValueError):
    """A map cannot be built or read (bad geometry, missing georeference, empty map)."""


class NoFeaturesError(MapmatchError):
    """No usable feature pixels (lines, edges) were found in an image."""


class PluginError(MapmatchError, LookupError):
    """An unknown plugin, optimiser or option was asked for, or a plugin failed to load."""


class OptimiserError(MapmatchError, ValueError):
    """An optimiser was given invalid bounds or options."""
