"""Fit a camera's height, tilt, roll, focal length (and optionally its lens distortion) to
images taken at known poses.

Two kinds of evidence, used together or alone:

* **lines** — each view's feature pixels (what the locator's extractor sees), projected to
  the ground through the candidate camera at the view's pose, should lie on the map's lines:
  the residual is each ground point's distance (metres) from the nearest centre line, the
  same distance the locator's polish minimises (:class:`~mapmatch.polish.AttitudeFitness`);
* **landmarks** — clicked pixels whose map positions are known: the residual is the
  reprojection error, pixels.

Robust Levenberg–Marquardt (a Cauchy loss, its scale shrinking over rounds, so that pixels a
robot or the room put off the lines stop pulling) minimises both, with each view's pose
allowed to move by a Gaussian prior (hand-placed robots stand a few centimetres and degrees
off their nominal pose). Each parameter's uncertainty is the jackknife over views (leave one
image out: honest where the pixels of one image share their errors), or with fewer than three
views the curvature of the cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from ..errors import CameraError, MapmatchError
from ..geometry import Camera
from ..grid import MapGrid
from ..polish import AttitudeFitness
from .views import CalibrationView

__all__ = ["CalibrationSettings", "CalibrationResult", "calibrate_camera", "calibrate", "PARAMETERS"]

# every parameter a calibration may fit, its unit and its finite-difference step
PARAMETERS: dict[str, tuple[str, float]] = {
    "height_m": ("m", 1e-4), "tilt_deg": ("deg", 1e-3), "roll_deg": ("deg", 1e-3), "focal_px": ("px", 0.05),
    "cx": ("px", 0.05), "cy": ("px", 0.05), "k1": ("", 1e-4), "k2": ("", 1e-4),
}
_DEFAULT_FREE = ("height_m", "tilt_deg", "roll_deg", "focal_px")


@dataclass(frozen=True)
class CalibrationSettings:
    """How a calibration fits.

    Attributes
    ----------
    free : tuple of str
        Parameters fitted (of :data:`PARAMETERS`: ``height_m``, ``tilt_deg``, ``roll_deg``,
        ``focal_px`` — fx, with fy keeping its ratio to fx —, ``cx``, ``cy``, ``k1``, ``k2``);
        the others keep the initial camera's values.
    pose_sigma_m, pose_sigma_deg : float
        1-σ of each view's true position (metres, per axis) and heading (degrees) about its
        stated pose; 0 holds the poses fixed.
    scales_m : tuple of float
        Cauchy scales of the line residuals, metres, one round each, widest first.
    landmark_sigma_px : float
        1-σ of a clicked pixel (and the Cauchy scale of its reprojection error), pixels.
    max_range_m : float
        Feature pixels whose ground point lies farther than this from the camera are not used.
    points_per_view : int
        Feature pixels used per view (evenly subsampled), so that every view weighs alike.
    iterations : int
        Largest number of Levenberg–Marquardt steps per round.
    prior_sigma : dict
        Weak Gaussian priors about the initial camera, per parameter, in its unit (they
        keep a fit of few views well posed; a parameter without an entry has none).
    """

    free: tuple[str, ...] = _DEFAULT_FREE
    pose_sigma_m: float = 0.05
    pose_sigma_deg: float = 2.0
    scales_m: tuple[float, ...] = (0.3, 0.1, 0.04)
    landmark_sigma_px: float = 3.0
    max_range_m: float = 6.0
    points_per_view: int = 400
    iterations: int = 30
    prior_sigma: dict[str, float] = field(default_factory=lambda: {
        "height_m": 0.2, "tilt_deg": 20.0, "roll_deg": 10.0, "focal_px": None, "cx": None, "cy": None,
        "k1": 1.0, "k2": 1.0})

    def __post_init__(self) -> None:
        unknown = [p for p in self.free if p not in PARAMETERS]
        if unknown or not self.free or len(set(self.free)) != len(self.free):
            raise MapmatchError(f"calibration parameters must be distinct names among {', '.join(PARAMETERS)}, "
                                f"got {', '.join(self.free) or 'none'}")
        for name in ("pose_sigma_m", "pose_sigma_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 10):
                raise MapmatchError(f"{name} must be a number in [0, 10], got {v!r}")
        if not self.scales_m or not all(isinstance(s, (int, float)) and 0 < s <= 10 for s in self.scales_m):
            raise MapmatchError(f"scales_m must be numbers of metres in (0, 10], got {self.scales_m!r}")
        if not (isinstance(self.landmark_sigma_px, (int, float)) and 0 < self.landmark_sigma_px <= 100):
            raise MapmatchError(f"landmark_sigma_px must be in (0, 100], got {self.landmark_sigma_px!r}")
        if not (isinstance(self.max_range_m, (int, float)) and 0.5 <= self.max_range_m <= 50):
            raise MapmatchError(f"max_range_m must be in [0.5, 50], got {self.max_range_m!r}")
        if not (isinstance(self.points_per_view, int) and 10 <= self.points_per_view <= 100_000):
            raise MapmatchError(f"points_per_view must be an integer in [10, 100000], got {self.points_per_view!r}")
        if not (isinstance(self.iterations, int) and 1 <= self.iterations <= 1000):
            raise MapmatchError(f"iterations must be an integer in [1, 1000], got {self.iterations!r}")


@dataclass(frozen=True)
class CalibrationResult:
    """A fitted camera and how well it fits.

    Attributes
    ----------
    camera : Camera
        The fitted camera (with head angles: the mount, the camera when the head's joints
        read zero).
    values, sigma : dict
        Each fitted parameter's value and 1-σ uncertainty, in its unit (:data:`PARAMETERS`).
    uncertainty : str
        ``"jackknife"`` (leave one view out) or ``"curvature"`` (fewer than three views:
        the inverse Hessian of the cost, which assumes independent residuals and so is
        optimistic).
    line_median_m, line_rms_m : float
        Median and RMS distance of the views' feature points from the map's lines, metres,
        over the inliers (within 3 Cauchy scales); NaN without lines.
    line_inliers : float
        Share of the feature points within 3 scales of a line.
    landmark_rms_px : float
        RMS reprojection error of the landmarks, pixels (NaN without landmarks).
    views : list of dict
        Per view: ``source``, its pose correction (``dx_m``, ``dy_m``, ``dheading_deg``),
        ``line_median_m``, ``points`` and ``landmark_rms_px``.
    """

    camera: Camera
    values: dict[str, float]
    sigma: dict[str, float]
    uncertainty: str
    line_median_m: float
    line_rms_m: float
    line_inliers: float
    landmark_rms_px: float
    views: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready report: the camera.json mapping, values and σ, residuals, views."""
        return {"camera": self.camera.to_dict(), "values": self.values, "sigma": self.sigma,
                "uncertainty": self.uncertainty, "line_median_m": self.line_median_m,
                "line_rms_m": self.line_rms_m, "line_inliers": self.line_inliers,
                "landmark_rms_px": self.landmark_rms_px, "views": self.views}


class _Model:
    """The parameter vector: the free camera parameters, then ``(dx, dy, dheading)`` per view."""

    def __init__(self, camera: Camera, views: Sequence[CalibrationView], grid: MapGrid | None,
                 settings: CalibrationSettings) -> None:
        self.cam0, self.views, self.grid, self.s = camera, list(views), grid, settings
        self.free = list(settings.free)
        self.k = len(self.free)
        self.fixed_poses = settings.pose_sigma_m == 0 and settings.pose_sigma_deg == 0
        self.n = self.k + (0 if self.fixed_poses else 3 * len(self.views))
        self.uv = []
        for v in self.views:
            p = None if v.pixels is None else np.asarray(v.pixels, float).reshape(-1, 2)
            if p is not None and len(p) > settings.points_per_view:
                p = p[np.linspace(0, len(p) - 1, settings.points_per_view).astype(np.int64)]
            self.uv.append(p if p is not None and len(p) and grid is not None else None)

    # ---------------------------------------------------------------- vector ↔ camera
    def start(self) -> np.ndarray:
        c = self.cam0
        base = {"height_m": c.height_m, "tilt_deg": c.tilt_deg, "roll_deg": c.roll_deg, "focal_px": c.fx,
                "cx": c.cx, "cy": c.cy, "k1": _coef(c, 0), "k2": _coef(c, 1)}
        return np.concatenate([[base[p] for p in self.free], np.zeros(self.n - self.k)])

    def camera(self, theta: np.ndarray) -> Camera:
        """The camera of a parameter vector (at head angles zero)."""
        c = self.cam0
        v = dict(zip(self.free, (float(t) for t in theta[: self.k])))
        fx = v.get("focal_px", c.fx)
        dist = c.dist
        if "k1" in v or "k2" in v:
            d = list(c.dist) if c.dist is not None else [0.0] * 5
            d[0], d[1] = v.get("k1", d[0]), v.get("k2", d[1])
            dist = tuple(d)
        return replace(c, height_m=v.get("height_m", c.height_m), tilt_deg=v.get("tilt_deg", c.tilt_deg),
                       roll_deg=v.get("roll_deg", c.roll_deg), fx=fx, fy=c.fy * fx / c.fx,
                       cx=v.get("cx", c.cx), cy=v.get("cy", c.cy), dist=dist)

    def pose(self, theta: np.ndarray, i: int) -> tuple[float, float, float]:
        """View ``i``'s camera pose ``(x, y, heading of the optical axis)`` under ``theta``."""
        v = self.views[i]
        yaw = 0.0 if v.head_deg is None else v.head_deg[1]
        if self.fixed_poses:
            return v.x, v.y, v.heading_deg + yaw
        d = theta[self.k + 3 * i: self.k + 3 * i + 3]
        return v.x + float(d[0]), v.y + float(d[1]), v.heading_deg + float(d[2]) + yaw

    def view_camera(self, cam: Camera, i: int) -> Camera:
        """The camera of view ``i``: the mount turned by the view's head pitch."""
        head = self.views[i].head_deg
        return cam if head is None else cam.with_attitude(cam.tilt_deg + head[0], cam.roll_deg)

    # ---------------------------------------------------------------- residuals
    def cols(self, i: int) -> np.ndarray:
        """The parameters view ``i``'s residuals depend on: the camera's and its pose's."""
        own = [] if self.fixed_poses else [self.k + 3 * i + a for a in range(3)]
        return np.array(list(range(self.k)) + own, dtype=np.int64)

    def residuals(self, theta: np.ndarray, scale_m: float, *, jacobian: bool = False
                  ) -> tuple[np.ndarray, list[tuple[slice, np.ndarray, np.ndarray]], int]:
        """Normalised residuals (lines / scale, landmarks / σ_px, then the pose and camera
        priors), their Jacobian with respect to ``theta`` as blocks ``(rows, columns, J)``
        when asked, and how many rows the views' (robust) residuals take."""
        s = self.s
        cam = self._checked(theta)
        rows: list[np.ndarray] = []
        blocks: list[tuple[slice, np.ndarray, np.ndarray]] = []
        at = 0
        for i in range(len(self.views)):
            r_i, J_i = self._view(theta, cam, i, scale_m, jacobian)
            rows.append(r_i)
            if jacobian:
                blocks.append((slice(at, at + len(r_i)), self.cols(i), J_i))
            at += len(r_i)
        robust = at
        # priors: each view's pose about its stated one, the camera about the initial one
        if not self.fixed_poses:
            sig = np.tile([s.pose_sigma_m or 1e-6, s.pose_sigma_m or 1e-6, s.pose_sigma_deg or 1e-6], len(self.views))
            rows.append(theta[self.k:] / sig)
            if jacobian:
                blocks.append((slice(at, at + len(sig)), np.arange(self.k, self.n), np.diag(1.0 / sig)))
            at += len(sig)
        start = self.start()
        for j, p in enumerate(self.free):
            sigma = s.prior_sigma.get(p)
            if sigma:
                rows.append(np.array([(theta[j] - start[j]) / sigma]))
                if jacobian:
                    blocks.append((slice(at, at + 1), np.array([j]), np.array([[1.0 / sigma]])))
                at += 1
        return np.concatenate(rows), blocks, robust

    def _checked(self, theta: np.ndarray) -> Camera:
        try:
            return self.camera(theta)
        except CameraError as exc:
            raise _Infeasible(str(exc)) from None

    def _view(self, theta: np.ndarray, cam: Camera, i: int, scale_m: float,
              jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        parts, jparts = [], []
        if self.uv[i] is not None:
            r, J = self._lines(theta, cam, i, scale_m, jacobian)
            parts.append(r)
            jparts.append(J)
        if self.views[i].landmarks:
            r, J = self._landmarks(theta, cam, i, jacobian)
            parts.append(r)
            jparts.append(J)
        r = np.concatenate(parts)
        return r, (np.vstack(jparts) if jacobian else None)

    def _line_distances(self, theta: np.ndarray, cam: Camera, i: int, *, jacobian: bool
                        ) -> tuple[np.ndarray, np.ndarray | None]:
        """Distances (m) of view ``i``'s ground points from the lines, and their derivatives
        by (x, y, heading, tilt, roll, height) when asked."""
        c0 = self.cam0
        fit = AttitudeFitness(self.grid, replace(cam, height_m=c0.height_m, tilt_deg=c0.tilt_deg,
                                                 roll_deg=c0.roll_deg), self.uv[i], max_range_m=self.s.max_range_m)
        vc = self.view_camera(cam, i)
        tilt, roll = vc.attitude_deg
        X = np.array([[*self.pose(theta, i), tilt - c0.tilt_deg, roll - c0.roll_deg, cam.height_m / c0.height_m]])
        d, J = fit.distances_with_jacobian(X, off_map_m=_OFF_MAP_M)
        if not jacobian:
            return d[0], None
        J = J[0].copy()
        J[:, 5] /= c0.height_m  # per unit scale → per metre of height
        return d[0], J

    def _lines(self, theta: np.ndarray, cam: Camera, i: int, scale_m: float,
               jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        d, Jd = self._line_distances(theta, cam, i, jacobian=jacobian)
        r = d / scale_m
        if not jacobian:
            return r, None
        J = np.zeros((len(d), len(self.cols(i))))
        analytic = {"height_m": 5, "tilt_deg": 3, "roll_deg": 4}
        for j, p in enumerate(self.free):
            if p in analytic:
                J[:, j] = Jd[:, analytic[p]] / scale_m
            else:  # an intrinsic: the rays themselves change
                J[:, j] = self._numeric(theta, j, lambda t: self._line_distances(
                    t, self._checked(t), i, jacobian=False)[0] / scale_m, r)
        if not self.fixed_poses:
            J[:, self.k: self.k + 3] = Jd[:, :3] / scale_m
        return r, J

    def _landmarks(self, theta: np.ndarray, cam: Camera, i: int,
                   jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        def project(t: np.ndarray) -> np.ndarray:
            c = self.view_camera(self._checked(t), i)
            x, y, h = self.pose(t, i)
            lms = self.views[i].landmarks
            pts = np.array([[lm.x, lm.y, lm.z] for lm in lms])
            uv, front = c.project(pts, x=x, y=y, heading_deg=h)
            obs = np.array([[lm.u, lm.v] for lm in lms])
            err = np.where(front[:, None], uv - obs, _BEHIND_PX)
            return err.ravel() / self.s.landmark_sigma_px

        r = project(theta)
        if not jacobian:
            return r, None
        cols = self.cols(i)
        J = np.zeros((len(r), len(cols)))
        for c, j in enumerate(cols):
            J[:, c] = self._numeric(theta, int(j), project, r)
        return r, J

    def _numeric(self, theta: np.ndarray, j: int, f: Any, r0: np.ndarray) -> np.ndarray:
        """Forward difference of ``f`` by parameter ``j``."""
        name = self.free[j] if j < self.k else None
        h = PARAMETERS[name][1] if name else (1e-4 if (j - self.k) % 3 < 2 else 1e-3)
        t = theta.copy()
        t[j] += h
        try:
            return (f(t) - r0) / h
        except _Infeasible:
            t[j] -= 2 * h
            return (r0 - f(t)) / h


class _Infeasible(Exception):
    """A parameter vector whose camera is not a camera (sees no ground, a negative height)."""


# a pixel whose ray misses the ground (or reaches past the range) counts as this far off a
# line: its residual is a constant, with no pull
_OFF_MAP_M = 1.0
_BEHIND_PX = 200.0


def _coef(cam: Camera, i: int) -> float:
    return float(cam.dist[i]) if cam.dist is not None and len(cam.dist) > i else 0.0


def _cauchy(r: np.ndarray) -> tuple[float, np.ndarray]:
    """Cauchy cost ``½ Σ log(1 + r²)`` and the IRLS weights ``1 / (1 + r²)``."""
    r2 = r * r
    return 0.5 * float(np.sum(np.log1p(r2))), 1.0 / (1.0 + r2)


def _normal_equations(model: _Model, r: np.ndarray, blocks: list[tuple[slice, np.ndarray, np.ndarray]],
                      robust: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``JᵀWJ`` and ``JᵀWr`` of the IRLS weights (Cauchy on the views' rows, 1 on the
    priors), summed block by block (each view touches the camera and its own pose only)."""
    _, w = _cauchy(r[:robust])
    W = np.concatenate([w, np.ones(len(r) - robust)])
    A = np.zeros((model.n, model.n))
    g = np.zeros(model.n)
    for rows, cols, J in blocks:
        JW = J * W[rows, None]
        A[np.ix_(cols, cols)] += np.einsum("ij,ik->jk", JW, J)  # einsum: no threaded BLAS for a few columns
        g[cols] += JW.T.dot(r[rows])
    return A, g, W


def _cost(model: _Model, t: np.ndarray, scale: float) -> float:
    """The Cauchy cost of the views' rows plus the quadratic priors (inf off the cameras)."""
    try:
        r, _, robust = model.residuals(t, scale)
    except _Infeasible:
        return math.inf
    return _cauchy(r[:robust])[0] + 0.5 * float(r[robust:] @ r[robust:])


def _solve(model: _Model, theta: np.ndarray, scale: float, iterations: int) -> np.ndarray:
    """Levenberg–Marquardt on the Cauchy loss at one scale."""
    lam = 1e-3
    c = _cost(model, theta, scale)
    for _ in range(iterations):
        r, blocks, robust = model.residuals(theta, scale, jacobian=True)
        A, g, _ = _normal_equations(model, r, blocks, robust)
        improved = converged = False
        for _try in range(8):
            step = -np.linalg.solve(A + lam * np.diag(np.maximum(np.diag(A), 1e-9)), g)
            t = theta + step
            ct = _cost(model, t, scale)
            if ct < c:
                converged = c - ct < 1e-9 * max(1.0, c) or float(np.max(np.abs(step[: model.k]))) < 1e-6
                theta, c, lam, improved = t, ct, max(lam / 3.0, 1e-7), True
                break
            lam *= 10.0
        if not improved or converged:
            break
    return theta


def _fit(model: _Model, theta: np.ndarray, scales: Sequence[float], iterations: int | None = None) -> np.ndarray:
    for scale in scales:
        theta = _solve(model, theta, scale, iterations or model.s.iterations)
    return theta


def calibrate_camera(camera: Camera, views: Sequence[CalibrationView], *, grid: MapGrid | None = None,
                     settings: CalibrationSettings | None = None) -> CalibrationResult:
    """Fit ``camera``'s free parameters to views with known poses.

    Parameters
    ----------
    camera : Camera
        The initial guess (image size, principal point, a focal length, height and tilt
        within the basin: a few centimetres, a few degrees, a tenth of the focal length).
    views : sequence of CalibrationView
        Images at known poses, with feature pixels (needs ``grid``) and/or landmarks.
    grid : MapGrid or None, keyword-only
        The map whose centre lines the feature pixels should lie on (its
        :meth:`~mapmatch.grid.MapGrid.distance_padded` field; a fine grid, 1–2 cm, fits
        best). None: landmarks only.
    settings : CalibrationSettings, keyword-only
        What is fitted and how (default: height, tilt, roll and focal length).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    MapmatchError
        When no view is given, the views have feature pixels but no ``grid`` is, there is
        less evidence than parameters, or the fit leaves the cameras that see the ground.
    """
    s = settings or CalibrationSettings()
    views = list(views)
    if not views:
        raise MapmatchError("a calibration needs at least one view")
    if grid is None and not any(v.landmarks for v in views):
        raise MapmatchError("views without landmarks need the map's grid to fit their lines to")
    model = _Model(camera, views, grid, s)
    n_evidence = sum(0 if u is None else len(u) for u in model.uv) + sum(2 * len(v.landmarks) for v in views)
    if n_evidence < 2 * model.k:
        raise MapmatchError(f"the views hold {n_evidence} residuals, too few to fit {model.k} parameters")
    try:
        theta = _fit(model, model.start(), s.scales_m)
        fitted = model.camera(theta)
    except _Infeasible as exc:
        raise MapmatchError(f"the calibration left the cameras that see the ground ({exc}); "
                            "start from a closer guess") from None
    sigma, how = _uncertainty(model, theta)
    return _result(model, theta, fitted, sigma, how)


def _uncertainty(model: _Model, theta: np.ndarray) -> tuple[np.ndarray, str]:
    """1-σ of the camera parameters: jackknife over views (≥ 3 views), else curvature."""
    s = model.s
    scale = s.scales_m[-1]
    n = len(model.views)
    if n >= 3:
        rest = []
        for i in range(n):
            sub = _Model(model.cam0, model.views[:i] + model.views[i + 1:], model.grid, s)
            t0 = np.concatenate([theta[: model.k], np.delete(theta[model.k:].reshape(-1, 3), i, axis=0).ravel()]) \
                if not model.fixed_poses else theta[: model.k].copy()
            try:
                rest.append(_fit(sub, t0, (scale,), iterations=10)[: model.k])
            except _Infeasible:
                continue
        if len(rest) >= 3:
            R = np.array(rest)
            m = len(R)
            return np.sqrt((m - 1) / m * np.sum((R - R.mean(axis=0)) ** 2, axis=0)), "jackknife"
    r, blocks, robust = model.residuals(theta, scale, jacobian=True)
    A, _, W = _normal_equations(model, r, blocks, robust)
    try:
        cov = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return np.full(model.k, np.inf), "curvature"
    # the loss's residuals are in scale units: their spread around the fit sets the scale
    dof = max(robust - model.n, 1)
    var = float(np.sum(W[:robust] * r[:robust] ** 2) / dof)
    return np.sqrt(np.maximum(np.diag(cov)[: model.k] * max(var, 1e-12), 0.0)), "curvature"


def _result(model: _Model, theta: np.ndarray, fitted: Camera, sigma: np.ndarray, how: str) -> CalibrationResult:
    scale = model.s.scales_m[-1]
    all_d, lm_err, per_view = [], [], []
    for i, v in enumerate(model.views):
        row: dict[str, Any] = {"source": v.source}
        if not model.fixed_poses:
            d = theta[model.k + 3 * i: model.k + 3 * i + 3]
            row.update(dx_m=float(d[0]), dy_m=float(d[1]), dheading_deg=float(d[2]))
        if model.uv[i] is not None:
            dist, _ = model._line_distances(theta, fitted, i, jacobian=False)
            seen = dist < _OFF_MAP_M
            row.update(points=int(seen.sum()), line_median_m=float(np.median(dist[seen])) if seen.any() else math.nan)
            all_d.append(dist[seen])
        if v.landmarks:
            r, _ = model._landmarks(theta, fitted, i, False)
            e = r.reshape(-1, 2) * model.s.landmark_sigma_px
            row["landmark_rms_px"] = float(np.sqrt(np.mean(np.sum(e * e, axis=1))))
            lm_err.append(e)
        per_view.append(row)
    d = np.concatenate(all_d) if all_d else np.zeros(0)
    inl = d[d <= 3 * scale]
    e = np.concatenate(lm_err) if lm_err else np.zeros((0, 2))
    values = {p: float(t) for p, t in zip(model.free, theta[: model.k])}
    sig = {p: float(v) for p, v in zip(model.free, sigma)}
    if "focal_px" in sig and math.isfinite(sig["focal_px"]):
        # the locator carries how well the focal length is known into every answer's covariance
        fitted = fitted.with_(focal_sigma_px=min(sig["focal_px"], 0.5 * min(fitted.fx, fitted.fy)))
    return CalibrationResult(
        camera=fitted, values=values, sigma=sig, uncertainty=how,
        line_median_m=float(np.median(inl)) if len(inl) else math.nan,
        line_rms_m=float(np.sqrt(np.mean(inl * inl))) if len(inl) else math.nan,
        line_inliers=float(len(inl) / len(d)) if len(d) else math.nan,
        landmark_rms_px=float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if len(e) else math.nan,
        views=per_view)


def calibrate(plugin: str, *, camera: Any, images: Sequence[Any], poses: Sequence[Sequence[float]],
              head_deg: Sequence[Sequence[float] | None] | None = None,
              landmarks: Sequence[Sequence[Any]] | None = None, lines: bool = True,
              settings: CalibrationSettings | None = None, registry: Any = None,
              **options: Any) -> CalibrationResult:
    """Fit a camera to images at known poses, as the plugin's locator sees them.

    Each image's feature pixels come from the plugin's extractor and are fitted to the
    plugin's map (``lines``), and/or its landmarks to their positions
    (:func:`calibrate_camera`).

    Parameters
    ----------
    plugin : str
        The map plugin (``"soccer_field"``).
    camera : Camera, mapping or path, keyword-only
        The initial guess (with ``head_deg``: of the mount, the camera at head angles 0).
    images : sequence of ndarray, keyword-only
        The images (BGR uint8, the camera's size).
    poses : sequence of (x, y, heading_deg), keyword-only
        Each image's pose: metres and degrees in the map frame.
    head_deg : sequence of (pitch_deg, yaw_deg) or None, keyword-only
        Each image's head angles (all or none).
    landmarks : sequence of sequences of Landmark, keyword-only
        Each image's clicked landmarks.
    lines : bool, keyword-only
        Fit the images' lines (False: landmarks only).
    settings : CalibrationSettings, keyword-only
        What is fitted and how.
    registry : PluginRegistry, keyword-only
        Where to find the plugin (default: the installed ones).
    **options
        The plugin's options (soccer_field: ``field=``, extractor options).

    Raises
    ------
    MapmatchError
        On lengths that do not match, a plugin whose matcher sees no lines (with ``lines``),
        bad images or poses, or a fit that fails (:func:`calibrate_camera`).
    """
    from ..geometry import load_camera
    from ..imageio import check_image
    from ..locator import Locator
    from ..matcher import Matcher

    cam = load_camera(camera)
    n = len(images)
    if len(poses) != n or (head_deg is not None and len(head_deg) != n) or (landmarks is not None
                                                                           and len(landmarks) != n):
        raise MapmatchError("images, poses, head_deg and landmarks must have one entry per image")
    heads = [None if head_deg is None or h is None else tuple(h) for h in (head_deg or [None] * n)]
    given = [h for h in heads if h is not None]
    if given and len(given) != n:
        raise MapmatchError("give head angles for every image or for none")
    # the extractor judges a line's width by the camera the images see: with head angles, the
    # mount turned by their mean pitch
    seen = cam if not given else cam.with_attitude(cam.tilt_deg + sum(h[0] for h in given) / n, cam.roll_deg)
    loc = Locator(plugin, camera=seen, registry=registry, **options)
    if lines and not isinstance(loc.matcher, Matcher):
        raise MapmatchError(f"plugin '{plugin}' sees no lines to fit: give landmarks and lines=False")
    views = []
    for i in range(n):
        try:
            x, y, h = (float(v) for v in poses[i])
        except (TypeError, ValueError):
            raise MapmatchError(f"pose {i} must be (x, y, heading_deg), got {poses[i]!r}") from None
        lms = tuple(landmarks[i]) if landmarks is not None else ()
        pixels = loc.matcher.extractor.extract(check_image(images[i], seen)).uv if lines else None
        if not lines and not lms:
            continue  # adds nothing to a landmark fit
        views.append(CalibrationView(x, y, h, pixels=pixels, landmarks=lms, head_deg=heads[i], source=str(i)))
    return calibrate_camera(cam, views, grid=loc.matcher.fine_grid if lines else None, settings=settings)
