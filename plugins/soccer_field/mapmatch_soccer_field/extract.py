"""Line pixels of a soccer image: white on green, inside the field's green region."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from mapmatch.geometry import Camera
from mapmatch.errors import MapmatchError, NoFeaturesError
from mapmatch.contracts import FeaturePixels
from ._kernels import line_runs

__all__ = ["LineExtractor", "RunLimits", "line_run_limits"]


@dataclass(frozen=True)
class RunLimits:
    """Longest run of white pixels a painted line can make across itself, per image row.

    Built by :func:`line_run_limits` from the camera. The runs are measured on a
    ``step``-times subsampled mask of rows ``row0`` and below.

    Attributes
    ----------
    row0 : int
        First full-resolution row tested (rows above see the ground beyond range, or sky).
    step : int
        Subsampling of the run test (pixels).
    vertical, horizontal : ndarray of int16, shape (rows,)
        Longest vertical / horizontal run (subsampled pixels) per subsampled row from ``row0``.
    """

    row0: int
    step: int
    vertical: np.ndarray = field(repr=False, compare=False)
    horizontal: np.ndarray = field(repr=False, compare=False)


def line_run_limits(camera: Camera, *, line_width_m: float = 0.05, factor: float = 2.0, slack_px: float = 3.0,
                    max_range_m: float = 5.0, step: int = 2) -> RunLimits:
    """Per-row limits of the "white between green" test for ``camera``.

    A painted line of width ``line_width_m`` lying on the ground, seen by the nominal
    camera at row ``v``, spans at most ``line_width_m / m`` pixels across, where ``m`` is the
    ground distance between neighbouring pixels of that row (horizontally or vertically).
    A run of white pixels longer than ``factor`` times that (plus ``slack_px`` for blur)
    in *both* directions is not a line: a robot, a goal post, a wall, the audience.

    Parameters
    ----------
    camera : Camera
        The nominal camera.
    line_width_m : float, keyword-only
        Width of the paint, metres.
    factor : float, keyword-only
        Allowance for lines seen at an angle and unannounced tilt (the run across a line at
        angle α to a scan direction is 1/cos α times its width; one of the two scans is
        within 45°, so 1.41 would do without tilt).
    slack_px : float, keyword-only
        Added pixels (blur, anti-aliasing).
    max_range_m : float, keyword-only
        Rows whose nearest ground point is farther than this are not tested (no line there
        is used anyway).
    step : int, keyword-only
        Subsampling of the test; 2 keeps it near 1 ms on a 640 × 480 frame.

    Returns
    -------
    RunLimits
    """
    H, W = camera.height, camera.width
    v = np.arange(H, dtype=float)
    cols = np.array([0.0, camera.cx, W - 1.0])
    dist = np.full(H, np.inf)
    m_h = np.full(H, np.inf)
    m_v = np.full(H, np.inf)
    for u in cols:
        here, ok = camera.pixels_to_ground(np.column_stack([np.full(H, u), v]))
        nxt = u + 1.0 if u < W - 1 else u - 1.0
        right, ok_r = camera.pixels_to_ground(np.column_stack([np.full(H, nxt), v]))
        below, ok_b = camera.pixels_to_ground(np.column_stack([np.full(H, u), v + 1]))
        good = ok & ok_r & ok_b
        d = np.where(good, np.hypot(here[:, 0], here[:, 1]), np.inf)
        dist = np.minimum(dist, d)
        m_h = np.minimum(m_h, np.where(good, np.hypot(*(right - here).T), np.inf))
        m_v = np.minimum(m_v, np.where(good, np.hypot(*(below - here).T), np.inf))
    near = np.nonzero(dist <= max_range_m)[0]
    row0 = int(near[0]) if len(near) else H
    rows = np.arange(row0, H, step)

    def limit(m: np.ndarray) -> np.ndarray:
        px = factor * line_width_m / m[rows] + slack_px
        return np.ceil(px / step).astype(np.int16)

    return RunLimits(row0, step, limit(m_v), limit(m_h))


@dataclass(frozen=True)
class LineExtractor:
    """White-on-green line pixels (paper §3.1).

    Steps: HSV thresholds give green (carpet) and white (low saturation, brighter than
    the carpet); the field mask is the convex hull of the green region, so white things
    above the field (goals' nets, walls, audience) are not lines; a small opening removes
    speckle.

    Parameters
    ----------
    green_hue : tuple of int
        OpenCV hue range (0–180) of the carpet.
    green_min_sat : int
        Least saturation of carpet pixels (0–255).
    white_max_sat : int
        Largest saturation of line pixels (0–255).
    white_delta : int
        At most how much brighter (V, 0–255) than the carpet's median a line pixel must be;
        the margin used is 35 % of the room between the carpet and 255, within [15, this].
    min_green_fraction : float
        Fewer green pixels than this fraction of the image means no field in view.
    open_px : int
        Side of the square opening applied to the white mask (0 = none).
    white_test : {"hsv", "min_channel"}
        ``"hsv"``: low saturation and brighter than the carpet (the paper's colour test).
        ``"min_channel"``: the darkest of B, G, R brighter than the carpet's by
        ``min_channel_margin`` of the room up to 255: white paint is bright in every
        channel, green carpet is dark in two, and a far line thinner than a pixel, blended
        with the carpet, keeps half its contrast here while its saturation fails the HSV test.
    min_channel_margin : float
        Fraction of ``255 − carpet`` a ``"min_channel"`` line pixel must exceed the carpet by.
    field_hull : bool
        Keep only white pixels inside the convex hull of the green region (the paper's
        field mask); a white spot on green-looking ground beyond the carpet stays out.
    runs : RunLimits or None
        If set, keep only white pixels on a run of white no longer than a painted line
        can be, vertically or horizontally, that ends in carpet (:func:`line_run_limits`,
        :meth:`_between_green`): lines are white *between green*; robots, posts, walls
        and ad boards are not.
        None: the paper's colour test alone.
    halo_blocks : int
        With ``runs``: also drop white blocks within this many blocks of a white block that
        failed the test. A robot's outline has corners where its runs are short: they
        would pass as paint, right beside the body that did not.
    visible_grow_px : int or None
        If set, report which pixels show the field's ground (``FeaturePixels.visible``:
        carpet or accepted paint, dilated by this many pixels), so that the negative
        evidence ignores what robots and goals hide. None: not reported (the paper).
    carpet_blocks : int or None
        With the ``"min_channel"`` test: judge each of ``carpet_blocks`` blocks across the
        image (square blocks) against its own carpet where that is brighter than the
        image's by more than ``carpet_rise``: a sunlit patch, or carpet seen through a
        goal's net, is not paint, while its brightest pixels would pass the image-wide
        level. None: one level for the whole image.
    carpet_rise : float
        How much brighter (min-channel levels, 0–255) a block's carpet must be than the
        image's to get its own level; a carpet's texture stays below it.
    """

    green_hue: tuple[int, int] = (30, 95)
    green_min_sat: int = 50
    white_max_sat: int = 70
    white_delta: int = 45
    min_green_fraction: float = 0.01
    open_px: int = 2
    white_test: str = "hsv"
    min_channel_margin: float = 0.2
    field_hull: bool = True
    runs: RunLimits | None = None
    halo_blocks: int = 0
    visible_grow_px: int | None = None
    carpet_blocks: int | None = None
    carpet_rise: float = 35.0

    def __post_init__(self) -> None:
        if self.white_test not in ("hsv", "min_channel"):
            raise MapmatchError(f"white_test must be 'hsv' or 'min_channel', got {self.white_test!r}")
        n = self.carpet_blocks
        if n is not None and not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
            raise MapmatchError(f"carpet_blocks must be None or a positive integer, got {n!r}")
        if not (isinstance(self.carpet_rise, (int, float)) and 0.0 <= self.carpet_rise < 255.0):
            raise MapmatchError(f"carpet_rise must be a number of levels in [0, 255), got {self.carpet_rise!r}")

    @classmethod
    def for_camera(cls, camera: Camera, *, white_test: str = "min_channel", open_px: int = 0,
                   halo_blocks: int = 3, visible_grow_px: int | None = 3, carpet_blocks: int | None = None,
                   carpet_rise: float = 35.0, **limits: float) -> "LineExtractor":
        """An extractor with the "white between green" test for ``camera`` (see :func:`line_run_limits`),
        the min-channel white test, no opening (which would erase far lines one pixel thick) and
        a halo of ``halo_blocks`` around what the test rejects, and the visible ground reported."""
        return cls(runs=line_run_limits(camera, **limits), white_test=white_test, open_px=open_px,
                   halo_blocks=halo_blocks, visible_grow_px=visible_grow_px, carpet_blocks=carpet_blocks,
                   carpet_rise=carpet_rise)

    def extract(self, image: np.ndarray) -> FeaturePixels:
        """Line pixels of a BGR image, shape (height, width, 3), uint8.

        Raises
        ------
        NoFeaturesError
            When no green field or no line pixel is in view.
        """
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        # cv2.inRange and friends: one C pass each, far cheaper than numpy boolean algebra
        green = cv2.inRange(hsv, (self.green_hue[0], self.green_min_sat, 25), (self.green_hue[1], 255, 255))
        small = green[::4, ::4]
        if cv2.countNonZero(small) < self.min_green_fraction * small.size:
            raise NoFeaturesError("no green field in view: cannot find line pixels")
        white = self._white(image, hsv, small > 0, green)
        if self.field_hull:
            white = cv2.bitwise_and(white, self._field_mask(green))
        if self.runs is not None:
            white = self._between_green(green, white, self.runs, self.halo_blocks)
        if self.open_px > 1:
            white = cv2.morphologyEx(white, cv2.MORPH_OPEN, np.ones((self.open_px, self.open_px), np.uint8))
        pts = cv2.findNonZero(white)
        if pts is None:
            raise NoFeaturesError("no line pixels found in the image")
        return FeaturePixels(pts.reshape(-1, 2).astype(float), white > 0, self._visible(green, white))

    def _visible(self, green: np.ndarray, lines: np.ndarray) -> np.ndarray | None:
        """Pixels showing the field's ground: carpet or paint, grown by ``visible_grow_px``
        to take in the blurred rims of the lines (None when the option is off)."""
        if self.visible_grow_px is None:
            return None
        ground = cv2.bitwise_or(green, lines)
        if self.visible_grow_px > 0:
            k = 2 * self.visible_grow_px + 1
            ground = cv2.dilate(ground, np.ones((k, k), np.uint8))
        return ground > 0

    def _white(self, image: np.ndarray, hsv: np.ndarray, carpet: np.ndarray, green: np.ndarray) -> np.ndarray:
        """0/255 mask of paint-coloured pixels; ``carpet`` marks green pixels of the 1/16 sample
        and ``green`` (0/255, the image's size) all of them."""
        if self.white_test == "min_channel":
            m = _min_channel(image)
            carpet_m = _median_u8(m[::4, ::4][carpet])
            if self.carpet_blocks:
                levels = self._block_levels(m, green, carpet_m)
                if levels is not None:
                    return cv2.compare(m, levels, cv2.CMP_GE)
            return cv2.inRange(m, int(self._paint_level(carpet_m)), 255)
        carpet_v = _median_u8(hsv[::4, ::4, 2][carpet])  # a 1/16 sample is plenty
        # lines must be brighter than the carpet by a margin that shrinks as the carpet gets
        # brighter (a bright carpet leaves little room below 255 for light-grey paint)
        delta = float(np.clip(0.35 * (255.0 - carpet_v), 15.0, self.white_delta))
        return cv2.inRange(hsv, (0, 0, int(min(carpet_v + delta, 250))), (180, self.white_max_sat, 255))

    def _paint_level(self, carpet_m: float | np.ndarray) -> float | np.ndarray:
        """Least min-channel value of paint over carpet of min-channel ``carpet_m`` (a number
        or an array of them; the callers truncate it to an integer level)."""
        return np.minimum(carpet_m + np.maximum(15.0, self.min_channel_margin * (255.0 - carpet_m)), 250.0)

    def _block_levels(self, m: np.ndarray, green: np.ndarray, carpet_m: float) -> np.ndarray | None:
        """Per-pixel paint levels (uint8, ``m``'s shape) where some block's carpet is brighter
        than ``carpet_m`` by more than ``carpet_rise``; None when none is (one level serves)."""
        H, W = m.shape
        bw = int(self.carpet_blocks)
        bh = max(1, round(bw * H / W))
        g = cv2.resize(green, (bw, bh), interpolation=cv2.INTER_AREA).astype(np.float32)  # share × 255
        on_carpet = cv2.resize(cv2.bitwise_and(m, green), (bw, bh), interpolation=cv2.INTER_AREA).astype(np.float32)
        # the mean min-channel of a block's carpet pixels, where a quarter of the block is carpet
        enough = g >= 0.25 * 255
        local = np.where(enough, 255.0 * on_carpet / np.maximum(g, 1.0), carpet_m)
        risen = local > carpet_m + self.carpet_rise
        if not risen.any():
            return None
        level = self._paint_level(np.where(risen, local, carpet_m)).astype(np.uint8)  # truncated, as int() does
        return cv2.resize(level, (W, H), interpolation=cv2.INTER_NEAREST)

    @staticmethod
    def _between_green(green: np.ndarray, white: np.ndarray, runs: RunLimits, halo: int = 0) -> np.ndarray:
        """``white`` without the pixels that are not on a short white run between green.

        Tested on ``k × k`` blocks (``k = runs.step``): a block is white (green) when any of
        its pixels is. A white block passes when its vertical run of white blocks is no
        longer than a line can be at that row and both blocks that end the run hold carpet
        (or lie beyond the image), or when that holds for its horizontal run and its
        vertical run, however long, ends in carpet both ways: an ad's shape ends at the
        board's colour, a robot's leg at a grey joint. Blocks within ``halo`` blocks of a
        rejected white block are dropped too.
        """
        H, W = green.shape
        k, r0 = runs.step, runs.row0
        if r0 >= H:
            return np.zeros_like(white)
        w, g = _pool(white[r0:], k), _pool(green[r0:], k)
        short_v, ends_v = line_runs(w, g, runs.vertical[: len(w)], 0)
        short_h, ends_h = line_runs(w, g, runs.horizontal[: len(w)], 1)
        # a line across the view is a short vertical run; a line along it (upright in the
        # image) a short horizontal run whose long vertical run still ends in carpet, where
        # a robot's leg, as upright and as thin, ends at a grey knee or foot
        ok = w & ((short_v & ends_v) | (short_h & ends_h & ends_v))
        if halo > 0:
            rejected = (w & ~ok).astype(np.uint8)
            ok &= cv2.dilate(rejected, np.ones((2 * halo + 1, 2 * halo + 1), np.uint8)) == 0
        keep = np.zeros((H, W), np.uint8)
        # each block's verdict covers its k × k pixels of the full-resolution mask
        block = cv2.resize(ok.astype(np.uint8) * 255, None, fx=k, fy=k, interpolation=cv2.INTER_NEAREST)
        keep[r0:] = block[: H - r0, :W]
        return cv2.bitwise_and(white, keep)

    @staticmethod
    def _field_mask(green: np.ndarray) -> np.ndarray:
        """Convex hull of the green region (found on a 4× smaller mask for speed), as a 0/255 mask."""
        small = cv2.resize(green, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
        small = cv2.morphologyEx(small, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        # the hull of a region is the hull of its outer boundary: far fewer points than its pixels
        contours, _ = cv2.findContours(small, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        mask = np.zeros(green.shape, np.uint8)
        if not contours:
            return mask
        hull = cv2.convexHull(np.concatenate([c.reshape(-1, 2) for c in contours]) * 4 + 2)
        cv2.fillConvexPoly(mask, hull.astype(np.int32), 255)
        return cv2.bitwise_or(mask, green)


def _min_channel(image: np.ndarray) -> np.ndarray:
    """The darkest of the three channels of each pixel, shape (height, width), uint8."""
    h, w = image.shape[:2]
    # an erosion by 1 × 3 over the interleaved channels: its value at channel 1 of each pixel is
    # the min of B, G, R (one contiguous pass, ~10× cv2.min of the strided channel views)
    rows = np.ascontiguousarray(image).reshape(h, 3 * w)
    return np.ascontiguousarray(cv2.erode(rows, np.ones((1, 3), np.uint8))[:, 1::3])


def _median_u8(values: np.ndarray) -> float:
    """``np.median`` of uint8 values, from their histogram (nan when empty)."""
    n = len(values)
    if n == 0:
        return float("nan")
    cum = np.cumsum(np.bincount(values, minlength=256))
    lo, hi = np.searchsorted(cum, [(n - 1) // 2 + 1, n // 2 + 1])
    return 0.5 * (float(lo) + float(hi))


def _pool(mask: np.ndarray, k: int) -> np.ndarray:
    """Whether any pixel of each ``k × k`` block of a 0/255 mask is set, shape (⌈h/k⌉, ⌈w/k⌉)."""
    # a k × k dilation anchored at the block's first pixel, read every k-th pixel: the block's max
    return cv2.dilate(mask, np.ones((k, k), np.uint8), anchor=(0, 0))[::k, ::k] > 0
