"""The camera as an aircraft knows it, and the polish that estimates it with the pose.

An aircraft knows its height above the ground and its camera's tilt and roll only so well
(a barometer over uneven ground, a gimbal's IMU): a few degrees of tilt move the ground a
nadir camera sees by ``height · tan(Δtilt)`` — 50 m from 1000 m for 3° — and a wrong height
scales the whole view. :class:`CameraPrior` holds the told values' 1-σ; the search covers
the scales they allow, and :class:`CameraPolish` estimates the full pose ``(x, y, heading,
Δtilt, Δroll, height scale)`` by robust least squares on the view's edge points re-projected
through the camera (the core's Levenberg–Marquardt polish,
:func:`~mapmatch.polish.refine_least_squares`): the perspective of the view (its keystone,
how its scale changes across the image) tells tilt and roll from a shift, the priors keep
what the view cannot tell near the told values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mapmatch.errors import CameraError, PluginError
from mapmatch.geometry import Camera
from mapmatch.polish import AttitudeFitness, refine_least_squares

from .fitness import ViewPoints
from .mapsource import OrthoMap
from .tuning import CAMERA_PRIOR, POLISH

__all__ = ["CameraPrior", "CameraPolish", "corrected_camera", "typical_sigmas", "SEARCH_SIGMAS"]

# the global search covers the told height, tilt and roll ± this many σ (the scales it
# scans, the map it reads); the polish may go as far as ``POLISH["box_sigmas"]``
SEARCH_SIGMAS = 2.5


@dataclass(frozen=True)
class CameraPrior:
    """How well the told camera is known: 1-σ of its height (a fraction of it), tilt and roll.

    Attributes
    ----------
    height : float
        1-σ of the height, as a fraction of the told height (0: exact).
    tilt_deg, roll_deg : float
        1-σ of the tilt and the roll, degrees (0: exact).
    """

    height: float
    tilt_deg: float
    roll_deg: float

    @classmethod
    def of(cls, camera: Camera, *, height_sigma_m: float | None = None, tilt_sigma_deg: float | None = None,
           roll_sigma_deg: float | None = None) -> "CameraPrior":
        """The prior of a camera: each σ from the option given, else ``camera.json``'s, else 0
        (a camera that states no σ is trusted as told). A ``focal_sigma_px`` in camera.json
        joins the height's (relative) σ: a focal length's error scales the footprint as the
        altitude's does, so the estimated altitude takes it up.

        Raises
        ------
        PluginError
            For a σ that is not a finite number ≥ 0 (or a height σ of half the height or more,
            a tilt or roll σ above 30°).
        """
        def pick(name: str, option: Any, told: float | None, default: float) -> float:
            v = option if option is not None else told
            if v is None:
                return default
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise PluginError(f"aerial option {name} must be a finite number ≥ 0, got {v!r}")
            return float(v)

        h = pick("height_sigma_m", height_sigma_m, camera.height_sigma_m, 0.0)
        if h >= 0.5 * camera.height_m:
            raise PluginError(f"aerial option height_sigma_m must be below half the height ({camera.height_m:g} m), "
                              f"got {h:g}")
        t = pick("tilt_sigma_deg", tilt_sigma_deg, camera.tilt_sigma_deg, 0.0)
        r = pick("roll_sigma_deg", roll_sigma_deg, camera.roll_sigma_deg, 0.0)
        for name, v in (("tilt_sigma_deg", t), ("roll_sigma_deg", r)):
            if v > 30.0:  # beyond that the attitude is unknown, not uncertain
                raise PluginError(f"aerial option {name} must be at most 30 degrees, got {v:g}")
        scale = math.hypot(h / camera.height_m, (camera.focal_sigma_px or 0.0) / camera.fx)
        if scale >= 0.5:
            raise PluginError(f"the camera's height σ ({h:g} m of {camera.height_m:g}) and focal σ "
                              f"({camera.focal_sigma_px:g} px of fx {camera.fx:g}) together leave the footprint's scale "
                              f"unknown (a relative σ of {scale:.2f}; at most 0.5)")
        return cls(scale, t, r)

    @property
    def exact(self) -> bool:
        """Whether nothing is left to estimate (every σ is 0)."""
        return self.height == 0 and self.tilt_deg == 0 and self.roll_deg == 0

    @property
    def scale_range(self) -> float:
        """The relative altitude error the search covers: :data:`SEARCH_SIGMAS` σ, at most 0.5 (a height told
        15 % too low is 1/0.85 = 1.18 times the truth)."""
        return min(SEARCH_SIGMAS * self.height, 0.5)

    def shift_m(self, camera: Camera, *, sigmas: float | None = None) -> float:
        """How far the camera's ground point may lie from where the told camera puts the
        view: its height times the tangent of the largest tilt or roll ``sigmas`` σ away
        (default: the polish's box, ``POLISH["box_sigmas"]``), metres."""
        k = POLISH["box_sigmas"] if sigmas is None else float(sigmas)
        worst = k * max(self.tilt_deg, self.roll_deg)
        return float(camera.height_m * (1.0 + k * self.height) * math.tan(math.radians(min(worst, 30.0))))


def typical_sigmas(camera: Camera) -> dict[str, float]:
    """The σ keys of a camera as an aircraft typically knows it
    (:data:`~mapmatch_aerial.tuning.CAMERA_PRIOR`: 7.5 % of the height, 1.5° of tilt and
    roll), for ``camera.with_(**typical_sigmas(camera))``."""
    return {"height_sigma_m": CAMERA_PRIOR["height"] * camera.height_m, "tilt_sigma_deg": CAMERA_PRIOR["tilt_deg"],
            "roll_sigma_deg": CAMERA_PRIOR["roll_deg"]}


def corrected_camera(camera: Camera, correction: np.ndarray) -> Camera:
    """``camera`` with ``(Δtilt, Δroll, height scale)`` applied (any tilt: a correction may
    pass nadir, :meth:`Camera.with_attitude`)."""
    dt, dr, k = (float(v) for v in correction)
    t, r = camera.attitude_deg
    return camera.with_(height_m=camera.height_m * k).with_attitude(t + dt, r + dr)


class CameraPolish:
    """The full pose of one view by robust least squares, from a search's answer.

    Parameters
    ----------
    ortho : OrthoMap
        The map (its fine edges' distance field, :meth:`OrthoMap.edge_distance`).
    camera : Camera
        The told camera.
    prior : CameraPrior
    max_range_m : float
        The view's reach: re-projected points beyond 1.5 times it count as off the map.
    prior_gain : float, optional
        How many times their σ's worth the priors weigh against the view's points (None:
        ``POLISH["prior_gain"]``).
    """

    def __init__(self, ortho: OrthoMap, camera: Camera, prior: CameraPrior, *, max_range_m: float,
                 prior_gain: float | None = None) -> None:
        self.ortho, self.camera, self.prior = ortho, camera, prior
        self.max_range_m = float(max_range_m)
        self.prior_gain = float(POLISH["prior_gain"] if prior_gain is None else prior_gain)
        self.pad = int(POLISH["pad_cells"])
        self._sigma = np.array([prior.tilt_deg, prior.roll_deg, prior.height])

    def polish(self, view: ViewPoints, pose: np.ndarray, *, attitude: tuple[float, float] = (0.0, 0.0),
               centre: tuple[float, float] = (0.0, 0.0), rounds: int | None = None,
               within: np.ndarray | None = None, wide_cells: tuple[float, ...] | None = None
               ) -> tuple[np.ndarray, int]:
        """Polish ``pose`` = ``(x, y, heading[, scale])`` (metres, degrees) of ``view``.

        Parameters
        ----------
        view : ViewPoints
            The view's fine edge points in the told camera's ground frame.
        pose : ndarray, shape (3,) or (4,)
            The search's answer (its scale, when it searched one).
        attitude : (float, float), keyword-only
            ``(Δtilt, Δroll)`` to start from, degrees.
        centre : (float, float), keyword-only
            ``(Δtilt, Δroll)`` the priors are centred on (an attitude reading's offset).
        rounds : int or None, keyword-only
            Rounds of the agreeing points (None: ``POLISH["rounds"]``).
        within : ndarray, shape (2, 2), optional, keyword-only
            ``[[xmin, xmax], [ymin, ymax]]`` the position stays in besides the polish's own
            box (a tracker's search box), metres.
        wide_cells : tuple of float or None, keyword-only
            The first stage's loss scales, fine cells (None: ``POLISH["wide_cells"]``; empty:
            no such stage).

        Returns
        -------
        pose : ndarray, shape (6,)
            ``(x, y, heading, Δtilt, Δroll, height scale)``.
        evaluations : int
        """
        p = np.asarray(pose, float)
        x = np.array([p[0], p[1], p[2], attitude[0], attitude[1], p[3] if len(p) > 3 else 1.0])
        lo, hi = self._box(x, centre)
        if within is not None:
            w = np.asarray(within, float)
            lo[:2], hi[:2] = np.maximum(lo[:2], w[:, 0]), np.minimum(hi[:2], w[:, 1])
            hi[:2] = np.maximum(hi[:2], lo[:2])
        x = np.clip(x, lo, hi)
        # the view's points are not independent (an edge of another epoch misleads all its
        # cells alike): their sum is worth fewer points, so the priors weigh ``prior_gain`` more
        sigma = np.maximum(self._sigma, 1e-3) / math.sqrt(self.prior_gain)  # exact axes: held by the box
        scales = tuple(float(s) * self.ortho.cell_m for s in POLISH["loss_cells"])
        n = 0
        wide_cells = POLISH["wide_cells"] if wide_cells is None else wide_cells
        if wide_cells:  # a start a few cells off: every point, a wide loss, into the basin
            wide = tuple(float(c) * self.ortho.cell_m for c in wide_cells)
            x, n = refine_least_squares(self._fitness(view), x, lo, hi, iterations=int(POLISH["iterations"]),
                                        scale_m=wide, attitude_sigma=tuple(sigma), attitude_mean=tuple(centre))
        for _ in range(int(POLISH["rounds"] if rounds is None else rounds)):
            # ICP-style: each round pulls only the points that lie near a map edge of their
            # own direction at the current pose (the nearest edge of any direction is, on a
            # map of another year, as often a stranger's)
            keep = self._agreeing(view, x)
            if keep.sum() < 20:
                break
            fit = self._fitness(ViewPoints(view.xy[keep], view.theta[keep], view.weight[keep]))
            x, m = refine_least_squares(fit, x, lo, hi, iterations=int(POLISH["iterations"]), scale_m=scales,
                                        attitude_sigma=tuple(sigma), attitude_mean=tuple(centre))
            n += m + 1
        return x, n

    def _agreeing(self, view: ViewPoints, pose: np.ndarray) -> np.ndarray:
        """Which points, re-projected under the full ``pose`` (6,), lie within eq. (8)'s reach
        of a map edge whose direction is within ``POLISH["agree_deg"]`` of theirs, shape (k,) bool."""
        seen = self.corrected_view(view, pose[3:], keep_all=True)
        lv = self.ortho.level(1)
        a = math.radians(pose[2])
        c, s = math.cos(a), math.sin(a)
        g = np.column_stack([pose[0] + c * seen.xy[:, 0] - s * seen.xy[:, 1],
                             pose[1] + s * seen.xy[:, 0] + c * seen.xy[:, 1]])
        cr = np.rint(lv.world_to_padded(g)).astype(np.int64)
        _, rows, cols = lv.padded.shape
        inside = (cr[:, 0] >= 0) & (cr[:, 0] < cols) & (cr[:, 1] >= 0) & (cr[:, 1] < rows) & np.isfinite(seen.theta)
        cr = np.where(inside[:, None], cr, 0)
        w1, w2 = lv.padded[1][cr[:, 1], cr[:, 0]], lv.padded[2][cr[:, 1], cr[:, 0]]
        phi = 2 * (seen.theta + a)
        norm = np.hypot(w1, w2)
        agree = (np.cos(phi) * w1 + np.sin(phi) * w2) > math.cos(2 * math.radians(POLISH["agree_deg"])) * norm
        return inside & (norm > 0) & agree

    def corrected_view(self, view: ViewPoints, correction: np.ndarray, *, keep_all: bool = False) -> ViewPoints:
        """The view's points as the corrected camera sees them: each point through the told
        camera's ground homography back to its pixel, then onto the ground of the camera with
        ``(Δtilt, Δroll, height scale)``; directions through the map's Jacobian. Points that
        fall behind the camera or beyond 1.5 times the reach are dropped (``keep_all``: kept
        as NaN, so that the points keep their indices).

        Parameters
        ----------
        view : ViewPoints
        correction : ndarray, shape (3,)
            ``(Δtilt, Δroll, height scale)``.

        Returns
        -------
        ViewPoints
        """
        n = len(view)
        q = np.full((n, 2), np.nan)
        theta = np.full(n, np.nan)
        G = self.ground_map(correction)
        if G is not None:
            pts = np.column_stack([view.xy, np.ones(n)]) @ G.T
            # w = depth under the told camera / depth under the corrected one: a point whose
            # ray meets the ground behind the corrected camera has w ≤ 0
            w = pts[:, 2]
            ok = w > 1e-9
            q[ok] = pts[ok, :2] / w[ok, None]
            ok[ok] = np.hypot(q[ok, 0], q[ok, 1]) <= 1.5 * self.max_range_m
            q[~ok] = np.nan
            # the gradient direction (an edge's normal) goes through the inverse transpose of
            # the local Jacobian  J = (G[:2, :2] − q ⊗ G[2, :2]) / w: the adjugate of Jᵀ times
            # the normal (a direction mod π needs neither 1/det nor 1/w)
            qo = q[ok]
            j00, j01 = G[0, 0] - qo[:, 0] * G[2, 0], G[0, 1] - qo[:, 0] * G[2, 1]
            j10, j11 = G[1, 0] - qo[:, 1] * G[2, 0], G[1, 1] - qo[:, 1] * G[2, 1]
            n0, n1 = np.cos(view.theta[ok]), np.sin(view.theta[ok])
            theta[ok] = np.arctan2(j00 * n1 - j01 * n0, j11 * n0 - j10 * n1) % math.pi
        if keep_all:
            return ViewPoints(q, theta, view.weight)
        ok = np.isfinite(theta)
        return ViewPoints(q[ok], theta[ok], view.weight[ok])

    def ground_map(self, correction: np.ndarray) -> np.ndarray | None:
        """The homography (3, 3) that takes a ground point of the told camera to where the
        camera with ``(Δtilt, Δroll, height scale)`` sees the same pixel (None: no such camera)."""
        try:
            cam = corrected_camera(self.camera, correction)
        except CameraError:
            return None
        return np.linalg.solve(cam.ground_homography(), self.camera.ground_homography())

    # ------------------------------------------------------------ internals
    def _fitness(self, view: ViewPoints) -> AttitudeFitness:
        uv, front = self.camera.project(view.xy)
        ok = front & np.isfinite(uv).all(axis=1)
        return AttitudeFitness(self.ortho.grid(), self.camera, uv[ok], max_range_m=1.5 * self.max_range_m,
                               point_weights=view.weight[ok], pad=self.pad, distance=self.ortho.edge_distance(self.pad))

    def _box(self, x0: np.ndarray, centre: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The box the polish stays in: 4 σ of each attitude axis around the priors' centre,
        and the position as far as those tilts and rolls move the view."""
        s = POLISH["box_sigmas"] * self._sigma
        span_xy = self.prior.shift_m(self.camera) + POLISH["box_cells"] * self.ortho.cell_m
        lo = np.array([x0[0] - span_xy, x0[1] - span_xy, x0[2] - POLISH["box_heading_deg"],
                       centre[0] - s[0], centre[1] - s[1], 1.0 - s[2]])
        hi = np.array([x0[0] + span_xy, x0[1] + span_xy, x0[2] + POLISH["box_heading_deg"],
                       centre[0] + s[0], centre[1] + s[1], 1.0 + s[2]])
        return lo, hi
