"""The prior window (where the camera may be) and the map window a search must read.

A search places the camera's ground point inside the prior window and scores every edge
point of its view, up to the footprint's reach from that point: the map is needed over the
prior window grown by that reach (and a margin for the edge detector's filters). Only that
window is read and prepared, so the cost of a Locator does not grow with the map's size.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mapmatch.errors import PluginError
from mapmatch.geometry import Camera

from .footprint import outline

__all__ = ["prior_window", "reach_m", "read_window", "EDGE_MARGIN_CELLS"]

# cells of map beyond the footprint's reach: the edge detector's filters (local normalisation
# σ = 8 cells) and the coarse level's pooling see past the reach without meeting the window's edge
EDGE_MARGIN_CELLS = 48


def prior_window(frame: Any, *, prior_x: float | None = None, prior_y: float | None = None,
                 prior_lat: float | None = None, prior_lon: float | None = None,
                 prior_radius_m: float | None = None) -> np.ndarray | None:
    """The prior window ``[[xmin, xmax], [ymin, ymax]]`` in the working frame (metres), or None.

    Parameters
    ----------
    frame : MapFrame
        The map's working frame (``prior_lat``/``prior_lon`` go through it).
    prior_x, prior_y : float, optional, keyword-only
        Centre in the working frame, metres.
    prior_lat, prior_lon : float, optional, keyword-only
        Centre in degrees (WGS 84).
    prior_radius_m : float, optional, keyword-only
        Half the window's side, metres.

    Raises
    ------
    PluginError
        On an incomplete or contradictory window, or a lat/lon prior on a local map.
    """
    given_xy = prior_x is not None or prior_y is not None
    given_ll = prior_lat is not None or prior_lon is not None
    if not (given_xy or given_ll or prior_radius_m is not None):
        return None
    if given_xy and given_ll:
        raise PluginError("give the prior window as prior_x/prior_y or as prior_lat/prior_lon, not both")
    if prior_radius_m is None or not (given_xy or given_ll):
        raise PluginError("a prior window needs a centre (prior_x/prior_y or prior_lat/prior_lon) and prior_radius_m")
    values = {"prior_x": prior_x, "prior_y": prior_y, "prior_lat": prior_lat, "prior_lon": prior_lon,
              "prior_radius_m": prior_radius_m}
    for k, v in values.items():
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise PluginError(f"{k} must be a finite number, got {v!r}")
    if given_ll:
        if prior_lat is None or prior_lon is None:
            raise PluginError("a prior window needs both prior_lat and prior_lon")
        if not (-90 <= prior_lat <= 90 and -180 <= prior_lon <= 180):
            raise PluginError(f"prior latitude/longitude out of range: {prior_lat}, {prior_lon}")
        if not frame.georeferenced:
            raise PluginError("this map has a local frame (crs=local): give the prior window as prior_x/prior_y")
        cx, cy = frame.from_lonlat(prior_lon, prior_lat)
    else:
        if prior_x is None or prior_y is None:
            raise PluginError("a prior window needs both prior_x and prior_y")
        cx, cy = float(prior_x), float(prior_y)
    r = float(prior_radius_m)
    if not r > 0:
        raise PluginError(f"prior_radius_m must be positive, got {prior_radius_m}")
    return np.array([[cx - r, cx + r], [cy - r, cy + r]])


def reach_m(camera: Camera, *, max_range_m: float | None = None, scale_range: float = 0.0) -> float:
    """How far from its ground point the camera sees (any heading, any searched scale), metres."""
    rng = 3.0 * camera.height_m if max_range_m is None else float(max_range_m)
    fp = outline(camera, max_range_m=rng)  # rays beyond range (or the horizon) cut at the range
    r = float(np.max(np.hypot(fp[:, 0], fp[:, 1]))) if len(fp) else rng
    return min(r, rng) * (1.0 + float(scale_range))


def read_window(prior: np.ndarray, camera: Camera, *, cell_m: float, max_range_m: float | None = None,
                scale_range: float = 0.0, coarse_cells: int = 4, shift_m: float = 0.0) -> np.ndarray:
    """The map window ``[[xmin, xmax], [ymin, ymax]]`` (metres) a search of ``prior`` reads:
    the prior window grown by the camera's reach, ``coarse_cells`` coarse cells (the fine
    search's box), :data:`EDGE_MARGIN_CELLS` fine cells and ``shift_m`` (how far an uncertain
    tilt or roll moves the view from the camera's ground point)."""
    grow = reach_m(camera, max_range_m=max_range_m, scale_range=scale_range) + (
        EDGE_MARGIN_CELLS + 4 * coarse_cells) * cell_m + float(shift_m)
    return np.asarray(prior, float) + np.array([[-grow, grow], [-grow, grow]])
