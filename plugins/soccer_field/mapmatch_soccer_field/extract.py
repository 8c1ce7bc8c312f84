"""Line pixels of a soccer image: white on green, inside the field's green region."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np

from mapmatch.geometry import Camera
from mapmatch.errors import MapmatchError, NoFeaturesError
from mapmatch.contracts import FeaturePixels
from mapmatch.params import describe, fields_of, param, validate
from mapmatch.features import line_runs

__all__ = ["LineExtractor", "RunLimits", "line_run_limits", "describe_options"]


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
    """White-on-green line pixels (paper §3.1), every threshold a declared parameter.

    Steps: HSV thresholds give green (carpet) and white (paint: low saturation and brighter
    than the carpet, or the min-channel test); the field mask keeps white things above the
    field (goals' nets, walls, audience, a white floor beyond the carpet) out: the convex
    hull of the green region, or the carpet's top edge found column by column
    (``boundary="columns"``); the "white between green" run test (``runs``) keeps a white
    pixel only where a run of white across it is no longer than a painted line at that row
    and ends in carpet both ways; small blobs and a small opening remove speckle.

    Every option but ``runs`` is declared with its unit and range (:func:`describe_options`
    lists them; the plugin takes each as ``-O NAME=VALUE``, or a file of them as
    ``-O extractor=FILE.toml``). Pixel options count pixels of the image the extractor
    sees; levels are 8-bit (0–255).

    Parameters
    ----------
    runs : RunLimits or None
        If set, keep only white pixels on a run of white no longer than a painted line
        can be, vertically or horizontally, that ends in carpet (:func:`line_run_limits`,
        :meth:`_between_green`): lines are white *between green*; robots, posts, walls
        and ad boards are not. None: the paper's colour test alone.
        :meth:`for_camera` builds it from ``line_width_m`` and the ``run_*`` options.
    """

    green_hue: tuple[int, int] = param((30, 95), tuple, length=2, item=int, low=0, high=180,
                                       doc="OpenCV hue range (0–180) of the carpet")
    green_min_sat: int = param(50, int, low=0, high=255, doc="least saturation of carpet pixels (0–255)")
    green_min_value: int = param(25, int, low=0, high=255, doc="least brightness (V) of carpet pixels (0–255)")
    white_max_sat: int = param(70, int, low=0, high=255,
                               doc="hsv test: largest saturation of line pixels (0–255)")
    white_delta: int = param(45, int, low=0, high=255,
                             doc="hsv test: at most how much brighter (V levels) than the carpet's median a line pixel "
                                 "must be; the margin used is 35 % of the room up to 255, within [15, this]")
    min_green_fraction: float = param(0.01, float, "fraction", low=0, high=1,
                                      doc="fewer green pixels than this share of the image: no field in view")
    open_px: int = param(2, int, "px", low=0, high=15, doc="side of the square opening of the white mask (0: none)")
    white_test: str = param("hsv", str, choices=("hsv", "min_channel"),
                            doc="hsv: low saturation and brighter than the carpet (the paper); min_channel: the "
                                "darkest of B, G, R above the carpet's by min_channel_margin of the room up to 255")
    min_channel_margin: float = param(0.2, float, "fraction", low=0, high=1,
                                      doc="min_channel test: share of 255 − carpet a line pixel exceeds the carpet by")
    min_channel_floor: float = param(15.0, float, "levels", low=0, high=255,
                                     doc="min_channel test: the least margin over the carpet, levels")
    paint_max_sat: int = param(255, int, low=0, high=255,
                               doc="min_channel test: also refuse pixels more saturated than this (0–255; 255: off); "
                                   "sunlit carpet stays green, paint does not")
    paint_sat_ratio: float | None = param(None, float, "fraction", low=0, low_open=True, high=1, nullable=True,
                                          doc="min_channel test: also refuse pixels more saturated than this share of "
                                              "the carpet's median saturation (a sunlit patch of carpet keeps most "
                                              "of its colour, paint has little); with carpet_blocks only in and "
                                              "beside the sunlit blocks (sunlit_rise; None: off)")
    sunlit_rise: float = param(30.0, float, "levels", low=0, high=255, high_open=True,
                               doc="with carpet_blocks, paint_sat_ratio holds in the blocks whose carpet is this much "
                                   "brighter than the image's (and their neighbours): sun, not the carpet's sheen")
    field_hull: bool = param(True, bool, doc="keep only white pixels inside the field mask (boundary)")
    boundary: str = param("hull", str, choices=("hull", "columns"),
                          doc="field mask: hull, the convex hull of all green; columns, below the carpet's top edge "
                              "found in each column (green, with gaps no longer than boundary_gap), then its hull")
    boundary_gap: float = param(0.04, float, "fraction", low=0, high=1,
                                doc="columns boundary: the longest gap of non-green in a column still inside the "
                                    "field, as a share of the image height")
    halo_blocks: int = param(0, int, "blocks", low=0, high=50,
                             doc="with runs: also drop white blocks within this many blocks of a white block that "
                                 "failed the run test (a robot's outline)")
    halo_min_blocks: int = param(1, int, "blocks", low=1, high=10_000,
                                 doc="with halo_blocks: only rejected regions of at least this many blocks (a robot, "
                                     "not the crossing of two lines) grow the halo")
    edge_cut_blocks: int = param(0, int, "blocks", low=0, high=50,
                                 doc="with runs: also drop the white blocks within this many blocks of an object the "
                                     "image's edge cuts (a region of at least halo_min_blocks blocks inside the field "
                                     "that are neither carpet nor paint, or white and rejected: a robot's foot or leg, "
                                     "a ball, a post): the run test takes the edge for carpet, so the rims and side "
                                     "faces of such an object pass for paint (0: off)")
    upright: str = param("carpet_ends", str, choices=("carpet_ends", "line_ends"),
                         doc="with runs: what may end the vertical run of an upright line (one along the view): "
                             "carpet only, or also the lines across the view it meets and the field's boundary "
                             "(line_ends)")
    min_extent_px: int = param(0, int, "px", low=0, high=1000,
                               doc="drop connected blobs of line pixels whose bounding box is smaller than this both "
                                   "ways (speckle of the carpet's sheen; 0: keep all)")
    core_sat_ratio: float | None = param(None, float, "fraction", low=0, low_open=True, high=1, nullable=True,
                                         doc="refuse a connected piece of line pixels when most pixels of its core "
                                             "(those two pixels or more inside it) are more saturated than this share "
                                             "of the carpet's median saturation: paint seen across several pixels is "
                                             "unsaturated in the middle, a cable's sheath or a tinted object keeps "
                                             "its colour (None: off)")
    core_min_px: int = param(5, int, "px", low=1, high=1000,
                             doc="with core_sat_ratio: only pieces whose core holds at least this squared many pixels "
                                 "are tested (a line under five pixels across has no core: no unmixed middle)")
    visible_grow_px: int | None = param(None, int, "px", low=0, high=50, nullable=True,
                                        doc="report the pixels showing the field's ground (carpet or paint) grown by "
                                            "this (None: not reported)")
    carpet_blocks: int | None = param(None, int, "blocks", low=1, high=256, nullable=True,
                                      doc="min_channel test: judge each of this many blocks across the image against "
                                          "its own carpet where that is brighter (or darker) than the image's by "
                                          "carpet_rise (carpet_fall); None: one level for the image")
    carpet_rise: float = param(35.0, float, "levels", low=0, high=255, high_open=True,
                               doc="how much brighter than the image's a block's carpet must be to get its own level")
    carpet_fall: float | None = param(None, float, "levels", low=0, high=255, high_open=True, nullable=True,
                                      doc="how much darker than the image's a block's carpet must be to get its own "
                                          "(lower) level: lines in a shadow (None: never)")
    line_width_m: float = param(0.05, float, "m", low=0.005, high=0.5, doc="for_camera: width of the paint")
    run_factor: float = param(2.0, float, low=1, high=20,
                              doc="for_camera: a white run may be this many times a line's width at its row")
    run_slack_px: float = param(3.0, float, "px", low=0, high=100, doc="for_camera: pixels added to that (blur)")
    run_range_m: float = param(5.0, float, "m", low=0.5, high=100,
                               doc="for_camera: rows whose nearest ground point is farther are not tested (nor kept)")
    run_step: int = param(2, int, "px", low=1, high=8, doc="for_camera: block size of the run test")
    runs: RunLimits | None = None

    def __post_init__(self) -> None:
        n = self.carpet_blocks
        if n is not None and not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
            raise MapmatchError(f"carpet_blocks must be None or a positive integer, got {n!r}")
        if not (isinstance(self.carpet_rise, (int, float)) and not isinstance(self.carpet_rise, bool)
                and 0.0 <= self.carpet_rise < 255.0):
            raise MapmatchError(f"carpet_rise must be a number of levels in [0, 255), got {self.carpet_rise!r}")
        if self.white_test not in ("hsv", "min_channel"):
            raise MapmatchError(f"white_test must be 'hsv' or 'min_channel', got {self.white_test!r}")
        validate(self)
        if self.green_hue[0] > self.green_hue[1]:
            raise MapmatchError(f"LineExtractor.green_hue must be (low, high) with low ≤ high, got {self.green_hue!r}")

    @classmethod
    def for_camera(cls, camera: Camera, *, white_test: str = "min_channel", open_px: int = 0,
                   halo_blocks: int = 3, visible_grow_px: int | None = 3, carpet_blocks: int | None = None,
                   carpet_rise: float = 35.0, **options: Any) -> "LineExtractor":
        """An extractor with the "white between green" test for ``camera`` (see :func:`line_run_limits`),
        the min-channel white test, no opening (which would erase far lines one pixel thick) and
        a halo of ``halo_blocks`` around what the test rejects, and the visible ground reported.

        ``options`` are any other declared options (:func:`describe_options`); ``factor``,
        ``slack_px``, ``max_range_m`` and ``step`` are accepted for ``run_factor``,
        ``run_slack_px``, ``run_range_m`` and ``run_step``.

        Raises
        ------
        MapmatchError
            On an unknown option or a value outside its declaration.
        """
        for old, new in (("factor", "run_factor"), ("slack_px", "run_slack_px"), ("max_range_m", "run_range_m"),
                         ("step", "run_step")):
            if old in options:
                options[new] = options.pop(old)
        unknown = sorted(set(options) - set(fields_of(cls)))
        if unknown:
            raise MapmatchError(f"unknown line extractor option(s) {', '.join(unknown)}; known: "
                                f"{', '.join(fields_of(cls))}")
        ext = cls(white_test=white_test, open_px=open_px, halo_blocks=halo_blocks, visible_grow_px=visible_grow_px,
                  carpet_blocks=carpet_blocks, carpet_rise=carpet_rise, **options)
        runs = line_run_limits(camera, line_width_m=ext.line_width_m, factor=ext.run_factor,
                               slack_px=ext.run_slack_px, max_range_m=ext.run_range_m, step=ext.run_step)
        return replace(ext, runs=runs)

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
        green = cv2.inRange(hsv, (self.green_hue[0], self.green_min_sat, self.green_min_value),
                            (self.green_hue[1], 255, 255))
        small = green[::4, ::4]
        if cv2.countNonZero(small) < self.min_green_fraction * small.size:
            raise NoFeaturesError("no green field in view: cannot find line pixels")
        white = self._white(image, hsv, small > 0, green)
        boundary = field_mask = None
        if self.field_hull:
            field_mask, boundary = self._field_mask(green)
            white = cv2.bitwise_and(white, field_mask)
        if self.runs is not None:
            white = self._between_green(green, white, self.runs, self.halo_blocks, self.upright, field_mask,
                                        self.halo_min_blocks, edge_cut=self.edge_cut_blocks)
        if self.open_px > 1:
            white = cv2.morphologyEx(white, cv2.MORPH_OPEN, np.ones((self.open_px, self.open_px), np.uint8))
        if self.min_extent_px > 1:
            white = _without_specks(white, self.min_extent_px)
        if self.core_sat_ratio is not None:
            white = self._without_tinted(white, hsv[:, :, 1], small > 0)
        pts = cv2.findNonZero(white)
        if pts is None:
            raise NoFeaturesError("no line pixels found in the image")
        return FeaturePixels(pts.reshape(-1, 2).astype(float), white > 0, self._visible(green, white),
                             boundary=boundary)

    def _without_tinted(self, white: np.ndarray, sat: np.ndarray, carpet: np.ndarray) -> np.ndarray:
        """``white`` (0/255) without its 8-connected pieces whose core is mostly more saturated than
        ``core_sat_ratio`` of the carpet's median saturation (``carpet`` marks the green pixels of
        the 1/16 sample of ``sat``, the HSV saturation)."""
        carpet_s = _median_u8(sat[::4, ::4][carpet])
        if carpet_s != carpet_s:  # nan: no carpet sampled
            return white
        limit = self.core_sat_ratio * carpet_s  # type: ignore[operator]
        if limit >= 255:
            return white
        # the work is on the box around the line pixels, two pixels wider: the erosion of a
        # pixel reads two around it, and the labels' order (raster order) is the whole image's
        x, y, w, h = cv2.boundingRect(white)
        if w == 0 or h == 0:
            return white
        H, W = white.shape
        y0, y1, x0, x1 = max(y - 2, 0), min(y + h + 2, H), max(x - 2, 0), min(x + w + 2, W)
        box, sat = white[y0:y1, x0:x1], sat[y0:y1, x0:x1]
        # two pixels in: the blurred rims, and lines a few pixels across, mix paint with carpet
        core8 = cv2.erode(box, np.ones((5, 5), np.uint8))
        # a refused piece has more tinted core pixels than half of core_min_px²: with fewer in the
        # whole image none is refused, and the labelling (the costly part) is skipped
        hot = cv2.threshold(sat, math.floor(limit), 255, cv2.THRESH_BINARY)[1]  # sat > limit (integers)
        if cv2.countNonZero(cv2.bitwise_and(core8, hot)) <= self.core_min_px ** 2 // 2:
            return white
        n, labels = cv2.connectedComponents(box, connectivity=8)
        if n <= 1:
            return white
        core = core8 > 0
        inner = labels[core]
        tinted = sat[core] > limit
        size = np.bincount(inner, minlength=n)
        high = np.bincount(inner[tinted], minlength=n)
        bad = (size >= self.core_min_px ** 2) & (2 * high > size)
        bad[0] = False
        if not bad.any():
            return white
        out = white.copy()
        out[y0:y1, x0:x1] = np.where(bad[labels], 0, box).astype(np.uint8)
        return out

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
            out = bright = None
            if self.carpet_blocks:
                levels, bright = self._block_levels(m, green, carpet_m)
                if levels is not None:
                    out = cv2.compare(m, levels, cv2.CMP_GE)
            if out is None:
                out = cv2.inRange(m, int(self._paint_level(carpet_m)), 255)
            if self.paint_max_sat < 255:
                out = cv2.bitwise_and(out, cv2.inRange(hsv[:, :, 1], 0, self.paint_max_sat))
            if self.paint_sat_ratio is not None and (bright is not None or not self.carpet_blocks):
                carpet_s = _median_u8(hsv[::4, ::4, 1][carpet])
                if carpet_s == carpet_s:  # not nan: some carpet in the sample
                    # paint is unsaturated; a sunlit patch of carpet keeps its colour (with
                    # carpet_blocks: tested only in and beside the sunlit blocks (sunlit_rise),
                    # so the blurred rims of lines elsewhere keep their pixels)
                    capped = cv2.inRange(hsv[:, :, 1], 0, int(self.paint_sat_ratio * carpet_s))
                    if bright is not None:
                        capped = cv2.bitwise_or(capped, cv2.bitwise_not(bright))
                    out = cv2.bitwise_and(out, capped)
            return out
        carpet_v = _median_u8(hsv[::4, ::4, 2][carpet])  # a 1/16 sample is plenty
        # lines must be brighter than the carpet by a margin that shrinks as the carpet gets
        # brighter (a bright carpet leaves little room below 255 for light-grey paint)
        delta = float(np.clip(0.35 * (255.0 - carpet_v), 15.0, self.white_delta))
        return cv2.inRange(hsv, (0, 0, int(min(carpet_v + delta, 250))), (180, self.white_max_sat, 255))

    def _paint_level(self, carpet_m: float | np.ndarray) -> float | np.ndarray:
        """Least min-channel value of paint over carpet of min-channel ``carpet_m`` (a number
        or an array of them; the callers truncate it to an integer level)."""
        return np.minimum(carpet_m + np.maximum(self.min_channel_floor, self.min_channel_margin * (255.0 - carpet_m)),
                          250.0)

    def _block_levels(self, m: np.ndarray, green: np.ndarray, carpet_m: float
                      ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Per-pixel paint levels (uint8, ``m``'s shape) where some block's carpet is brighter
        than ``carpet_m`` by more than ``carpet_rise`` (or darker by more than ``carpet_fall``),
        None when none is (one level serves); and the mask (0/255, ``m``'s shape) of the blocks
        brighter by more than ``sunlit_rise`` and their neighbours (None when none is)."""
        H, W = m.shape
        bw = int(self.carpet_blocks)
        bh = max(1, round(bw * H / W))
        g = cv2.resize(green, (bw, bh), interpolation=cv2.INTER_AREA).astype(np.float32)  # share × 255
        on_carpet = cv2.resize(cv2.bitwise_and(m, green), (bw, bh), interpolation=cv2.INTER_AREA).astype(np.float32)
        # the mean min-channel of a block's carpet pixels, where a quarter of the block is carpet
        enough = g >= 0.25 * 255
        local = np.where(enough, 255.0 * on_carpet / np.maximum(g, 1.0), carpet_m)
        own = local > carpet_m + self.carpet_rise
        brighter = local > carpet_m + self.sunlit_rise
        if self.carpet_fall is not None:
            own |= local < carpet_m - self.carpet_fall
        bright = None
        if brighter.any():  # a patch's rim blocks are half carpet: its neighbours count too
            near = cv2.dilate(brighter.astype(np.uint8) * 255, np.ones((3, 3), np.uint8))
            bright = _blocks_to_pixels(near, W, H)
        if not own.any():
            return None, bright
        level = self._paint_level(np.where(own, local, carpet_m)).astype(np.uint8)  # truncated, as int() does
        if self.carpet_fall is not None:  # a smooth level: a shadow's edge is no step of the threshold
            return cv2.resize(level, (W, H), interpolation=cv2.INTER_LINEAR), bright
        return _blocks_to_pixels(level, W, H), bright

    @staticmethod
    def _between_green(green: np.ndarray, white: np.ndarray, runs: RunLimits, halo: int = 0,
                       upright: str = "carpet_ends", field_mask: np.ndarray | None = None,
                       halo_min: int = 1, *, edge_cut: int = 0) -> np.ndarray:
        """``white`` without the pixels that are not on a short white run between green.

        Tested on ``k × k`` blocks (``k = runs.step``): a block is white (green) when any of
        its pixels is. A white block passes when its vertical run of white blocks is no
        longer than a line can be at that row and both blocks that end the run hold carpet
        (or lie beyond the image), or when that holds for its horizontal run and its
        vertical run, however long, ends in carpet both ways: an ad's shape ends at the
        board's colour, a robot's leg at a grey joint. With ``upright="line_ends"`` that
        vertical run may also end at a line across the view (the blocks the first test
        passed) or at the field's boundary (outside ``field_mask``): a touch line seen along
        its length meets the far line, behind which the room's white begins. Blocks within
        ``halo`` blocks of a rejected white region of at least ``halo_min`` blocks are
        dropped too, and with ``edge_cut`` > 0 the blocks within ``edge_cut`` blocks of an object
        the image's edge cuts (:func:`_cut_by_edge`): beyond the edge it goes on unseen, and the
        run test, which takes the edge for carpet, passes the rims and side faces of its feet.
        """
        H, W = green.shape
        k, r0 = runs.step, runs.row0
        if r0 >= H:
            return np.zeros_like(white)
        w, g = _pool(white[r0:], k), _pool(green[r0:], k)
        short_v, ends_v = line_runs(w, g, runs.vertical[: len(w)], 0)
        short_h, ends_h = line_runs(w, g, runs.horizontal[: len(w)], 1)
        across = w & short_v & ends_v
        if upright == "line_ends":
            # the upright run's ends, with the lines across the view and the field's edge counting as carpet
            stop = g | across
            if field_mask is not None:
                stop |= ~_pool(field_mask[r0:], k)
            _, ends_v = line_runs(w & ~across, stop, runs.vertical[: len(w)], 0)
        # a line across the view is a short vertical run; a line along it (upright in the
        # image) a short horizontal run whose long vertical run still ends in carpet, where
        # a robot's leg, as upright and as thin, ends at a grey knee or foot
        ok = across | (w & short_h & ends_h & ends_v)
        if edge_cut > 0:
            inside = None if field_mask is None else _pool(field_mask[r0:], k)
            ok &= ~_cut_by_edge(w, w & ~ok, inside, runs, halo_min, edge_cut, top_is_edge=r0 == 0)
        if halo > 0:
            rejected = (w & ~ok).astype(np.uint8)
            if halo_min == 2:  # a lone block has no rejected neighbour (one pass, no labelling)
                ring = np.ones((3, 3), np.uint8)
                ring[1, 1] = 0
                rejected &= cv2.dilate(rejected, ring)
            elif halo_min > 2:  # the blocks where two lines cross fail alone; a robot's body is a region
                n, labels, stats, _ = cv2.connectedComponentsWithStats(rejected, connectivity=8)
                big = stats[:, cv2.CC_STAT_AREA] >= halo_min
                big[0] = False
                rejected = big[labels].astype(np.uint8)
            ok &= cv2.dilate(rejected, np.ones((2 * halo + 1, 2 * halo + 1), np.uint8)) == 0
        keep = np.zeros((H, W), np.uint8)
        # each block's verdict covers its k × k pixels of the full-resolution mask
        block = cv2.resize(ok.astype(np.uint8) * 255, None, fx=k, fy=k, interpolation=cv2.INTER_NEAREST)
        keep[r0:] = block[: H - r0, :W]
        return cv2.bitwise_and(white, keep)

    def _field_mask(self, green: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The field mask (0/255, the image's size) and its top edge as a polyline of pixels.

        ``boundary="hull"``: the convex hull of the green region (found on a 4× smaller mask
        for speed). ``"columns"``: in each column of that mask, the carpet from the bottom up
        to its first gap of non-green longer than ``boundary_gap`` of the height (lines and
        a robot's feet are shorter gaps; the room above the carpet is not green), and the
        convex hull of those columns (a robot standing in front of the carpet's edge
        interrupts a few columns; the hull spans them).
        """
        small = cv2.resize(green, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
        small = cv2.morphologyEx(small, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        mask = np.zeros(green.shape, np.uint8)
        if self.boundary == "columns":
            pts = _carpet_tops(small > 127, max(1, int(round(self.boundary_gap * small.shape[0]))))
        else:
            # the hull of a region is the hull of its outer boundary: far fewer points than its pixels
            contours, _ = cv2.findContours(small, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            pts = np.concatenate([c.reshape(-1, 2) for c in contours]) if contours else np.zeros((0, 2), np.int32)
        if len(pts) == 0:
            return mask, None
        # the small mask's cells to full-size pixels (their centres), its edge cells to the image's edge
        full = pts * 4 + 2
        for axis, n_small, n_full in ((0, small.shape[1], green.shape[1]), (1, small.shape[0], green.shape[0])):
            full[pts[:, axis] == 0, axis] = 0
            full[pts[:, axis] == n_small - 1, axis] = n_full - 1
        hull = cv2.convexHull(full.astype(np.int32)).reshape(-1, 2)
        cv2.fillConvexPoly(mask, hull, 255)
        return cv2.bitwise_or(mask, green), _top_edge(hull, green.shape[0])


def _cut_by_edge(white: np.ndarray, rejected: np.ndarray, inside: np.ndarray | None, runs: RunLimits, least: int,
                 grow: int, *, top_is_edge: bool) -> np.ndarray:
    """The blocks next to an object that the image's edge cuts, as a block mask.

    An object is an 8-connected region of white blocks the run test rejected, of at least
    ``least`` blocks, wider and taller than a line's runs at its lowest row (a robot's legs and
    feet, a post; not where two lines cross); it counts when it meets the image's edge or the
    field mask's (a robot in front of the carpet's far edge, or whose legs the column boundary
    left outside).

    Parameters
    ----------
    white, rejected : ndarray of bool, shape (rows, cols)
        The pooled white blocks and those of them the run test rejected.
    inside : ndarray of bool, shape (rows, cols), or None
        The pooled field mask (None: everything is inside).
    runs : RunLimits
        The run limits of the blocks' rows.
    least : int
        Smallest object (blocks) that counts.
    grow : int
        Blocks around such an object that are returned with it.
    top_is_edge : bool
        Whether the blocks' first row is the image's top row (not a range cut).

    Returns
    -------
    ndarray of bool, shape (rows, cols)
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(rejected.view(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros_like(white)
    rim = [labels[:, 0], labels[:, -1], labels[-1]] + ([labels[0]] if top_is_edge else [])
    cut = np.zeros(n, bool)
    cut[np.concatenate(rim)] = True
    if inside is not None and not inside.all():
        beyond = cv2.dilate((~inside).view(np.uint8), np.ones((3, 3), np.uint8)) > 0
        cut[labels[beyond]] = True
    # larger than a line's run both ways at its lowest row: a robot, not a piece of paint that
    # failed the test (where two lines cross, where a far line thins into the carpet's edge)
    low = np.clip(stats[:, cv2.CC_STAT_TOP] + stats[:, cv2.CC_STAT_HEIGHT] - 1, 0, len(runs.vertical) - 1)
    cut &= ((stats[:, cv2.CC_STAT_AREA] >= least) & (stats[:, cv2.CC_STAT_WIDTH] > runs.horizontal[low])
            & (stats[:, cv2.CC_STAT_HEIGHT] > runs.vertical[low]))
    cut[0] = False
    if not cut.any():
        return np.zeros_like(white)
    near = cut[labels].view(np.uint8)
    if grow > 0:
        near = cv2.dilate(near, np.ones((2 * grow + 1, 2 * grow + 1), np.uint8))
    return near > 0


def describe_options() -> list[dict[str, Any]]:
    """Every declared option of :class:`LineExtractor`: name, default, type, unit, valid values, meaning."""
    return describe(LineExtractor)


def _carpet_tops(green: np.ndarray, gap: int) -> np.ndarray:
    """Per column of a bool mask, the topmost green cell reached from the bottom without a
    non-green gap longer than ``gap``; as ``(col, row)`` points with the bottom corners, shape (k, 2)."""
    rows, cols = green.shape
    # the cells of vertical non-green runs longer than the gap: an opening by a (gap + 1)-tall bar
    # (padded with carpet above and below: outside the image is no gap)
    pad = cv2.copyMakeBorder((~green).view(np.uint8), gap + 1, gap + 1, 0, 0, cv2.BORDER_CONSTANT, value=0)
    bar = np.ones((gap + 1, 1), np.uint8)
    # erode from each cell down, dilate back up: an exact opening for any bar length (one
    # anchor for both, as cv2's MORPH_OPEN uses, shifts it by a cell for even lengths)
    starts = cv2.erode(pad, bar, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    long_gap = cv2.dilate(starts, bar, anchor=(0, gap), borderType=cv2.BORDER_CONSTANT,
                          borderValue=0)[gap + 1: gap + 1 + rows] > 0
    r = np.arange(rows)[:, None]
    stop = np.where(long_gap, r, -1).max(axis=0)  # the lowest long gap of each column
    reach = green & (r > stop)
    has = reach.any(axis=0)
    c = np.nonzero(has)[0]
    if len(c) == 0:
        return np.zeros((0, 2), np.int64)
    top = np.argmax(reach, axis=0)[c]
    # the hull's base: the bottom corners under the outermost carpet columns
    base = np.array([[c[0], rows - 1], [c[-1], rows - 1]])
    return np.vstack([np.column_stack([c, top]), base])


def _top_edge(hull: np.ndarray, height: int) -> np.ndarray:
    """The part of a convex hull's outline above its bottom rows, left to right, shape (k, 2)."""
    h = hull[np.argsort(hull[:, 0], kind="stable")]
    upper = [p for p in h if p[1] < height - 4]
    return np.asarray(upper, float).reshape(-1, 2) if len(upper) > 1 else h.astype(float)


def _without_specks(mask: np.ndarray, extent: int) -> np.ndarray:
    """``mask`` (0/255) without its 8-connected blobs whose bounding box is under ``extent``
    pixels both ways."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    small = (stats[:, cv2.CC_STAT_WIDTH] < extent) & (stats[:, cv2.CC_STAT_HEIGHT] < extent)
    small[0] = True  # the background
    if not small[1:].any():
        return mask
    return np.where(small[labels], 0, mask).astype(np.uint8)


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


def _blocks_to_pixels(blocks: np.ndarray, width: int, height: int) -> np.ndarray:
    """Each block's value over its pixels: ``cv2.resize`` with ``INTER_NEAREST`` to
    ``(width, height)``, shape (height, width); for whole blocks by broadcasting (several
    times cheaper than OpenCV's nearest-neighbour resize at a factor of tens, the same values)."""
    bh, bw = blocks.shape
    if width % bw or height % bh:
        return cv2.resize(blocks, (width, height), interpolation=cv2.INTER_NEAREST)
    fy, fx = height // bh, width // bw
    return np.ascontiguousarray(np.broadcast_to(blocks[:, None, :, None], (bh, fy, bw, fx)).reshape(height, width))


def _pool(mask: np.ndarray, k: int) -> np.ndarray:
    """Whether any pixel of each ``k × k`` block of a 0/255 mask is set, shape (⌈h/k⌉, ⌈w/k⌉)
    (``1 ≤ k ≤ 8``; the blocks the bottom and right edges cut hold only the pixels there)."""
    h, w = mask.shape
    if h % k or w % k:  # cut blocks: completed with unset pixels
        mask = cv2.copyMakeBorder(mask, 0, -h % k, 0, -w % k, cv2.BORDER_CONSTANT, value=0)
    # a block's mean is 0 only when none of its pixels is set (at least 255 / k² ≥ 3.98 otherwise,
    # which rounds up): an area resize at an integer factor, a third of the time of a k × k
    # dilation read every k-th pixel, which gives the same
    return cv2.resize(mask, (mask.shape[1] // k, mask.shape[0] // k), interpolation=cv2.INTER_AREA) > 0
