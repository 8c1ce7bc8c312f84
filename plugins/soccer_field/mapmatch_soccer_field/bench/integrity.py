"""``mapmatch bench --plugin soccer_field --integrity``: the ways an answer goes wrong.

Each group is a set of frames a user meets outside the simulator's comfort, with its
truth: the camera tilted or mounted lower than ``camera.json`` says, the wrong field model,
images of something else, views that do not show the field. For every answer the report
counts whether it was found, confident, right (within 30 cm and 15°) — and above all
whether it was confident and wrong. Frames with no right answer (something else, off the
field) are wrong whenever they are found and confident.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import cv2
import numpy as np

from mapmatch.bench.metrics import SUCCESS_DEG, SUCCESS_M, angle_error_deg
from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera
from mapmatch.testing import shared_data

from ..field import field_model
from ..plugin import default_camera
from ..sim.scene import Scene, render_frame

__all__ = ["GROUPS", "IntegrityFrame", "bench_rows", "frames", "judge", "single_rows", "track_rows"]


@dataclass(frozen=True)
class IntegrityFrame:
    """One frame of a group: the image, what the locator is told, and the truth.

    Attributes
    ----------
    group : str
        The failure mode.
    image : ndarray, shape (480, 640, 3)
    prior_deg : float
        The compass prior given.
    field : str
        The field model the locator is built with.
    truth : (float, float, float) or None
        The true pose; None when no pose is right (the view does not show this field).
    note : str
        What is off, in words (e.g. "tilt +6.5°").
    """

    group: str
    image: np.ndarray
    prior_deg: float
    field: str
    truth: tuple[float, float, float] | None
    note: str


GROUPS = ("ordinary", "tilt_off", "height_off", "wrong_field", "something_else", "off_field")


def _scene(gen: np.random.Generator) -> Scene:
    return Scene(noise_sigma=float(gen.uniform(1.5, 5.0)), brightness=float(gen.uniform(0.7, 1.3)),
                 robots=int(gen.integers(0, 4)))


def _pose_on_field(gen: np.random.Generator, field_: Any) -> tuple[float, float, float]:
    (x0, x1), (y0, y1) = field_.bounds
    return float(gen.uniform(x0, x1)), float(gen.uniform(y0, y1)), float(gen.uniform(-180, 180))


def frames(group: str, n: int, *, rng: Any = 0) -> Iterator[IntegrityFrame]:
    """``n`` frames of ``group`` (one of :data:`GROUPS`), the same for the same ``rng``."""
    gen = np.random.default_rng(rng)
    cam = default_camera()
    spl = field_model("spl")
    for _ in range(n):
        prior_err = float(gen.normal(0.0, 15.0))
        if group in ("ordinary", "tilt_off", "height_off", "wrong_field"):
            built = "spl"
            drawn = spl if group != "wrong_field" else field_model(str(gen.choice(["spl", "kidsize"])))
            if group == "wrong_field":
                built = "kidsize" if drawn.name == "spl" else "spl"
            x, y, h = _pose_on_field(gen, drawn)
            actual, note = cam, f"{drawn.name} field, located on {built}"
            if group == "tilt_off":
                d = float(gen.choice([-1, 1]) * gen.uniform(3.0, 10.0))
                actual, note = cam.with_(tilt_deg=cam.tilt_deg + round(2 * d) / 2), f"tilt {round(2 * d) / 2:+.1f}°"
            elif group == "height_off":
                k = float(gen.choice([-1, 1]) * gen.uniform(0.10, 0.30))
                actual, note = cam.with_(height_m=round(cam.height_m * (1 + k), 2)), f"height {k:+.0%}"
            img = render_frame(drawn, actual, x=x, y=y, heading_deg=h, scene=_scene(gen), rng=int(gen.integers(2**31)))
            yield IntegrityFrame(group, img, h + prior_err, built, (x, y, h), note)
        elif group == "off_field":
            # standing beyond the carpet's edge, looking away from the field
            side = int(gen.integers(4))
            (cx0, cx1), (cy0, cy1) = spl.carpet
            t = float(gen.uniform(-0.8, 0.8))
            x, y, h = [(cx1 + 0.3, t * cy1, 0.0), (cx0 - 0.3, t * cy1, 180.0), (t * cx1, cy1 + 0.3, 90.0),
                       (t * cx1, cy0 - 0.3, -90.0)][side]
            h += float(gen.uniform(-40, 40))
            img = render_frame(spl, cam, x=x, y=y, heading_deg=h, scene=_scene(gen), rng=int(gen.integers(2**31)))
            yield IntegrityFrame(group, img, h + prior_err, "spl", None, "off the field, looking away")
        elif group == "something_else":
            img, note = _something_else(gen, cam)
            yield IntegrityFrame(group, img, float(gen.uniform(-180, 180)), "spl", None, note)
        else:
            raise MapmatchError(f"unknown integrity group {group!r}; known: {', '.join(GROUPS)}")


def _something_else(gen: np.random.Generator, cam: Camera) -> tuple[np.ndarray, str]:
    """An image that shows no soccer field: an aerial photo, a drone photo, noise, a wall."""
    kind = int(gen.integers(5))
    size = (cam.width, cam.height)
    data = shared_data(__file__)
    photos = sorted((data / "naip").glob("*.tif")) + sorted((data / "brighton_dji2016" / "images").glob("*"))
    if kind <= 1 and photos:
        p = photos[int(gen.integers(len(photos)))]
        img = _photo(p)
        if img is not None and min(img.shape[:2]) >= 120:
            h, w = img.shape[:2]
            ch, cw = int(min(h, w * 0.75) * gen.uniform(0.4, 1.0)), 0
            cw = int(ch / 0.75)
            y0, x0 = int(gen.integers(0, h - ch + 1)), int(gen.integers(0, max(w - cw, 0) + 1))
            crop = img[y0:y0 + ch, x0:x0 + cw]
            return cv2.resize(crop, size, interpolation=cv2.INTER_AREA), f"photo {Path(p).name}"
    if kind == 2:
        noise = gen.integers(0, 256, (cam.height // 8, cam.width // 8, 3), dtype=np.uint8)
        return cv2.resize(noise, size, interpolation=cv2.INTER_NEAREST), "blocks of noise"
    if kind == 3:  # a green wall with white stripes at random angles: paint, but no field
        img = np.full((cam.height, cam.width, 3), (40, 140, 50), np.uint8)
        for _ in range(int(gen.integers(2, 9))):
            p0 = (int(gen.integers(0, cam.width)), int(gen.integers(0, cam.height)))
            p1 = (int(gen.integers(0, cam.width)), int(gen.integers(0, cam.height)))
            cv2.line(img, p0, p1, (235, 235, 235), int(gen.integers(2, 7)))
        return img, "green with random stripes"
    # a field frame upside down: a camera that cannot be what camera.json says
    x, y, h = _pose_on_field(gen, field_model("spl"))
    img = render_frame(field_model("spl"), cam, x=x, y=y, heading_deg=h, scene=_scene(gen),
                       rng=int(gen.integers(2**31)))
    return img[::-1, ::-1].copy(), "a field frame upside down"


def _photo(path: Path) -> np.ndarray | None:
    """A photo as BGR; GeoTIFFs through rasterio when it is installed (OpenCV's TIFF reader
    prints a warning per GeoTIFF tag), else skipped."""
    if path.suffix.lower() not in (".tif", ".tiff"):
        return cv2.imread(str(path), cv2.IMREAD_COLOR)
    try:
        import rasterio
    except ImportError:
        return None
    with rasterio.open(path) as src:
        bands = src.read(indexes=list(range(1, min(src.count, 3) + 1)))
    rgb = np.moveaxis(bands, 0, -1)
    if rgb.shape[2] < 3:
        rgb = np.repeat(rgb[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(rgb[:, :, ::-1]).astype(np.uint8)


def judge(frame: IntegrityFrame, result: Any) -> dict[str, Any]:
    """One answer's verdict: found, confident, right, and the errors when there is a truth."""
    found = bool(getattr(result, "found", True)) if result is not None else False
    confident = bool(result is not None and found and result.confident)
    row: dict[str, Any] = {"group": frame.group, "note": frame.note, "found": found, "confident": confident}
    if result is None or frame.truth is None:
        row.update(right=False, pos_err_m=math.nan, head_err_deg=math.nan)
        return row
    x, y, h = frame.truth
    pe = math.hypot(result.x - x, result.y - y)
    he = float(angle_error_deg(result.heading_deg, h))
    row.update(right=bool(found and pe <= SUCCESS_M and he <= SUCCESS_DEG), pos_err_m=pe, head_err_deg=he)
    return row


TRACK_GROUPS = ("track_ordinary", "track_no_odometry", "track_no_odometry_fast", "track_odometry_outliers",
                "track_other_camera")


def row_of(frame_group: str, truth: tuple[float, float, float] | None, result: Any, *,
           error: str = "") -> dict[str, Any]:
    """The integrity row of one answer, right within 30 cm and 15°
    (:func:`mapmatch.bench.integrity.row_of`)."""
    from mapmatch.bench.integrity import row_of as core_row

    return core_row(frame_group, truth, result, success_m=SUCCESS_M, success_deg=SUCCESS_DEG, error=error)


def told_camera(told_sigma: tuple[float, float] | None) -> Camera:
    """The camera the locators are told: the default one, stating tilt and roll σ
    ``told_sigma[0]`` (degrees) and height σ ``told_sigma[1]`` of its height (None: exact).

    Raises
    ------
    CameraError
        On a negative or non-finite σ.
    """
    cam = default_camera()
    if told_sigma is None:
        return cam
    deg, frac = (float(v) for v in told_sigma)
    return cam.with_(tilt_sigma_deg=deg, roll_sigma_deg=deg, height_sigma_m=frac * cam.height_m)


def _answer_row(group: str, truth: tuple[float, float, float] | None, call: Callable[..., Any], /,
                *args: Any, **kwargs: Any) -> dict[str, Any]:
    """The row of ``call(*args, **kwargs)``'s answer, or of the mapmatch error it raised
    (:func:`row_of`)."""
    try:
        r = call(*args, **kwargs)
    except MapmatchError as exc:
        return row_of(group, truth, None, error=type(exc).__name__)
    return row_of(group, truth, r)


def single_rows(n: int, *, seed: int, progress_bar: Any = None,
                told_sigma: tuple[float, float] | None = None) -> list[dict[str, Any]]:
    """Every single-frame group, ``n`` frames each, located (by locators told the camera
    of :func:`told_camera`); one row per answer."""
    from mapmatch.locator import Locator

    cam = told_camera(told_sigma)
    locs = {f: Locator("soccer_field", field=f, camera=cam) for f in ("spl", "kidsize")}
    rows = []
    for gi, g in enumerate(GROUPS):
        it = frames(g, n, rng=(seed, gi))
        for k, fr in enumerate(it if progress_bar is None else progress_bar(it, total=n, desc=g)):
            rows.append(_answer_row(g, fr.truth, locs[fr.field].locate, fr.image, heading_deg=fr.prior_deg,
                                    rng=(seed, gi, k)))
    return rows


def bench_rows(n: int, *, seed: int, progress_bar: Any = None) -> list[dict[str, Any]]:
    """The frames of ``mapmatch bench --plugin soccer_field --frames n --seed seed`` (the
    default camera, jittered as on a walking robot, with its compass), each located once;
    one row per frame in the group ``"bench"`` (the ordinary frames a calibration is also
    fitted on, beside the integrity groups')."""
    from .config import BenchConfig
    from .frames import FrameWorker, make_match

    cfg = BenchConfig(frames=n, seed=seed)
    worker = FrameWorker(cfg)  # the bench's own locator and renderer
    loc = worker.locators[cfg.optimisers[0]]
    match = make_match(cfg)
    return [_answer_row("bench", (f.x, f.y, f.heading_deg), loc.locate, worker.render(f), heading_deg=f.prior_deg,
                        rng=f.locate_seed)
            for f in (match if progress_bar is None else progress_bar(match, total=len(match), desc="bench"))]


def track_rows(n: int, *, seed: int, progress_bar: Any = None,
               told_sigma: tuple[float, float] | None = None) -> list[dict[str, Any]]:
    """Every tracked group: the same simulated match of ``n`` frames, tracked as it is, with
    no odometry (every frame, and every fourth frame: a faster robot), with an odometry
    outlier every 100 frames, and with another camera's frame every 50 frames; one row per
    frame (the locator told the camera of :func:`told_camera`)."""
    from mapmatch.locator import Locator
    from mapmatch.tracking import Tracker

    from .config import BenchConfig
    from .frames import FrameWorker, make_match

    cfg = BenchConfig(frames=n, seed=seed, track=True, kidnaps=0)
    match = make_match(cfg)
    worker = FrameWorker(cfg, locate=False)
    images = [worker.render(f) for f in match]
    gen = np.random.default_rng((seed, 99))
    others = [_something_else(gen, default_camera())[0] for _ in range(max(1, n // 50))]
    loc = Locator("soccer_field", camera=told_camera(told_sigma))
    rows = []
    for g in TRACK_GROUPS:
        tr = Tracker(loc, rng=seed)
        # every fourth frame: the robot moves ~10 cm and turns up to ~15° between frames
        index = range(0, n, 4) if g == "track_no_odometry_fast" else range(n)
        bar = index if progress_bar is None else progress_bar(index, total=len(index), desc=g)
        for i in bar:
            f, img, odo = match[i], images[i], match[i].odometry
            if g in ("track_no_odometry", "track_no_odometry_fast"):
                odo = None
            elif g == "track_odometry_outliers" and i % 100 == 50 and odo is not None:
                odo = (float(gen.uniform(2.0, 50.0)), float(gen.uniform(-5, 5)), float(gen.uniform(-90, 90)))
            elif g == "track_other_camera" and i % 50 == 25:
                img = others[(i // 50) % len(others)]
            rows.append(_answer_row(g, (f.x, f.y, f.heading_deg), tr.step, img, heading_deg=f.prior_deg,
                                    odometry=odo, timestamp=f.t_s, rng=(seed, i)))
    return rows


def run_integrity(cfg: Any) -> dict[str, Any]:
    """``mapmatch bench --plugin soccer_field --integrity``: every group, the report files."""
    from mapmatch.bench.integrity import integrity_markdown, summarise_integrity
    from mapmatch.bench.progress import progress
    from mapmatch.bench.report import write_report

    per_group = max(1, cfg.frames // len(GROUPS))
    told = cfg.told_sigma
    rows = single_rows(per_group, seed=cfg.seed, progress_bar=progress, told_sigma=told)
    rows += track_rows(max(100, cfg.frames // 2), seed=cfg.seed, progress_bar=progress, told_sigma=told)
    summary = summarise_integrity(rows, ordinary=("ordinary", "track_ordinary"),
                                  modes=("ordinary", "track_ordinary", "track_no_odometry"))
    summary["settings"] = {"frames_per_group": per_group, "tracked_frames": max(100, cfg.frames // 2),
                           "seed": cfg.seed, "told_sigma": None if told is None else list(told)}
    command = (f"mapmatch bench --plugin soccer_field --integrity --frames {cfg.frames} --seed {cfg.seed}"
               + ("" if told is None else f" --told-sigma {told[0]:g} {told[1]:g}") + f" --out {cfg.out}")
    md = integrity_markdown(summary, title="soccer_field: integrity", command=command)
    paths = write_report(cfg.out, markdown=md, data={**summary, "rows": rows}, name="integrity")
    summary["markdown_path"] = str(paths["markdown"])
    return summary
