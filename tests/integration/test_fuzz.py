"""Property-based hardening: bad input raises mapmatch's own errors, never anything else.

Each property is a plain ``check_*`` function plus a strategy, so that the default suite
runs a few examples of each (fast), ``test_fuzz_10000`` (``-m slow``) runs a bounded
10 000-example campaign, and ``benchmarks/fuzz.py`` runs that campaign and prints counts.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mapmatch import Locator, MapmatchError, load_camera
from mapmatch.geometry import Camera
from mapmatch.grid import MapGrid
from mapmatch.heading import HoughHeading
from mapmatch.imageio import check_image, read_image
from mapmatch.matcher import Matcher, MatchSettings
from mapmatch.search import ParticleSwarm
from mapmatch.features import GroundRectifier
from mapmatch.tracking import Tracker

BASE_CAMERA = {"width": 64, "height": 48, "fx": 32.0, "fy": 32.0, "cx": 31.5, "cy": 23.5,
               "height_m": 0.6, "tilt_deg": 30.0, "roll_deg": 0.0, "dist": [0.0] * 5}
KEYS = list(BASE_CAMERA) + ["fov", "", "WIDTH", "k1", "height_sigma_m", "tilt_sigma_deg", "roll_sigma_deg",
                            "focal_sigma_px"]

# Core crashes found by this file and reported (not fixed here: core is not this file's).
# Their inputs are kept out of the properties unless MAPMATCH_FUZZ_KNOWN=1, and each has
# a regression test below (the bugs were fixed in the core).
INCLUDE_KNOWN = os.environ.get("MAPMATCH_FUZZ_KNOWN", "1") == "1"  # the known bugs are fixed: fuzz them too


def _known_grey_frame(image: Any) -> bool:
    """Bug 1: a 2-D (grey) image passes check_image, then cv2.cvtColor(BGR2HSV) raises cv2.error."""
    return isinstance(image, np.ndarray) and (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1))


def _known_bounds_shape(bounds: Any) -> bool:
    """Bug 2: MapGrid.from_features(search_bounds=<not 4 numbers>) raises ValueError (reshape)."""
    return bounds is not None and np.asarray(bounds).size != 4


def _known_null_path(d: Any) -> bool:
    """Bug 3: load_camera("a\\x00b") raises ValueError (embedded null byte) from Camera.from_file."""
    return isinstance(d, str) and "\x00" in d


def _known_tiny_cell(cell_m: Any) -> bool:
    """Bug 4: a map with a tiny cell_m (1e-100) builds, then Fitness pads by radius / cell_m cells
    and np.pad raises TypeError (inf) or the allocation MemoryError."""
    return isinstance(cell_m, float) and 0.0 < cell_m < 1e-3


def _known_bad_power(power: Any) -> bool:
    """Bug 6: MapGrid.from_features(power=-1) is accepted and gives w > 1 (eq. 8 needs power > 0)."""
    return isinstance(power, float) and math.isfinite(power) and power <= 0.0


# Bug 5: read_image lets cv2.error out of cv2.imdecode on a BMP whose header claims a huge
# width (CV_IO_MAX_IMAGE_WIDTH assertion); caught below unless INCLUDE_KNOWN.


# ------------------------------------------------------------------ strategies
weird = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**12, 10**12), st.booleans(), st.none(),
    st.text(max_size=5), st.lists(st.floats(allow_nan=True), max_size=15), st.dictionaries(st.text(max_size=2),
                                                                                           st.integers(), max_size=2),
)
plausible = st.one_of(st.floats(-1e4, 1e4), st.integers(-10, 5000), st.sampled_from([0, 1, 2, 90, 90.0001, -90]))


@st.composite
def camera_dicts(draw) -> Any:
    """Mostly near-valid camera dicts: keys dropped, added, or set to odd values."""
    if draw(st.integers(0, 20)) == 0:
        return draw(weird)  # not even a mapping
    d: dict[Any, Any] = dict(BASE_CAMERA)
    for k in draw(st.lists(st.sampled_from(KEYS), max_size=4)):
        action = draw(st.integers(0, 3))
        if action == 0:
            d.pop(k, None)
        elif action == 1:
            d[k] = draw(weird)
        else:
            d[k] = draw(plausible)
    return d


@st.composite
def image_bytes(draw) -> bytes:
    """Random bytes, or a real PNG/JPEG truncated or with flipped bytes."""
    kind = draw(st.integers(0, 2))
    if kind == 0:
        return draw(st.binary(max_size=2048))
    h, w = draw(st.integers(1, 24)), draw(st.integers(1, 24))
    img = np.asarray(draw(st.lists(st.integers(0, 255), min_size=h * w * 3, max_size=h * w * 3)), np.uint8)
    ext = draw(st.sampled_from([".png", ".jpg", ".bmp", ".tif"]))
    ok, buf = cv2.imencode(ext, img.reshape(h, w, 3))
    data = bytearray(buf.tobytes())
    if kind == 2 and data:
        cut = draw(st.integers(0, len(data)))
        data = data[:cut]
        for _ in range(draw(st.integers(0, 8))):
            if data:
                i = draw(st.integers(0, len(data) - 1))
                data[i] = draw(st.integers(0, 255))
    return bytes(data)


DTYPES = [np.uint8, np.uint16, np.int8, np.int32, np.int64, np.float16, np.float32, np.float64, np.bool_,
          np.complex64]


@st.composite
def arrays(draw, shapes=None) -> Any:
    """Arrays of many dtypes and shapes (and a few non-arrays)."""
    if draw(st.integers(0, 15)) == 0:
        return draw(st.one_of(weird, st.lists(st.lists(st.integers(0, 255), max_size=3), max_size=3)))
    dtype = draw(st.sampled_from(DTYPES))
    shape = draw(shapes if shapes is not None else hnp.array_shapes(min_dims=0, max_dims=4, min_side=0,
                                                                        max_side=6))
    return draw(hnp.arrays(dtype, shape))


@st.composite
def frames(draw) -> Any:
    """Images for the 640 × 480 soccer camera: random, corrupted rendered, wrong shapes."""
    kind = draw(st.integers(0, 3))
    if kind == 0:
        return draw(arrays())
    if kind == 1:  # right size, odd dtype / constant content
        dtype = draw(st.sampled_from([np.uint8, np.uint16, np.float32, np.float64, np.int16]))
        value = draw(st.floats(allow_nan=True, allow_infinity=True, width=32))
        chans = draw(st.sampled_from([(), (1,), (3,), (4,), (2,)]))
        with np.errstate(invalid="ignore"):
            return np.full((480, 640) + chans, value).astype(dtype)
    img = sample_frame().copy()
    gen = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    for _ in range(draw(st.integers(0, 4))):  # random blocks of noise, white or black
        r, c = gen.integers(0, 480), gen.integers(0, 640)
        img[r:r + gen.integers(1, 300), c:c + gen.integers(1, 300)] = gen.integers(0, 256, 3)
    if kind == 3:
        img = img[:, :, ::-1] if draw(st.booleans()) else cv2.flip(img, -1)
    return np.ascontiguousarray(img)


headings = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                     st.sampled_from([None, "40", "north", [1.0], np.float32("nan"), np.inf, 1e308]))


@lru_cache(maxsize=1)
def locator() -> Locator:
    return Locator("soccer_field")


@lru_cache(maxsize=1)
def sample_frame() -> np.ndarray:
    from mapmatch_soccer_field.plugin import default_camera, render

    return render(default_camera(), x=1.0, y=-0.5, heading_deg=30.0, rng=0)


# ------------------------------------------------------------------ properties
def check_camera(d: Any) -> None:
    """A camera dict either loads (and round-trips) or raises CameraError."""
    if not INCLUDE_KNOWN and _known_null_path(d):
        return
    try:
        cam = load_camera(d)
    except MapmatchError:
        return
    assert load_camera(cam.to_dict()) == cam
    g, ok = cam.pixels_to_ground(np.array([[cam.cx, cam.height - 1.0]]), max_range_m=1e6)
    assert g.shape == (1, 2) and ok.shape == (1,)


def check_camera_file(text: str) -> None:
    """Any ``camera.json`` text loads or raises CameraError."""
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "camera.json"
        p.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            load_camera(p)
        except MapmatchError:
            pass


def check_read_image(data: bytes, suffix: str) -> None:
    """Any file content reads as BGR/grey uint8 or raises ImageError."""
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"frame{suffix}"
        p.write_bytes(data)
        try:
            img = read_image(p)
        except MapmatchError:
            return
        except cv2.error:
            if INCLUDE_KNOWN:
                raise
            return
    assert img.dtype == np.uint8 and img.ndim in (2, 3) and img.size > 0


def check_check_image(a: Any) -> None:
    """Any in-memory object becomes a BGR/grey uint8 image or raises ImageError, unmodified."""
    before = a.copy() if isinstance(a, np.ndarray) else None
    try:
        out = check_image(a)
    except MapmatchError:
        return
    finally:
        if before is not None:
            np.testing.assert_array_equal(a, before)  # never modified
    assert out.dtype == np.uint8 and (out.ndim == 2 or (out.ndim == 3 and out.shape[2] == 3))


def check_locate(image: Any, heading: Any, seed: int) -> None:
    """Locator.locate gives a sane pose or raises a MapmatchError."""
    if not INCLUDE_KNOWN and _known_grey_frame(image):
        return
    try:
        r = locator().locate(image, heading_deg=heading, rng=seed)
    except MapmatchError:
        return
    assert -1.0 - 1e-9 <= r.score <= 1.0 + 1e-9 and r.evaluations > 0
    if not r.found:  # "not found" is an answer: no pose that looks real, no trust
        assert math.isnan(r.x) and math.isnan(r.y) and r.covariance is None and r.confidence == 0 and not r.confident
        return
    assert math.isfinite(r.x) and math.isfinite(r.y) and -180.0 < r.heading_deg <= 180.0


@dataclass(frozen=True)
class _FixedMap:
    grid_: MapGrid

    def grid(self) -> MapGrid:
        return self.grid_


def check_map(features: np.ndarray, cell_m: float, origin: tuple, bounds: Any, max_d: float, power: float,
              heading: float) -> None:
    """Random small maps build (w in [−1, 1]) or raise MapError; locating on them never crashes."""
    if not INCLUDE_KNOWN and (_known_bounds_shape(bounds) or _known_tiny_cell(cell_m)
                              or _known_bad_power(power)):
        return
    try:
        grid = MapGrid.from_features(features, cell_m=cell_m, origin=origin, search_bounds=bounds,
                                     max_d=max_d, power=power)
    except MapmatchError:
        return
    w = grid.weights
    assert w.shape == features.shape and np.isfinite(w).all() and w.min() >= -1 and w.max() <= 1
    from mapmatch_soccer_field.extract import LineExtractor

    try:
        m = Matcher(Camera.from_dict(_SOCCER_CAMERA), _FixedMap(grid), LineExtractor(),
                    GroundRectifier(max_range_m=4.5), HoughHeading(symmetry_deg=90.0),
                    ParticleSwarm(particles=6, iterations=3), MatchSettings(max_points=300))
        r = m.locate(sample_frame(), heading_deg=heading, rng=0)
    except MapmatchError:
        return
    assert math.isfinite(r.x) and math.isfinite(r.y) and math.isfinite(r.score)


_SOCCER_CAMERA = {"width": 640, "height": 480, "fx": 320.0, "fy": 320.0, "cx": 319.5, "cy": 239.5,
                  "height_m": 0.6, "tilt_deg": 30.0}


def check_tracker(steps: list) -> None:
    """A tracker fed odd headings, odometry and timestamps keeps raising only MapmatchError."""
    tr = Tracker(locator(), rng=0, particles=4, iterations=2)
    for heading, odometry, sigma, t in steps:
        try:
            r = tr.step(sample_frame(), heading_deg=heading, odometry=odometry, heading_sigma_deg=sigma, timestamp=t)
        except MapmatchError:
            continue
        assert r.mode in ("track", "global", "predict")
        if r.mode == "predict" or not r.found:  # nothing matched: the prediction, or no pose at all
            assert not r.confident
            continue
        assert len(r.hypotheses) >= 1 and math.isfinite(r.x) and math.isfinite(r.y)


def check_polish(image: Any, pose: Any, attitude: Any, tracking: bool) -> None:
    """The tracker's look (observe with an attitude, the half-size extractor) and the
    polish from a given pose give a sane pose or raise a MapmatchError; the image is
    never modified."""
    if not INCLUDE_KNOWN and _known_grey_frame(image):
        return
    before = image.copy() if isinstance(image, np.ndarray) else None
    m = locator().matcher
    try:
        obs = m.observe(image, attitude=attitude, tracking=tracking)
        r = m.polish(image, pose=pose, observed=obs)
    except MapmatchError:
        return
    finally:
        if before is not None:
            np.testing.assert_array_equal(image, before)
    assert math.isfinite(r.x) and math.isfinite(r.y) and -180.0 < r.heading_deg <= 180.0
    assert -1.0 - 1e-9 <= r.score <= 1.0 + 1e-9 and np.isfinite(r.covariance).all()


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)
poses = st.one_of(st.tuples(st.floats(-6, 6), st.floats(-4, 4), st.floats(-360, 360)),
                  st.tuples(finite_or_not, finite_or_not, finite_or_not),
                  st.lists(st.one_of(st.floats(-5, 5), st.text(max_size=3), st.none()), max_size=4),
                  st.sampled_from(["centre", None, 3.0]))
attitudes = st.one_of(st.none(), st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
                      st.tuples(finite_or_not, finite_or_not), st.lists(st.floats(-3, 3), max_size=3),
                      st.sampled_from(["level", 0.5]))
odometries = st.one_of(st.none(), st.tuples(finite_or_not, finite_or_not, finite_or_not),
                       st.lists(st.floats(-1, 1), max_size=4), st.just("forward"))
sigmas = st.one_of(st.none(), st.floats(0, 360), st.just(float("nan")))
# seconds: steady, jumping (a gap), backwards, not finite, not numbers
timestamps = st.one_of(st.none(), st.floats(-1e6, 1e6), finite_or_not, st.text(max_size=3), st.just([1.0]))
# an IMU's (tilt, roll): near the camera's 30°, anywhere, not numbers, the wrong length
readings = st.one_of(st.none(), st.tuples(st.floats(25, 35), st.floats(-5, 5)),
                     st.tuples(finite_or_not, finite_or_not), st.lists(st.floats(-90, 90), max_size=3),
                     st.sampled_from(["level", 30.0, (30.0, None)]))
reading_sigmas = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.5, None, "0.5", -1.0]))


def check_reading(attitude: Any, sigma: Any, track: bool) -> None:
    """An attitude reading of any kind, to ``Locator.locate`` or ``Tracker.step``: a sane pose
    or a MapmatchError."""
    try:
        if track:
            r = Tracker(locator(), rng=0, particles=4, iterations=2).step(
                sample_frame(), heading_deg=40.0, attitude_deg=attitude, attitude_sigma_deg=sigma)
        else:
            r = locator().locate(sample_frame(), heading_deg=40.0, rng=0, attitude_deg=attitude,
                                 attitude_sigma_deg=sigma)
    except MapmatchError:
        return
    if not r.found or getattr(r, "mode", "") == "predict":  # nothing matched: no pose, or the prediction
        assert not r.confident
        return
    assert math.isfinite(r.x) and math.isfinite(r.y) and math.isfinite(r.heading_deg)


# ------------------------------------------------------------------ the command line
@lru_cache(maxsize=1)
def cli_files() -> dict[str, str]:
    """Files a fuzzed command line names: a real frame and camera, junk, an empty file, a
    folder, a path that does not exist (made once per process in a temporary folder)."""
    d = Path(tempfile.mkdtemp(prefix="mapmatch-fuzz-"))
    cv2.imwrite(str(d / "frame.png"), sample_frame())
    from mapmatch_soccer_field.plugin import default_camera

    (d / "camera.json").write_text(json.dumps(load_camera(default_camera()).to_dict()))
    (d / "huge.json").write_text('{"width": ' + "9" * 5000 + "}")
    (d / "deep.json").write_text("[" * 5000 + "]" * 5000)
    (d / "junk.png").write_bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    (d / "junk.tif").write_bytes(b"II*\x00" + bytes(200))
    (d / "empty.png").write_bytes(b"")
    (d / "frames").mkdir()
    cv2.imwrite(str(d / "frames" / "a.png"), sample_frame())
    (d / "frames" / "b.png").write_bytes(b"not a png")
    (d / "log.jsonl").write_text('{"heading_deg": 10}\n{"odometry": [1, 2]}\nnot json\n')
    return {"frame": str(d / "frame.png"), "camera": str(d / "camera.json"), "huge": str(d / "huge.json"),
            "deep": str(d / "deep.json"), "junk": str(d / "junk.png"), "tif": str(d / "junk.tif"),
            "empty": str(d / "empty.png"), "dir": str(d / "frames"), "glob": str(d / "frames" / "*.png"),
            "missing": str(d / "none.png"), "log": str(d / "log.jsonl"), "out": str(d / "out"),
            "outfile": str(d / "frame.png"), "xyz": str(d / "x.xyz"), "nul": "a\x00b"}


_NUMBERS = ["0", "-1", "1", "45", "-30.5", "nan", "inf", "-inf", "1e308", "abc", "", "9" * 400, "0x10", "1_000"]


def _file(*keys: str) -> Any:
    return st.sampled_from(keys).map(lambda k: cli_files()[k])


_num = st.sampled_from(_NUMBERS)
_OPTION_KEYS = ["field", "map", "crs", "candidates", "coarse_factor", "heading_step_deg", "heading_range_deg",
                "miss", "max_points", "cell_m", "power", "beta", "bogus", "prior_radius_m", "dem", "allow_vrt"]
_option = st.tuples(st.sampled_from(_OPTION_KEYS), st.sampled_from(_NUMBERS + ["true", "[1,2]", "null", "\"x\"",
                                                                            "spl", "kidsize", "local", "EPSG:3857"]))
_tracker_option = st.tuples(st.sampled_from(["lost_score", "box_m", "bogus", "recheck_every", "fuse"]),
                            st.sampled_from(_NUMBERS + ["true", "null"]))
_FLAGS: dict[str, dict[str, Any]] = {
    "locate": {"--plugin": st.sampled_from(["soccer_field", "aerial", "golf", ""]),
               "--image": _file("frame", "junk", "empty", "dir", "missing", "tif", "nul"),
               "--images": _file("dir", "glob", "missing", "junk"),
               "--camera": _file("camera", "huge", "deep", "junk", "missing", "dir"),
               "--map": _file("tif", "missing", "junk") | st.just("demo"),
               "--heading-deg": _num, "--seed": _num, "--optimiser": st.sampled_from(["pso", "exhaustive", "ga"]),
               "--preset": st.sampled_from(["default", "paper", "x"]), "--json": None, "--geojson": None,
               "--track": None, "--attitude-deg": st.tuples(_num, _num), "--attitude-sigma-deg": _num,
               "--frame-data": _file("log", "missing", "junk"), "--prior-lat": _num, "--prior-lon": _num,
               "--prior-radius-m": _num, "--field": st.sampled_from(["spl", "kidsize", "x"])},
    "render": {"--plugin": st.sampled_from(["soccer_field", "aerial", "golf"]), "--x": _num, "--y": _num,
               "--lat": _num, "--lon": _num, "--heading-deg": _num, "--seed": _num,
               "-o": _file("out", "xyz", "dir", "missing") | st.just("/nonexistent/x.png"),
               "--camera": _file("camera", "huge", "junk")},
    "plugins": {"--json": None},
    "bench": {"--plugin": st.sampled_from(["soccer_field", "aerial"]), "--frames": st.sampled_from(["0", "-1", "abc",
              "1"]), "--seed": _num, "--out": _file("out", "outfile"), "--track": None,
              "--optimiser": st.sampled_from(["pso", "both", "x"]), "--workers": st.sampled_from(["0", "-3", "abc"])},
    "batch": {"--images": _file("glob", "missing", "junk"), "--camera": _file("camera", "junk"),
              "--heading-deg": _num, "--out": _file("outfile", "xyz", "missing"),
              "--workers": st.sampled_from(["0", "-1", "abc"])},
}


@st.composite
def command_lines(draw) -> list[str]:
    """A ``mapmatch`` command line: a command, some of its options with odd values, ``-O``/``-T``."""
    cmd = draw(st.sampled_from(list(_FLAGS) + ["", "--version", "frobnicate"]))
    argv = [cmd] if cmd else []
    flags = _FLAGS.get(cmd, {})
    for flag in draw(st.lists(st.sampled_from(sorted(flags)), max_size=6, unique=True)) if flags else []:
        value = flags[flag]
        argv.append(flag)
        if value is not None:
            v = draw(value)
            argv.extend(v if isinstance(v, tuple) else [v])
    if cmd in ("locate", "render", "batch"):
        for k, v in draw(st.lists(_option, max_size=2)):
            argv += ["-O", f"{k}={v}"]
    if cmd == "locate":
        for k, v in draw(st.lists(_tracker_option, max_size=1)):
            argv += ["-T", f"{k}={v}"]
    if cmd == "locate" and "--image" not in argv and "--images" not in argv and draw(st.integers(0, 9)) > 0:
        argv += ["--image", cli_files()["junk"]]  # most runs: no 1.5 s sample render
    if cmd == "bench" and "--frames" not in argv:
        argv += ["--frames", "0"]  # a bench is a long run by design; its arguments are what is fuzzed
    return argv


def _one_line_errors(argv: list[str], code: Any, err: str) -> None:
    assert "Traceback" not in err and "internal error" not in err, (argv, err[-2000:])
    assert code in (0, 1, 2), (argv, code, err[-2000:])
    if code == 2:
        errors = [ln for ln in err.splitlines() if ": error:" in ln]
        assert len(errors) == 1 and errors[0].startswith("mapmatch"), (argv, err[-2000:])


def check_cli(argv: list[str]) -> None:
    """Any command line ends with exit status 0, 1 or 2; a 2 has exactly one error line."""
    import contextlib
    import io

    from mapmatch.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: --help, --version, a bad argument
            code = exc.code if isinstance(exc.code, int) else 2
    _one_line_errors(argv, code, err.getvalue())


def check_cli_process(argv: list[str]) -> None:
    """As :func:`check_cli`, through a real ``python -m mapmatch`` process."""
    import subprocess
    import sys

    argv = [a for a in argv if "\x00" not in a]  # a NUL cannot be an argument of a process
    p = subprocess.run([sys.executable, "-m", "mapmatch", *argv], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "MAPMATCH_DEBUG": ""})
    _one_line_errors(argv, p.returncode, p.stderr)


_PLUGIN_OPTION_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.lists(st.floats(-1e3, 1e3), max_size=4), st.sampled_from([10**400, -(10**400), "demo",
                                                                                      "local", "EPSG:3857", [1, 2, 3]]))


def _plugin_options() -> list[tuple[str, str]]:
    from mapmatch.plugins import make_registry

    reg = make_registry()
    return [(name, key) for name, m in sorted(reg.maps().items()) for key in [*m.options, "bogus"]]


def check_plugin_option(which: tuple[str, str], value: Any) -> None:
    """Every ``-O`` option of every plugin, any value: a Locator, or a MapmatchError."""
    plugin, key = which
    try:
        Locator(plugin, **{key: value})
    except MapmatchError:
        pass


@dataclass
class Property:
    """A checked property: its strategies, default-run and campaign example counts."""

    check: Callable[..., None]
    strategies: tuple
    quick: int
    campaign: int
    ran: list = field(default_factory=list)


PROPERTIES: dict[str, Property] = {
    "camera_dict": Property(check_camera, (camera_dicts(),), 60, 3000),
    "camera_file": Property(check_camera_file, (st.one_of(
        st.text(max_size=200), st.builds(json.dumps, camera_dicts()),
        st.builds(lambda d: json.dumps(d)[:-3], camera_dicts())),), 20, 800),
    "read_image": Property(check_read_image, (image_bytes(), st.sampled_from([".png", ".jpg", "", ".txt"])), 30,
                           1600),
    "check_image": Property(check_check_image, (arrays(),), 60, 1400),
    "map_grid": Property(check_map, (
        hnp.arrays(np.bool_, hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=24)),
        st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.05, 0.1, 0.5])),
        st.tuples(st.one_of(finite_or_not, st.floats(-10, 10)), st.one_of(finite_or_not, st.floats(-10, 10))),
        st.one_of(st.none(), hnp.arrays(np.float64, st.sampled_from([(2, 2), (4,), (2, 3)]),
                                        elements=st.floats(-20, 20) | finite_or_not)),
        st.one_of(st.sampled_from([10.0, 1.0]), finite_or_not),
        st.one_of(st.sampled_from([4.0, 1.0]), finite_or_not),
        st.floats(-720, 720)), 15, 1400),
    "locate": Property(check_locate, (frames(), headings, st.integers(0, 2**31)), 12, 900),
    "polish": Property(check_polish, (frames(), poses, attitudes, st.booleans()), 12, 600),
    "reading": Property(check_reading, (readings, reading_sigmas, st.booleans()), 12, 600),
    "cli": Property(check_cli, (command_lines(),), 15, 500),
    "cli_process": Property(check_cli_process, (command_lines(),), 2, 40),
    "plugin_option": Property(check_plugin_option, (st.sampled_from(_plugin_options()), _PLUGIN_OPTION_VALUES), 20,
                              600),
    "tracker": Property(check_tracker, (st.lists(st.tuples(headings, odometries, sigmas, timestamps), min_size=1,
                                                 max_size=3),), 4, 300),
}


def run_property(name: str, max_examples: int, *, seed: int = 0, count: list | None = None) -> int:
    """Run one property for up to ``max_examples`` examples; returns how many ran.

    Raises whatever the first (shrunk) failing example raised; ``count[0]`` (if given)
    holds the number of examples run, failing ones included.
    """
    prop = PROPERTIES[name]
    count = count if count is not None else [0]
    count[0] = 0

    def body(args: tuple) -> None:
        count[0] += 1
        prop.check(*args)

    test = settings(max_examples=max_examples, deadline=None, database=None, derandomize=False,
                    suppress_health_check=list(HealthCheck), print_blob=True)(given(st.tuples(*prop.strategies))(body))
    from hypothesis import seed as hseed

    hseed(seed)(test)()
    return count[0]


@pytest.mark.parametrize("name", list(PROPERTIES))
def test_property(name):
    n = run_property(name, PROPERTIES[name].quick)
    assert n >= 1


def test_known_bad_inputs_raise_mapmatch_errors():
    """Pinned examples of each kind (so a regression shows without hypothesis' luck)."""
    for d in ({}, {**BASE_CAMERA, "width": float("nan")}, {**BASE_CAMERA, "fov": 60}, [], "camera",
              {**BASE_CAMERA, "tilt_deg": -90}, {**BASE_CAMERA, "dist": [float("inf")] * 5}):
        with pytest.raises(MapmatchError):
            load_camera(d)
    for a in (np.zeros((0, 3)), np.zeros((4, 4, 2)), np.full((4, 4), np.nan), np.zeros((4, 4), np.int32), None):
        with pytest.raises(MapmatchError):
            check_image(a)
    for h in (float("nan"), float("inf"), "north"):  # None is no compass: every heading is searched
        with pytest.raises(MapmatchError):
            locator().locate(sample_frame(), heading_deg=h, rng=0)
    with pytest.raises(MapmatchError):
        MapGrid.from_features(np.zeros((3, 3), bool), cell_m=0.1, origin=(0, 0))
    with pytest.raises(MapmatchError):
        MapGrid.from_features(np.ones((3, 3), bool), cell_m=float("nan"), origin=(0, 0))


def test_known_bug_grey_image_raises_mapmatch_error():
    try:
        locator().locate(np.zeros((480, 640), np.uint8), heading_deg=0.0, rng=0)
    except MapmatchError:
        pass


def test_known_bug_search_bounds_shape_raises_map_error():
    with pytest.raises(MapmatchError):
        MapGrid.from_features(np.ones((1, 1), bool), cell_m=1.0, origin=(0.0, 0.0), search_bounds=np.zeros((2, 3)))


def test_known_bug_null_byte_camera_path():
    with pytest.raises(MapmatchError):
        load_camera("camera\x00.json")


def test_known_bug_tiny_cell_size():
    from mapmatch.fitness import Fitness

    with pytest.raises(MapmatchError):
        grid = MapGrid.from_features(np.ones((1, 1), bool), cell_m=1e-100, origin=(0.0, 0.0))
        Fitness(grid, np.array([[1.0, 0.0]]), heading_deg=0.0, radius_m=4.5)


def test_known_bug_bmp_with_huge_width(tmp_path):
    ok, buf = cv2.imencode(".bmp", np.zeros((20, 10, 3), np.uint8))
    data = bytearray(buf.tobytes())
    data[18:22] = (10 + 0x9A0000).to_bytes(4, "little")  # the header's width: 10 → 10 092 554
    (tmp_path / "x.png").write_bytes(bytes(data))
    with pytest.raises(MapmatchError):
        read_image(tmp_path / "x.png")


def test_known_bug_negative_power():
    try:
        g = MapGrid.from_features(np.array([[True, False]]), cell_m=1.0, origin=(0.0, 0.0), power=-1.0)
    except MapmatchError:
        return
    assert g.weights.max() <= 1.0


def fuzz_campaign(total: int = 10_000, *, seed: int = 0) -> dict[str, dict[str, Any]]:
    """Run every property, its share of ``total`` examples; per property: examples, failure."""
    weight = sum(p.campaign for p in PROPERTIES.values())
    out: dict[str, dict[str, Any]] = {}
    for name, prop in PROPERTIES.items():
        n = max(1, round(total * prop.campaign / weight))
        count, failure = [0], None
        try:
            run_property(name, n, seed=seed, count=count)
        except Exception as exc:  # noqa: BLE001 - a campaign reports failures, it does not stop
            failure = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
        out[name] = {"planned": n, "examples": count[0], "failure": failure}
    return out


@pytest.mark.slow
def test_fuzz_10000():
    res = fuzz_campaign(10_000)
    failures = {k: v["failure"] for k, v in res.items() if v["failure"]}
    assert not failures, failures
    assert sum(v["examples"] for v in res.values()) >= 9_000  # hypothesis may stop a small space early
