"""``mapmatch bench --plugin soccer_field --real DIR``: the locator on real NAO images.

The Dutch Nao Team's pictures of 2013 (:mod:`.dnt`; an SPL field of 6 × 4 m, the built-in
``spl2013``), in three parts:

1. **calibration** — camera.json is fitted by :func:`mapmatch.calibration.calibrate` on
   images that are *not* evaluated (:data:`CALIBRATION_IMAGES`, eight of the static images
   with fewer than three annotated features), from a guess of the NAO's data sheet
   (:data:`GUESS`), with each image's head pitch and yaw (the fitted camera is the head's
   mount);
2. **static** — the static images whose annotations list at least three features are located
   one by one: with the placed heading as the compass, and without a compass (right up to
   the field's symmetry, the twin among the hypotheses); each frame's head angles give the
   camera's attitude (``attitude_deg``);
3. **walks** — the two walking sequences are tracked (:class:`~mapmatch.tracking.Tracker`)
   with odometry from the placed poses' differences plus noise, as a robot's would be: the
   first frame with the placed heading as its compass, the others without; the frames are
   ``frame_s`` apart (20 cm of walk: about a second).

Success is the paper's: within 30 cm and 15° of the placed pose.
"""

from __future__ import annotations

import datetime as _dt
import math
import platform
import time
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mapmatch.bench.metrics import SUCCESS_DEG, SUCCESS_M
from mapmatch.bench.report import fmt, md_table, write_report
from mapmatch.calibration import CalibrationResult, calibrate
from mapmatch.errors import MapmatchError
from mapmatch.geometry import Camera, angle_diff_deg, load_camera
from mapmatch.imageio import read_image

from ..field import field_model
from .config import tracker_flags
from .dnt import DntImage, clicked_pose, read_dnt

__all__ = ["CALIBRATION_IMAGES", "GUESS", "FIELD", "RealConfig", "calibrate_dnt", "locate_static", "track_walk",
           "run_real", "static_targets", "seen_camera", "truth_check"]

# the static images the camera is calibrated on: eight with fewer than three annotated
# features (so none of the evaluated ones), each showing two or more lines
CALIBRATION_IMAGES = ("000003", "000007", "000011", "000012", "000015", "000036", "000042", "000054")
# the guess the calibration starts from: a NAO V4's data sheet (60.97° wide: fx = 160 /
# tan 30.5°), about 0.48 m high and 12° down at the images' head pitch (the README's numbers)
GUESS = {"width": 320, "height": 240, "fx": 272.0, "fy": 272.0, "cx": 159.5, "cy": 119.5, "height_m": 0.48,
         "tilt_deg": 12.0}
FIELD = "spl2013"
# 1-σ per axis of a hand-placed pose, metres: the data's README says "a few cm"
PLACED_SIGMA_M = 0.03
# the "1-σ ellipse", as every bench here counts it: Mahalanobis² ≤ 2.30, 68 % of a 2-D Gaussian
_CHI2_1SIGMA = 2.30
MIN_FEATURES = 3


@dataclass(frozen=True)
class RealConfig:
    """A run on the real images.

    Attributes
    ----------
    root : Path
        The ``robocup_dnt2013`` folder.
    out : Path
        Report folder.
    camera : Path or None
        A camera.json of the mount to use instead of calibrating one.
    calibration : tuple of str
        The images the camera is calibrated on (their numbers).
    seed : int
        Seed of the searches and the odometry noise.
    attitude_sigma_deg : float
        1-σ of the head angles' attitude reading, degrees.
    odometry_sigma : (float, float, float)
        Odometry noise per frame: metres, fraction of the step, degrees.
    options : dict
        Locator options (as ``mapmatch locate -O`` takes them), e.g. the extractor's.
    frame_s : float
        The time between the walks' frames, seconds (the tracker's ``frame_s``: its limits of
        a frame's motion). The walks' frames lie 20 cm apart and turn up to 67° at a corner:
        about a second of a NAO's walk, not a video's 80 ms.
    tracker_options : dict
        The walks' :class:`~mapmatch.tracking.TrackerConfig` options by their flat names, over
        the plugin's (``-T``).
    """

    root: Path
    out: Path = Path("bench-real")
    camera: Path | None = None
    calibration: tuple[str, ...] = CALIBRATION_IMAGES
    seed: int = 0
    attitude_sigma_deg: float = 1.0
    odometry_sigma: tuple[float, float, float] = (0.02, 0.1, 2.0)
    options: dict[str, Any] = field(default_factory=dict)
    frame_s: float = 1.0
    tracker_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.frame_s, (int, float)) and math.isfinite(self.frame_s) and self.frame_s > 0):
            raise MapmatchError(f"frame_s must be a positive number of seconds, got {self.frame_s!r}")
        if "frame_s" in self.tracker_options:
            raise MapmatchError("the walks' frame_s is --frame-s (RealConfig.frame_s), not a tracker option")

    def command(self) -> str:
        """The command that reproduces this run."""
        s = f"mapmatch bench --plugin soccer_field --real {self.root} --seed {self.seed} --out {self.out}"
        if self.camera is not None:
            s += f" --camera {self.camera}"
        if self.calibration != CALIBRATION_IMAGES:
            s += f" --calibration-images {','.join(self.calibration)}"
        for k, v in self.options.items():
            s += f" -O {k}={json.dumps(v) if not isinstance(v, str) else v}"
        if self.frame_s != 1.0:
            s += f" --frame-s {self.frame_s:g}"
        return s + tracker_flags(self.tracker_options)


def static_targets(images: Sequence[DntImage]) -> list[DntImage]:
    """The static images whose annotations list at least three features (the evaluated ones)."""
    return [i for i in images if i.set == "static_qvga" and len(i.clicks) >= MIN_FEATURES]


def seen_camera(mount: Camera, images: Sequence[DntImage]) -> Camera:
    """The mount turned by the images' mean head pitch: the camera the locator is built for."""
    pitch = float(np.mean([i.head_deg[0] for i in images]))
    return mount.with_attitude(mount.tilt_deg + pitch, mount.roll_deg)


def calibrate_dnt(images: Sequence[DntImage], names: Sequence[str]) -> CalibrationResult:
    """The mount calibrated on the static images ``names``, from :data:`GUESS`.

    Raises
    ------
    MapmatchError
        When a name is not a static image, or is one of the evaluated images.
    """
    static = {i.name: i for i in images if i.set == "static_qvga"}
    evaluated = {i.name for i in static_targets(images)}
    chosen = []
    for n in names:
        if n not in static:
            raise MapmatchError(f"calibration image {n!r} is not a static image of the set")
        if n in evaluated:
            raise MapmatchError(f"calibration image {n!r} is one of the evaluated images")
        chosen.append(static[n])
    pitch = float(np.mean([i.head_deg[0] for i in chosen]))
    guess = Camera.from_dict({**GUESS, "tilt_deg": GUESS["tilt_deg"] - pitch})  # the mount at head angles 0
    return calibrate("soccer_field", camera=guess, images=[read_image(i.path) for i in chosen],
                     poses=[(i.x, i.y, i.heading_deg) for i in chosen], head_deg=[i.head_deg for i in chosen],
                     field=FIELD)


def _errors(x: float, y: float, h: float, img: DntImage) -> tuple[float, float]:
    return math.hypot(x - img.x, y - img.y), abs(float(angle_diff_deg(h, img.heading_deg)))


def _ok(pe: float, he: float) -> bool:
    return pe <= SUCCESS_M and he <= SUCCESS_DEG


def locate_static(loc: Any, mount: Camera, images: Sequence[DntImage], *, compass: bool, attitude: bool = True,
                  attitude_sigma_deg: float = 1.0, seed: int = 0) -> list[dict[str, Any]]:
    """Locate each image on its own; one record per image.

    Without ``compass`` an answer counts as right when it or one of its hypotheses is within
    30 cm / 15° of the placed pose, or its twin under the field's half turn is (the
    ``twin_*`` columns say which).
    """
    out = []
    for k, img in enumerate(images):
        kw: dict[str, Any] = {}
        if attitude:
            kw = {"attitude_deg": (mount.tilt_deg + img.head_deg[0], mount.roll_deg),
                  "attitude_sigma_deg": attitude_sigma_deg}
        heading = img.heading_deg + img.head_deg[1] if compass else None
        rec: dict[str, Any] = {"image": img.name, "x": img.x, "y": img.y, "heading_deg": img.heading_deg,
                               "features": len(img.clicks)}
        t0 = time.perf_counter()
        try:
            r = loc.locate(read_image(img.path), heading_deg=heading, rng=(seed, k), **kw)
        except MapmatchError as exc:
            rec.update(error=type(exc).__name__, ok=False, wall_ms=1000 * (time.perf_counter() - t0))
            out.append(rec)
            continue
        pe, he = _errors(r.x, r.y, r.heading_deg, img)
        rec.update(ex=r.x, ey=r.y, eh=r.heading_deg, pos_err_m=pe, head_err_deg=he, score=r.score,
                   confident=bool(r.confident), wall_ms=1000 * (time.perf_counter() - t0), ok=_ok(pe, he))
        rec.update(_covariance_fields(r, img, placed=True))
        if not compass:
            hyps = list(getattr(r, "hypotheses", ()) or ())
            twins = [_errors(-h.x, -h.y, h.heading_deg + 180.0, img) for h in [r, *hyps]]
            direct = [_errors(h.x, h.y, h.heading_deg, img) for h in hyps]
            rec["up_to_symmetry"] = any(_ok(*e) for e in [(pe, he), *twins, *direct])
            rec["twin_listed"] = any(_ok(*e) for e in direct + twins[1:]) or _ok(pe, he) and any(
                _ok(*e) for e in twins[1:])
            rec["ambiguous"] = getattr(r, "ambiguous", None)
            rec["ok"] = rec["up_to_symmetry"]
        out.append(rec)
    return out


def track_walk(loc: Any, mount: Camera, images: Sequence[DntImage], *, seed: int = 0,
               odometry_sigma: tuple[float, float, float] = (0.02, 0.1, 2.0), attitude: bool = True,
               attitude_sigma_deg: float = 1.0, compass_first: bool = True,
               start_region: Any = None, **tracker_options: Any) -> list[dict[str, Any]]:
    """Track a walk with noisy odometry from the placed poses' differences; one record per frame.

    The odometry of frame i is the motion from pose i−1 to pose i in the robot frame of pose
    i−1, plus Gaussian noise of ``odometry_sigma`` (metres + a fraction of the step, per
    axis; degrees). The first frame gets the placed heading as its compass
    (``compass_first``), the others none.
    """
    from mapmatch.tracking import Tracker

    gen = np.random.default_rng(seed)
    kw_tr: dict[str, Any] = {} if start_region is None else {"start_region": start_region}
    tr = Tracker(loc, rng=seed, **kw_tr, **tracker_options)
    out = []
    prev = None
    for k, img in enumerate(images):
        odo = None
        if prev is not None:
            c, s = math.cos(math.radians(prev.heading_deg)), math.sin(math.radians(prev.heading_deg))
            dx, dy = img.x - prev.x, img.y - prev.y
            fwd, left = c * dx + s * dy, -s * dx + c * dy
            dth = float(angle_diff_deg(img.heading_deg, prev.heading_deg))
            step = math.hypot(fwd, left)
            sm = odometry_sigma[0] + odometry_sigma[1] * step
            odo = (fwd + gen.normal(0, sm), left + gen.normal(0, sm), dth + gen.normal(0, odometry_sigma[2]))
        kw: dict[str, Any] = {}
        if attitude:
            kw = {"attitude_deg": (mount.tilt_deg + img.head_deg[0], mount.roll_deg),
                  "attitude_sigma_deg": attitude_sigma_deg}
        heading = img.heading_deg + img.head_deg[1] if (compass_first and k == 0) else None
        rec: dict[str, Any] = {"frame": k, "image": img.name, "x": img.x, "y": img.y, "heading_deg": img.heading_deg}
        try:
            r = tr.step(read_image(img.path), heading_deg=heading, odometry=odo, **kw)
            pe, he = _errors(r.x, r.y, r.heading_deg, img)
            rec.update(ex=r.x, ey=r.y, eh=r.heading_deg, pos_err_m=pe, head_err_deg=he, mode=r.mode,
                       reason=r.reason, score=r.score, confident=bool(r.confident), ok=_ok(pe, he))
            rec.update(_covariance_fields(r, img))
        except MapmatchError as exc:
            rec.update(error=f"{type(exc).__name__}: {exc}", ok=False)
        out.append(rec)
        prev = img
    return out


def _covariance_fields(r: Any, img: DntImage, *, placed: bool = False) -> dict[str, Any]:
    """What ``r``'s covariance says of its error against ``img``'s recorded pose: the larger
    1-σ axis (``sigma_m``) and the squared Mahalanobis distance (``mahalanobis2``); with
    ``placed``, that distance again with the placement's own :data:`PLACED_SIGMA_M` per axis
    added, and the protection radius. Empty without a covariance."""
    if r.covariance is None:
        return {}
    cov = np.asarray(r.covariance, float)[:2, :2]
    d = np.array([r.x - img.x, r.y - img.y])
    out = {"sigma_m": float(math.sqrt(max(np.linalg.eigvalsh(cov)))), "mahalanobis2": float(d @ np.linalg.solve(cov, d))}
    if placed:
        out.update(mahalanobis2_placed=float(d @ np.linalg.solve(cov + PLACED_SIGMA_M**2 * np.eye(2), d)),
                   protection_radius_m=r.protection_radius_m)
    return out


def truth_check(mount: Camera, static: Sequence[DntImage], walks: dict[str, Sequence[DntImage]]) -> dict[str, Any]:
    """How far the recorded poses lie from the poses the clicked features give
    (:func:`~.dnt.clicked_pose`, five clicks or more): on the static images (hand-placed
    poses) that distance is the check's own spread; a walk frame whose recorded pose lies
    farther from its clicks than nine in ten static images' do is *doubtful* (its
    interpolated pose, not the locator, is then likely off).

    Returns
    -------
    dict
        ``static``: the static images' distances (``median_m``, ``p90_m``, ``images``);
        ``threshold_m`` (that p90); per walk, per frame name: ``gap_m``, ``dtilt_deg`` (the
        attitude the head's joints do not tell), ``doubtful``.
    """
    field_ = field_model(FIELD)
    gaps = [c.gap_m for c in (clicked_pose(i, field_, mount) for i in static) if c is not None]
    thr = float(np.percentile(gaps, 90)) if gaps else float("inf")
    out: dict[str, Any] = {"static": {"images": len(gaps), "median_m": float(np.median(gaps)) if gaps else float("nan"),
                                      "p90_m": thr}, "threshold_m": thr, "walks": {}}
    for name, seq in walks.items():
        frames = {}
        for img in seq:
            c = clicked_pose(img, field_, mount)
            if c is not None:
                frames[img.name] = {"gap_m": c.gap_m, "dtilt_deg": c.dtilt_deg, "clicks": c.clicks,
                                    "pose": [c.x, c.y, c.heading_deg], "doubtful": bool(c.gap_m > thr)}
        out["walks"][name] = frames
    return out


def _rate(records: Sequence[dict[str, Any]], key: str = "ok") -> float:
    return float(np.mean([bool(r.get(key)) for r in records])) if records else float("nan")


def run_real(cfg: RealConfig) -> dict[str, Any]:
    """Calibrate, locate the static images, track the walks; write ``report.md`` and ``report.json``.

    Raises
    ------
    MapmatchError
        When the folder is not the data set, or a calibration or camera file is bad.
    """
    from mapmatch.locator import Locator

    t0 = time.perf_counter()
    images = read_dnt(cfg.root)
    targets = static_targets(images)
    calib: dict[str, Any] | None = None
    if cfg.camera is not None:
        mount = load_camera(cfg.camera)
    else:
        res = calibrate_dnt(images, cfg.calibration)
        mount = res.camera
        calib = res.to_dict()
        calib["images"] = list(cfg.calibration)
    loc = Locator("soccer_field", camera=seen_camera(mount, targets), field=FIELD, **cfg.options)
    runs = {
        "compass": locate_static(loc, mount, targets, compass=True, attitude_sigma_deg=cfg.attitude_sigma_deg,
                                 seed=cfg.seed),
        "compass, no attitude reading": locate_static(loc, mount, targets, compass=True, attitude=False,
                                                      seed=cfg.seed),
        "no compass": locate_static(loc, mount, targets, compass=False, attitude_sigma_deg=cfg.attitude_sigma_deg,
                                    seed=cfg.seed),
    }
    walks, seqs = {}, {}
    for name in ("straightwalk", "triwalk"):
        seqs[name] = sorted((i for i in images if i.set == name), key=lambda i: i.index)
        walks[name] = track_walk(loc, mount, seqs[name], seed=cfg.seed, odometry_sigma=cfg.odometry_sigma,
                                 attitude_sigma_deg=cfg.attitude_sigma_deg, frame_s=cfg.frame_s,
                                 **cfg.tracker_options)
    check = truth_check(mount, targets, seqs)
    for name, recs in walks.items():
        for r in recs:
            c = check["walks"][name].get(r["image"])
            r["truth_doubtful"] = bool(c and c["doubtful"])
            if c:
                r.update(clicked_gap_m=c["gap_m"], clicked_dtilt_deg=c["dtilt_deg"])
    summary = {
        "settings": {"command": cfg.command(), "field": FIELD, "seed": cfg.seed, "date":
                     _dt.datetime.now().isoformat(timespec="seconds"), "machine": f"{platform.machine()}",
                     "python": platform.python_version(), "wall_s": time.perf_counter() - t0,
                     "attitude_sigma_deg": cfg.attitude_sigma_deg, "odometry_sigma": list(cfg.odometry_sigma),
                     "options": dict(cfg.options), "frame_s": cfg.frame_s,
                     "success": f"position error <= {SUCCESS_M * 100:g} cm and heading error <= {SUCCESS_DEG:g} deg"},
        "camera": mount.to_dict(), "calibration": calib,
        "static": {k: {"frames": len(v), "rate": _rate(v), "median_pos_err_cm": _median_cm(v),
                       "median_wall_ms": float(np.median([r["wall_ms"] for r in v])), **_flags(v),
                       "covariance": _static_covariance(v), "records": v}
                   for k, v in runs.items()},
        "walks": {k: {"frames": len(v), "rate": _rate(v), "median_pos_err_cm": _median_cm(v), **_flags(v),
                      **_confirmed(v), "covariance": _covariance_check(v), "records": v} for k, v in walks.items()},
        "truth_check": {k: v for k, v in check.items() if k != "walks"},
    }
    summary["markdown_path"] = str(write_report(cfg.out, markdown=_markdown(summary), data=summary)["markdown"])
    return summary


def _confirmed(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The walk's rate without the frames whose recorded pose its clicks contradict."""
    kept = [r for r in records if not r.get("truth_doubtful")]
    return {"doubtful": [r["image"] for r in records if r.get("truth_doubtful")], "frames_confirmed": len(kept),
            "rate_confirmed": _rate(kept)}


def _covariance_check(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Whether the reported covariances are honest: the share of frames (all, and those the
    odometry alone predicted) whose truth lies within the 2-σ position ellipse (86 % if calibrated)."""
    have = [r for r in records if r.get("mahalanobis2") is not None]
    pred = [r for r in have if r.get("mode") == "predict"]
    return {"frames": len(have), "inside_2sigma": _share_within(have, "mahalanobis2", 4.0), "predicted": len(pred),
            "predicted_inside_2sigma": _share_within(pred, "mahalanobis2", 4.0)}


def _share_within(records: Sequence[dict[str, Any]], key: str, limit: float) -> float:
    """The share of ``records`` whose ``key`` is at most ``limit`` (NaN for none)."""
    return float(np.mean([r[key] <= limit for r in records])) if records else float("nan")


def _static_covariance(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The covariance of the answers that are themselves right, against the placed poses:
    the share inside the 1-σ ellipse (68 % if honest), the 2-σ one (86 %: the walks' test),
    both again with the placement's own few centimetres (:data:`PLACED_SIGMA_M` per axis)
    added, and inside the protection radius; the median of the ellipse's longer 1-σ axis."""
    # the answer itself right (without a compass, not its twin or another hypothesis)
    rs = [r for r in records if r.get("mahalanobis2") is not None and _ok(r["pos_err_m"], r["head_err_deg"])]
    if not rs:
        return {"answers": 0}
    return {"answers": len(rs), "inside_1sigma": _share_within(rs, "mahalanobis2", _CHI2_1SIGMA),
            "inside_2sigma": _share_within(rs, "mahalanobis2", 4.0),
            "placed_inside_1sigma": _share_within(rs, "mahalanobis2_placed", _CHI2_1SIGMA),
            "placed_inside_2sigma": _share_within(rs, "mahalanobis2_placed", 4.0),
            "inside_protection": float(np.mean([r["pos_err_m"] <= (r["protection_radius_m"] or math.inf) for r in rs])),
            "median_sigma_m": float(np.median([r["sigma_m"] for r in rs]))}


def _flags(records: Sequence[dict[str, Any]]) -> dict[str, int]:
    """How the 'confident' flag fared: wrong answers flagged confident, right ones not."""
    return {"wrong_confident": sum(1 for r in records if not r.get("ok") and r.get("confident")),
            "right_unconfident": sum(1 for r in records if r.get("ok") and not r.get("confident"))}


def _median_cm(records: Sequence[dict[str, Any]]) -> float:
    e = [100 * r["pos_err_m"] for r in records if r.get("ok") and "pos_err_m" in r]
    return float(np.median(e)) if e else float("nan")


def _markdown(s: dict[str, Any]) -> str:
    st = s["settings"]
    L = ["# Soccer field on real NAO images (robocup_dnt2013)", "", f"`{st['command']}`", "",
         f"{st['date']}, {st['machine']}, Python {st['python']}, wall time {st['wall_s']:.0f} s. Field `{st['field']}`; "
         f"success: {st['success']}.", ""]
    c = s["calibration"]
    if c is not None:
        L += ["## Calibration", "", f"Fitted on images {', '.join(c['images'])} (none of them evaluated), from "
              f"the data sheet's guess; the camera is the head's mount (head angles 0).", ""]
        L.append(md_table(["parameter", "value", "1-σ (" + c["uncertainty"] + ")"],
                          [[k, fmt(v), fmt(c["sigma"][k])] for k, v in c["values"].items()]))
        L += ["", f"Line residual: median {100 * c['line_median_m']:.2f} cm, rms {100 * c['line_rms_m']:.2f} cm "
              f"({100 * c['line_inliers']:.0f} % of the points within 12 cm).", ""]
    L += ["## Static images (≥ 3 annotated features)", ""]
    rows = [[k, v["frames"], f"{100 * v['rate']:.1f}", fmt(v["median_pos_err_cm"]), v["wrong_confident"],
             v["right_unconfident"], fmt(v["median_wall_ms"])] for k, v in s["static"].items()]
    L.append(md_table(["mode", "images", "success (%)", "median position error (cm)", "wrong, flagged confident",
                       "right, not confident", "median wall (ms)"], rows))
    L += ["", "Covariance of the right answers against the placed poses (1-σ ellipse: 68 % if honest; 2-σ: 86 %), "
          f"raw / with the placement's own {100 * PLACED_SIGMA_M:g} cm per axis:", ""]
    L.append(md_table(["mode", "answers", "1-σ ellipse (%)", "2-σ ellipse (%)", "protection radius (%)",
                       "median 1-σ, longer axis (cm)"],
                      [[k, c["answers"], f"{100 * c['inside_1sigma']:.0f} / {100 * c['placed_inside_1sigma']:.0f}",
                        f"{100 * c['inside_2sigma']:.0f} / {100 * c['placed_inside_2sigma']:.0f}",
                        f"{100 * c['inside_protection']:.0f}", fmt(100 * c["median_sigma_m"])]
                       for k, v in s["static"].items() if (c := v["covariance"])["answers"]]))
    L += ["", "Without a compass a frame counts when the answer, a hypothesis or its twin under the field's half "
          "turn is right.", "", "## Walks (tracked, odometry from the poses' differences plus noise)", "",
          f"The tracker is told the frames are {st['frame_s']:g} s apart (its `frame_s`); locator options: "
          f"{st['options'] or 'none'}.", ""]
    L.append(md_table(["walk", "frames", "tracked (%)", "median position error (cm)", "wrong, flagged confident",
                       "right, not confident", "frames, truth not doubtful", "tracked of those (%)",
                       "truth in 2-σ ellipse (all / predicted frames)"],
                      [[k, v["frames"], f"{100 * v['rate']:.1f}", fmt(v["median_pos_err_cm"]), v["wrong_confident"],
                        v["right_unconfident"], v["frames_confirmed"], f"{100 * v['rate_confirmed']:.1f}",
                        f"{100 * v['covariance']['inside_2sigma']:.0f} % / "
                        f"{100 * v['covariance']['predicted_inside_2sigma']:.0f} % of {v['covariance']['predicted']}"]
                       for k, v in s["walks"].items()]))
    tc = s["truth_check"]
    L += ["", f"Truth check: the pose the clicked features give (OpenCV's solvePnP, ≥ 5 clicks) lies a median "
          f"{100 * tc['static']['median_m']:.1f} cm from the placed pose on {tc['static']['images']} static images "
          f"(p90 {100 * tc['threshold_m']:.1f} cm); a walk frame farther from its clicks than that p90 is doubtful: "
          + "; ".join(f"{k}: {', '.join(v['doubtful']) or 'none'}" for k, v in s["walks"].items()) + ".", "",
          "| walk | frame | mode | error (cm) | clicks' pose from the recorded (cm) | tilt the joints do not tell (°) |",
          "| --- | --- | --- | --- | --- | --- |"]
    for k, v in s["walks"].items():
        for r in v["records"]:
            L.append(f"| {k} | {r['image']} | {r.get('mode', r.get('error', ''))} | "
                     f"{fmt(100 * r['pos_err_m']) if 'pos_err_m' in r else ''} | "
                     f"{fmt(100 * r['clicked_gap_m']) if 'clicked_gap_m' in r else ''} | "
                     f"{fmt(r['clicked_dtilt_deg']) if 'clicked_dtilt_deg' in r else ''} |")
    L += ["", "## Per image (compass)", ""]
    L.append(md_table(["image", "placed pose", "error (cm, °)", "confident"],
                      [[r["image"], f"{r['x']:.2f}, {r['y']:.2f}, {r['heading_deg']:.0f}",
                        r.get("error") or f"{100 * r['pos_err_m']:.0f}, {r['head_err_deg']:.1f}",
                        r.get("confident", "")] for r in s["static"]["compass"]["records"]]))
    return "\n".join(L) + "\n"
