"""Priors as drones record them: a photo's EXIF and XMP metadata as the prior window, the
heading prior and the camera's attitude and height (``--prior-from-exif``).

A DJI (and most survey drones) writes, per photo:

* EXIF GPS: latitude, longitude, altitude (WGS 84; consumer GPS, metres off);
* XMP ``drone-dji:``: ``GimbalYawDegree``, ``GimbalPitchDegree``, ``GimbalRollDegree`` (the
  camera's attitude: yaw clockwise from true north, pitch −90 straight down),
  ``FlightYawDegree``… (the airframe's), ``RelativeAltitude`` (above the take-off point) and
  ``AbsoluteAltitude``.

How they become a search (:func:`photo_prior`): the GPS position is the centre of the prior
window (``radius_m``, default :data:`DEFAULT_RADIUS_M`); the gimbal yaw is the heading prior,
**and half a turn from it too** (``heading_flip``): on a strip flown backwards a DJI's recorded
yaw can be 180° from what the image shows, so the photo itself decides between the two; the
gimbal pitch and roll are the camera's tilt and roll; the relative altitude is its height above
the ground (the ground is taken at the take-off's level: a DEM does not change that, because
absolute altitudes are often tens of metres off a DEM's datum — the fine stage fits the height
anyway, and ``-O altitude_m=`` is there for an altitude the user trusts).
A photo without a relative altitude (an aircraft's camera) keeps the ``camera.json`` height, or,
with a DEM, gives its GPS altitude as the altitude above the DEM's datum.

The intrinsics are not in the metadata (EXIF focal lengths describe the full sensor, not the
picture's crop or resampling): they come from the user's ``camera.json``, whose height, tilt
and roll the metadata replace.

EXIF is read with Pillow (already installed with scikit-image, now a declared dependency:
it reads the GPS IFD and keeps the XMP packet); the XMP packet is parsed with the standard
library (entity declarations refused).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Mapping

from mapmatch.errors import CameraError, ImageError, MapmatchError, PluginError
from mapmatch.geometry import Camera, load_camera

__all__ = ["DroneMetadata", "PhotoPrior", "read_metadata", "photo_prior", "DEFAULT_RADIUS_M"]

# the prior window's half-size when the photo gives no GPS accuracy: a consumer GPS is within a
# few metres, and the window is small next to a footprint (the fine stage matches all of it)
DEFAULT_RADIUS_M = 15.0
_DJI_NS = "http://www.dji.com/drone-dji/1.0/"
_MAX_XMP = 1 << 20  # bytes of XMP worth parsing (DJI writes ~3 kB)
_XMP_KEYS = {
    "GimbalYawDegree": "gimbal_yaw_deg", "GimbalPitchDegree": "gimbal_pitch_deg",
    "GimbalRollDegree": "gimbal_roll_deg", "FlightYawDegree": "flight_yaw_deg",
    "FlightPitchDegree": "flight_pitch_deg", "FlightRollDegree": "flight_roll_deg",
    "RelativeAltitude": "relative_alt_m", "AbsoluteAltitude": "absolute_alt_m",
    "GpsLatitude": "xmp_lat", "GpsLongitude": "xmp_lon", "GpsLongtitude": "xmp_lon",  # DJI's own spelling
}


@dataclass(frozen=True)
class DroneMetadata:
    """What a drone recorded with a photo (None: not recorded).

    Attributes
    ----------
    lat, lon : float or None
        WGS 84 degrees (EXIF GPS, else DJI's XMP copy).
    gps_alt_m : float or None
        EXIF GPS altitude, metres (above sea level, or below with its reference).
    gps_accuracy_m : float or None
        EXIF ``GPSHPositioningError``, metres.
    relative_alt_m, absolute_alt_m : float or None
        XMP altitudes above the take-off point and above the drone's datum, metres.
    gimbal_yaw_deg, gimbal_pitch_deg, gimbal_roll_deg : float or None
        The camera's attitude: yaw clockwise from true north, pitch above the horizon
        (−90 = straight down), roll, degrees.
    flight_yaw_deg, flight_pitch_deg, flight_roll_deg : float or None
        The airframe's attitude, degrees.
    make, model : str or None
    source : str
        Where the values came from.
    """

    lat: float | None = None
    lon: float | None = None
    gps_alt_m: float | None = None
    gps_accuracy_m: float | None = None
    relative_alt_m: float | None = None
    absolute_alt_m: float | None = None
    gimbal_yaw_deg: float | None = None
    gimbal_pitch_deg: float | None = None
    gimbal_roll_deg: float | None = None
    flight_yaw_deg: float | None = None
    flight_pitch_deg: float | None = None
    flight_roll_deg: float | None = None
    make: str | None = None
    model: str | None = None
    source: str = ""

    @property
    def yaw_deg(self) -> float | None:
        """The camera's yaw: the gimbal's, else the airframe's (a fixed camera)."""
        return self.gimbal_yaw_deg if self.gimbal_yaw_deg is not None else self.flight_yaw_deg

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "mapping") -> "DroneMetadata":
        """From the ``prior_exif`` layout of a case file (``lat``, ``lon``, ``gps_alt``,
        ``relative_alt``, ``gimbal_yaw_pitch_roll``, ``flight_yaw_pitch_roll``) or this class's
        own field names.

        Raises
        ------
        MapmatchError
            On a value that is not a finite number.
        """
        if not isinstance(data, Mapping):
            raise MapmatchError(f"drone metadata must be a mapping, got {type(data).__name__}")
        v: dict[str, Any] = {}
        names = {f for f in cls.__dataclass_fields__ if f != "source"}
        for k in names & set(data):
            v[k] = data[k] if k in ("make", "model") else _finite(k, data[k])
        for k, name in (("gps_alt", "gps_alt_m"), ("relative_alt", "relative_alt_m"),
                        ("absolute_alt", "absolute_alt_m")):
            if k in data:
                v[name] = _finite(k, data[k])
        for k, prefix in (("gimbal_yaw_pitch_roll", "gimbal"), ("flight_yaw_pitch_roll", "flight")):
            if k in data:
                ypr = data[k]
                if not isinstance(ypr, (list, tuple)) or len(ypr) != 3:
                    raise MapmatchError(f"drone metadata {k} must be [yaw, pitch, roll], got {ypr!r}")
                for part, x in zip(("yaw", "pitch", "roll"), ypr):
                    v[f"{prefix}_{part}_deg"] = _finite(k, x)
        return cls(**v, source=source)


@dataclass(frozen=True)
class PhotoPrior:
    """A photo's priors, ready for a :class:`~mapmatch.Locator`.

    Attributes
    ----------
    camera : Camera
        The user's intrinsics with the recorded height, tilt and roll.
    heading_deg : float
        The heading prior (the recorded yaw), degrees CCW from the map's +x.
    options : dict
        Aerial options: ``prior_lat``, ``prior_lon``, ``prior_radius_m``, ``heading_flip``.
    metadata : DroneMetadata
    notes : list of str
        What was assumed (e.g. no gimbal pitch: nadir).
    """

    camera: Camera
    heading_deg: float
    options: dict[str, Any]
    metadata: DroneMetadata
    notes: list[str] = field(default_factory=list)


def read_metadata(path: str | PathLike[str]) -> DroneMetadata:
    """The drone metadata of a JPEG (or TIFF) photo: EXIF GPS and DJI XMP.

    Raises
    ------
    ImageError
        When the file cannot be read as an image.
    """
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    try:
        with Image.open(p) as im:
            exif = im.getexif()
            xmp = im.info.get("xmp")
            if xmp is None:
                xmp = im.info.get("XML:com.adobe.xmp")
            gps = exif.get_ifd(0x8825) if exif else {}
            make, model = exif.get(0x010F) if exif else None, exif.get(0x0110) if exif else None
    except FileNotFoundError:
        raise ImageError(f"photo not found: {p}") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise ImageError(f"cannot read the metadata of {p}: {exc}") from None
    v: dict[str, Any] = {}
    lat = _dms(gps.get(2), gps.get(1), "S")
    lon = _dms(gps.get(4), gps.get(3), "W")
    if lat is not None and lon is not None:
        v["lat"], v["lon"] = lat, lon
    alt = _rational(gps.get(6))
    if alt is not None:
        v["gps_alt_m"] = -alt if gps.get(5) in (1, b"\x01") else alt
    acc = _rational(gps.get(31))
    if acc is not None and acc > 0:
        v["gps_accuracy_m"] = acc
    x = _xmp_values(xmp)
    if "lat" not in v and "xmp_lat" in x and "xmp_lon" in x:
        v["lat"], v["lon"] = x["xmp_lat"], x["xmp_lon"]
    v.update({k: val for k, val in x.items() if not k.startswith("xmp_")})
    for k, s in (("make", make), ("model", model)):
        if isinstance(s, str) and s.strip():
            v[k] = s.strip().strip("\x00")
    return DroneMetadata(**v, source=str(p))


def photo_prior(metadata: DroneMetadata, camera: Any, *, frame: Any, radius_m: float | None = None,
                dem: bool = False) -> PhotoPrior:
    """The priors of a photo on a map.

    Parameters
    ----------
    metadata : DroneMetadata
        From :func:`read_metadata` or :meth:`DroneMetadata.from_mapping`.
    camera : Camera, mapping or path
        The intrinsics (``camera.json``); its height, tilt and roll are replaced by the
        recorded ones where the photo has them.
    frame : MapFrame
        The map's working frame (latitude/longitude to the map, true north to its +x).
    radius_m : float, optional, keyword-only
        The prior window's half-size (default: three times the GPS accuracy the photo gives,
        at least 5 m, else :data:`DEFAULT_RADIUS_M`).
    dem : bool, keyword-only
        Whether the locate has a DEM: a photo without a relative altitude (an aircraft's) then
        gives its GPS altitude as ``altitude_m`` above the DEM's datum.

    Raises
    ------
    MapmatchError
        When the photo has no position or no yaw, the map has no latitude/longitude, or the
        recorded attitude makes no camera.
    """
    m = metadata
    if m.lat is None or m.lon is None:
        raise MapmatchError(f"{m.source or 'the photo'} records no GPS position (EXIF GPSLatitude/GPSLongitude)")
    if m.yaw_deg is None:
        raise MapmatchError(f"{m.source or 'the photo'} records no yaw (XMP GimbalYawDegree or FlightYawDegree)")
    if not frame.georeferenced:
        raise PluginError("this map has a local frame (crs=local): a photo's GPS position cannot be placed on it")
    if radius_m is None:
        radius_m = max(5.0, 3.0 * m.gps_accuracy_m) if m.gps_accuracy_m is not None else DEFAULT_RADIUS_M
    if isinstance(radius_m, bool) or not isinstance(radius_m, (int, float)) or not radius_m > 0 \
            or not math.isfinite(radius_m):
        raise PluginError(f"the prior radius must be a positive number of metres, got {radius_m!r}")
    cam = load_camera(camera)
    notes: list[str] = []
    tilt, roll = cam.attitude_deg
    if m.gimbal_pitch_deg is not None:
        tilt = -float(m.gimbal_pitch_deg)
    else:
        notes.append("no gimbal pitch recorded: the camera.json tilt is kept")
    if m.gimbal_roll_deg is not None:
        roll = float(m.gimbal_roll_deg)
    height = cam.height_m
    if m.relative_alt_m is not None:
        if not m.relative_alt_m > 0:
            raise MapmatchError(f"{m.source or 'the photo'} records a relative altitude of {m.relative_alt_m:g} m: "
                                "not above its take-off point; give the height in camera.json without the flag")
        height = float(m.relative_alt_m)
    elif dem and m.gps_alt_m is not None:
        notes.append(f"no relative altitude recorded: the GPS altitude {m.gps_alt_m:g} m is the altitude above "
                     "the DEM's datum")
    else:
        notes.append("no relative altitude recorded: the camera.json height_m is kept")
    try:
        cam = cam.with_(height_m=height).with_attitude(tilt, roll)
    except CameraError as exc:
        raise CameraError(f"the recorded attitude (pitch {m.gimbal_pitch_deg}, roll {m.gimbal_roll_deg}) makes no "
                          f"camera: {exc}") from None
    x, y = frame.from_lonlat(m.lon, m.lat)
    # yaw clockwise from true north → the map frame's heading (CCW from +x, grid north)
    heading = 90.0 - float(m.yaw_deg) + frame.convergence_deg(float(x), float(y))
    heading = (heading + 180.0) % 360.0 - 180.0
    opts = {"prior_lat": float(m.lat), "prior_lon": float(m.lon), "prior_radius_m": float(radius_m),
            "heading_flip": True}
    if m.relative_alt_m is None and dem and m.gps_alt_m is not None:
        opts["altitude_m"] = float(m.gps_alt_m)
    return PhotoPrior(cam, float(heading), opts, m, notes)


# ------------------------------------------------------------------ helpers
def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise MapmatchError(f"drone metadata {name} must be a finite number, got {value!r}")
    return float(value)


def _rational(v: Any) -> float | None:
    """An EXIF rational (Pillow's IFDRational, a tuple or a number) as a float, or None."""
    if v is None:
        return None
    try:
        if isinstance(v, tuple) and len(v) == 2:
            return float(v[0]) / float(v[1]) if float(v[1]) else None
        x = float(v)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return x if math.isfinite(x) else None


def _dms(value: Any, ref: Any, negative: str) -> float | None:
    """Degrees of an EXIF (degrees, minutes, seconds) triple with its N/S or E/W reference."""
    if not isinstance(value, (tuple, list)) or len(value) != 3:
        return None
    parts = [_rational(p) for p in value]
    if any(p is None for p in parts):
        return None
    deg = parts[0] + parts[1] / 60.0 + parts[2] / 3600.0  # type: ignore[operator]
    r = ref.decode(errors="ignore") if isinstance(ref, bytes) else str(ref or "")
    return -deg if r.strip().upper().startswith(negative) else deg


def _xmp_values(xmp: Any) -> dict[str, float]:
    """The DJI values of an XMP packet (attributes or elements in the ``drone-dji`` namespace)."""
    if xmp is None:
        return {}
    raw = xmp.encode("utf-8", "ignore") if isinstance(xmp, str) else bytes(xmp)
    if len(raw) > _MAX_XMP:
        raw = raw[:_MAX_XMP]
    start, end = raw.find(b"<x:xmpmeta"), raw.rfind(b"</x:xmpmeta>")
    if start < 0 or end < 0:
        return {}
    packet = raw[start:end + len(b"</x:xmpmeta>")]
    if re.search(rb"<!(DOCTYPE|ENTITY)", packet):  # no entity expansion from a photo
        return {}
    try:
        root = ET.fromstring(packet)
    except ET.ParseError:
        return {}
    out: dict[str, float] = {}
    for el in root.iter():
        items = list(el.attrib.items())
        if el.tag.startswith("{" + _DJI_NS) and el.text:
            items.append((el.tag, el.text))
        for k, val in items:
            if not k.startswith("{" + _DJI_NS):
                continue
            name = _XMP_KEYS.get(k[len(_DJI_NS) + 2:])
            if name is None:
                continue
            try:
                x = float(str(val).strip())
            except ValueError:
                continue
            if math.isfinite(x):
                out[name] = x
    return out
