"""What an aerial answer says beyond ``x, y, heading``: the map's own coordinates,
latitude/longitude, the aviation heading, and an RFC 7946 GeoJSON Feature with the camera's
position, its image footprint and its 1-σ ellipse."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mapmatch.errors import MapError
from mapmatch.geometry import Camera
from mapmatch.result import LocateResult

from .footprint import outline
from .mapframe import MapFrame

__all__ = ["result_extras", "ellipse_points", "feature"]


def result_extras(frame: MapFrame, res: LocateResult) -> dict[str, Any]:
    """The plugin's values of a result (``LocateResult.extra``).

    ``crs``: the working frame of ``x, y`` (metres); ``map_crs``, ``map_x``, ``map_y``,
    ``map_heading_deg``: the same place in the map's own CRS (its units: metres, feet or
    degrees); ``lat``, ``lon`` (WGS 84) and ``aviation_heading_deg`` (clockwise from true
    north) when the map is georeferenced; ``easting``, ``northing`` = ``x``, ``y``.
    """
    mx, my = frame.to_map(res.x, res.y)
    out: dict[str, Any] = {"easting": float(res.x), "northing": float(res.y), "crs": frame.name,
                           "map_crs": frame.source_name, "map_x": float(mx), "map_y": float(my),
                           "map_heading_deg": frame.map_heading_deg(res.x, res.y, res.heading_deg)}
    if frame.georeferenced:
        lon, lat = frame.to_lonlat(res.x, res.y)
        out.update({"lat": float(lat), "lon": float(lon),
                    "aviation_heading_deg": frame.aviation_heading_deg(res.x, res.y, res.heading_deg)})
    else:  # a local frame: grid north is all there is
        out["aviation_heading_deg"] = float((90.0 - res.heading_deg) % 360.0)
    return out


def ellipse_points(cov_xy: np.ndarray, *, sigma: float = 1.0, n: int = 64) -> np.ndarray:
    """The ``sigma``-σ ellipse of a 2 × 2 position covariance (m²), counter-clockwise, shape (n, 2), metres."""
    c = np.asarray(cov_xy, float)[:2, :2]
    c = (c + c.T) / 2
    vals, vecs = np.linalg.eigh(c)
    vals = np.clip(vals, 0.0, None)
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    circle = np.column_stack([np.cos(t), np.sin(t)]) * (sigma * np.sqrt(vals))
    return circle @ vecs.T


def feature(res: LocateResult, *, camera: Camera, frame: MapFrame, max_range_m: float | None = None,
            properties: dict[str, Any] | None = None) -> dict[str, Any]:
    """An RFC 7946 Feature of a located camera (coordinates longitude, latitude, WGS 84).

    The geometry is a GeometryCollection of three: the camera's ground point (Point), the
    ground outline of its image border at the pose (Polygon; rays above the horizon or beyond
    ``max_range_m``, default three times the height, are cut at that range) and the 1-σ position ellipse of the covariance (Polygon); each ring
    counter-clockwise and closed. ``properties`` hold the pose in the working frame and the
    map's own CRS, altitude and height above ground, attitude, score, confidence and the
    covariance (``[[m², m², m·deg], …, […, deg²]]`` of ``x, y, heading``).

    Raises
    ------
    MapError
        For a map in a local frame (no latitude/longitude to give).
    """
    if not frame.georeferenced:
        raise MapError("GeoJSON needs latitude/longitude; this map has a local frame (crs=local)")
    k = float(res.extra.get("scale", 1.0))
    cam = camera.with_(height_m=float(res.extra.get("height_above_ground_m", camera.height_m * k)))
    if "tilt_deg" in res.extra:  # the attitude the matcher estimated with the pose
        cam = cam.with_attitude(float(res.extra["tilt_deg"]), float(res.extra.get("roll_deg", 0.0)))
    reach = 3.0 * cam.height_m if max_range_m is None else max_range_m
    fp = outline(cam, x=res.x, y=res.y, heading_deg=res.heading_deg, max_range_m=reach)
    geoms: list[dict[str, Any]] = [{"type": "Point", "coordinates": _lonlat(frame, [[res.x, res.y]])[0]}]
    if len(fp) >= 3:
        geoms.append({"type": "Polygon", "coordinates": [_ring(frame, fp)]})
    roles = ["camera ground point", "image footprint"][:len(geoms)]
    cov = None if res.covariance is None else np.asarray(res.covariance, float)
    if cov is not None and np.all(np.isfinite(cov[:2, :2])):
        geoms.append({"type": "Polygon", "coordinates": [_ring(frame, ellipse_points(cov) + [res.x, res.y])]})
        roles.append("1-sigma position ellipse")
    d = res.to_dict()
    props: dict[str, Any] = {
        "geometries": roles,
        "x": d["x"], "y": d["y"], "crs": frame.name,
        "map_x": d.get("map_x"), "map_y": d.get("map_y"), "map_crs": frame.source_name,
        "heading_deg": d["heading_deg"], "aviation_heading_deg": d.get("aviation_heading_deg"),
        "height_above_ground_m": round(cam.height_m, 3), "altitude_m": d.get("altitude_asl_m"),
        "ground_elevation_m": d.get("ground_elevation_m"),
        "tilt_deg": round(cam.attitude_deg[0], 4), "roll_deg": round(cam.attitude_deg[1], 4),
        "score": d["score"], "confidence": d.get("confidence"), "confident": d.get("confident"),
        "covariance": d.get("covariance"), "covariance_units": "m^2, m*deg, deg^2 of (x, y, heading_deg)",
        "sigma_m": None if cov is None else [round(float(v), 3) for v in np.sqrt(np.clip(
            np.linalg.eigvalsh((cov[:2, :2] + cov[:2, :2].T) / 2), 0.0, None))[::-1]],
    }
    props.update(properties or {})
    return {"type": "Feature", "geometry": {"type": "GeometryCollection", "geometries": geoms},
            "properties": props}


def _lonlat(frame: MapFrame, pts: Any) -> list[list[float]]:
    p = np.asarray(pts, float).reshape(-1, 2)
    lon, lat = frame.to_lonlat(p[:, 0], p[:, 1])
    return [[round(float(a), 8), round(float(b), 8)] for a, b in zip(np.atleast_1d(lon), np.atleast_1d(lat))]


def _ring(frame: MapFrame, pts: np.ndarray) -> list[list[float]]:
    """A closed, counter-clockwise ring (RFC 7946's right-hand rule) of working-frame points."""
    p = np.asarray(pts, float)
    area = 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    if area < 0:
        p = p[::-1]
    ring = _lonlat(frame, p)
    return ring + [ring[0]]
