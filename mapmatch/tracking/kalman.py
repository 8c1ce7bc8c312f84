"""The motion model of the tracker, in the standard notation of a Kalman filter.

State ``x = (x, y, heading)`` (metres, metres, degrees), covariance ``P`` (3, 3) in m², m·deg
and deg². :func:`predict` moves the state by an odometry reading ``u = (dx, dy, dθ)`` (in
the previous robot frame) and adds the process noise ``Q`` (:func:`motion_noise`);
:func:`update` fuses a fix ``z`` with covariance ``R``. Pure functions: no plugin, no
image, no state of their own (after FilterPy's ``kalman`` module).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..geometry import angle_diff_deg, wrap_deg
from ..sensors import odometry_reading

__all__ = ["predict_pose", "relative_motion", "motion_noise", "predict", "heading_jacobian_of", "update",
           "predict_scaled", "update_scaled", "update_heading", "OVERSHOOT_M"]

# below this the update's step is noise, whatever its direction
OVERSHOOT_M = 0.05


def predict_pose(pose: np.ndarray, odometry: Sequence[float] | None) -> np.ndarray:
    """Move ``pose`` = ``(x, y, heading_deg)`` by ``odometry`` = ``(dx, dy, dtheta_deg)``.

    The translation is in the robot frame of the previous pose (+x forward along the
    heading, +y to its left, metres); ``dtheta_deg`` turns counter-clockwise.

    Returns
    -------
    ndarray, shape (3,)

    Examples
    --------
    >>> predict_pose(np.array([1.0, 2.0, 90.0]), (0.5, 0.0, 10.0)).round(6).tolist()
    [1.0, 2.5, 100.0]
    """
    p = np.asarray(pose, float)
    if odometry is None:
        return p.copy()
    dx, dy, dth = odometry_reading(odometry)
    h = math.radians(p[2])
    return np.array([p[0] + dx * math.cos(h) - dy * math.sin(h),
                     p[1] + dx * math.sin(h) + dy * math.cos(h),
                     wrap_deg(p[2] + dth)])


def relative_motion(start: np.ndarray, end: np.ndarray) -> tuple[float, float, float]:
    """The odometry ``(dx, dy, dtheta_deg)`` that moves pose ``start`` to ``end``: the
    inverse of :func:`predict_pose`.

    Examples
    --------
    >>> [round(v, 6) for v in relative_motion(np.array([1.0, 2.0, 90.0]), np.array([1.0, 2.5, 100.0]))]
    [0.5, 0.0, 10.0]
    """
    a, b = np.asarray(start, float), np.asarray(end, float)
    h = math.radians(a[2])
    wx, wy = b[0] - a[0], b[1] - a[1]
    return (float(wx * math.cos(h) + wy * math.sin(h)), float(-wx * math.sin(h) + wy * math.cos(h)),
            float(wrap_deg(b[2] - a[2])))


def motion_noise(odometry: Sequence[float] | None, sigma: Sequence[float]) -> np.ndarray:
    """Process noise ``Q`` (3, 3) of one odometry step.

    ``sigma`` = (metres, fraction of the distance moved, degrees, fraction of the turn):
    the 1-σ of each translation axis is ``sigma[0] + sigma[1]·|(dx, dy)|`` and of the
    heading ``sigma[2] + sigma[3]·|dθ|``.
    """
    st, kt, sr, kr = (float(v) for v in sigma)
    dx, dy, dth = odometry_reading(odometry) if odometry is not None else (0.0, 0.0, 0.0)
    t = st + kt * math.hypot(dx, dy)
    r = sr + kr * abs(dth)
    return np.diag([t * t, t * t, r * r])


def predict(x: np.ndarray, P: np.ndarray | None, odometry: Sequence[float] | None,
            Q: np.ndarray | None, *, heading_jacobian: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """The prior: ``x`` moved by ``odometry`` and ``P + Q`` (``P`` None stays None: no
    estimate yet; ``Q`` None adds nothing).

    ``heading_jacobian``: the extended Kalman filter's ``F P Fᵀ + Q`` instead, with
    ``F = ∂ predict_pose / ∂ x`` (:func:`heading_jacobian_of`): the odometry's translation is
    turned by the estimated heading, so the heading's uncertainty spreads the position across
    the motion (a 1° error over a 90 m step is 1.6 m) and a fix that corrects the position
    across the motion corrects the heading too.
    """
    xp = predict_pose(x, odometry)
    if P is None or Q is None:
        return xp, P
    if not heading_jacobian or odometry is None:
        return xp, P + Q
    F = np.eye(len(P))
    F[:2, 2] = heading_jacobian_of(x, odometry)
    Pn = F @ np.asarray(P, float) @ F.T
    Pn[:3, :3] += Q
    return xp, 0.5 * (Pn + Pn.T)


def heading_jacobian_of(x: np.ndarray, odometry: Sequence[float]) -> np.ndarray:
    """``∂(x, y)/∂heading`` of :func:`predict_pose` at pose ``x`` with ``odometry``: the
    translation turned a quarter turn, metres per degree, shape (2,).

    Examples
    --------
    >>> [round(float(v), 6) + 0.0 for v in heading_jacobian_of(np.zeros(3), (180.0 / math.pi, 0.0, 0.0))]
    [0.0, 1.0]
    """
    dx, dy, _ = odometry_reading(odometry)
    h = math.radians(float(np.asarray(x, float)[2]))
    k = math.pi / 180.0
    return np.array([k * (-dx * math.sin(h) - dy * math.cos(h)), k * (dx * math.cos(h) - dy * math.sin(h))])


def update(x: np.ndarray, P: np.ndarray | None, z: np.ndarray, R: np.ndarray | None, *,
           overshoot_m: float = OVERSHOOT_M) -> tuple[np.ndarray, np.ndarray | None]:
    """The posterior of prior ``(x, P)`` and a fix ``(z, R)``: ``K = P (P + R)⁻¹``,
    ``x + K (z − x)`` (the heading's innovation wrapped), ``(I − K) P``.

    Without a prior covariance, a non-finite one or a singular ``P + R`` the fix is taken
    as it is (``(z, R)``). So is an update that would move the position farther from the
    prior than the fix lies (and more than ``overshoot_m``): a prior sure of one axis and
    correlated with the other turns a fix a few σ off along the first into a jump along the
    second.

    Returns
    -------
    x : ndarray, shape (3,)
    P : ndarray, shape (3, 3), or None
        None when the fix has no covariance.
    """
    z = np.asarray(z, float)
    Rc = None if R is None else np.asarray(R, float).copy()
    if P is None or R is None or not (np.isfinite(Rc).all() and np.isfinite(P).all()):
        return z, Rc
    fused = _pose_update(np.asarray(x, float), np.asarray(P, float), z, Rc, overshoot_m)
    return (z, Rc) if fused is None else fused


def _pose_update(s: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray,
                 overshoot_m: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The Kalman update of a state ``s`` (n,) whose first three entries are the pose, with
    covariance ``P`` (n, n), by a fix ``z`` of the pose alone (``H = [I₃ 0]``, noise ``R``):
    ``K = P Hᵀ (H P Hᵀ + R)⁻¹``, ``s + K ν`` (the heading's innovation wrapped),
    ``(I − K H) P``. None where the fix is to be taken as it is (a singular ``H P Hᵀ + R``,
    or an overshoot: see :func:`update`)."""
    nu = z - s[:3]
    nu[2] = float(angle_diff_deg(z[2], s[2]))
    try:
        K = np.linalg.solve(P[:3, :3] + R, P[:3, :]).T  # shape (n, 3); P symmetric
    except np.linalg.LinAlgError:
        return None
    step = K @ nu
    if math.hypot(step[0], step[1]) > max(math.hypot(nu[0], nu[1]), overshoot_m):
        return None
    KH = np.zeros_like(P)
    KH[:, :3] = K
    Pn = (np.eye(len(s)) - KH) @ P
    out = s + step
    out[2] = wrap_deg(out[2])
    return out, 0.5 * (Pn + Pn.T)


def predict_scaled(x: np.ndarray, b: float, P: np.ndarray | None, odometry: Sequence[float] | None,
                   Q: np.ndarray | None, *, heading_jacobian: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`predict` with the odometry's distance scale error ``b`` (a fraction) as a fourth
    state: the pose moves by ``(1 + b)·(dx, dy)`` and the covariance ``P`` (4, 4; the last
    row and column are ``b``'s) grows by ``Q`` (3, 3) and by ``b``'s share,
    ``F P Fᵀ`` with ``∂(x, y)/∂b = R(heading)·(dx, dy)`` (and with ``heading_jacobian``
    ``∂(x, y)/∂heading`` too, as :func:`predict`'s). ``b`` itself stays (a bias).

    Returns
    -------
    x : ndarray, shape (3,)
    P : ndarray, shape (4, 4), or None

    Examples
    --------
    >>> x, P = predict_scaled(np.zeros(3), 0.1, np.diag([0.0, 0.0, 0.0, 0.01]), (10.0, 0.0, 0.0), None)
    >>> [round(float(v), 6) + 0.0 for v in x], round(float(P[0, 0]), 6), round(float(P[0, 3]), 6)
    ([11.0, 0.0, 0.0], 1.0, 0.1)
    """
    if odometry is None:
        return predict_pose(x, None), P
    dx, dy, dth = odometry_reading(odometry)
    xp = predict_pose(x, ((1.0 + b) * dx, (1.0 + b) * dy, dth))
    if P is None:
        return xp, None
    h = math.radians(float(x[2]))
    F = np.eye(4)
    F[0, 3] = dx * math.cos(h) - dy * math.sin(h)
    F[1, 3] = dx * math.sin(h) + dy * math.cos(h)
    if heading_jacobian:  # as predict's, of the corrected translation
        F[:2, 2] = heading_jacobian_of(x, ((1.0 + b) * dx, (1.0 + b) * dy, dth))
    Pn = F @ np.asarray(P, float) @ F.T
    if Q is not None:
        Pn[:3, :3] += Q
    return xp, 0.5 * (Pn + Pn.T)


def update_scaled(x: np.ndarray, b: float, P: np.ndarray | None, z: np.ndarray, R: np.ndarray | None, *,
                  overshoot_m: float = OVERSHOOT_M) -> tuple[np.ndarray, float, np.ndarray | None]:
    """:func:`update` of the state ``(x, b)`` (``P`` (4, 4), ``b`` the odometry's scale error)
    by a fix ``z`` of the pose alone (``H = [I₃ 0]``). Where :func:`update` would take the
    fix as it is, the pose is the fix, ``b`` stays and its rows of ``P`` lose their
    correlation with the pose.

    Returns
    -------
    x : ndarray, shape (3,)
    b : float
    P : ndarray, shape (4, 4), or None
    """
    z = np.asarray(z, float)
    Rc = None if R is None else np.asarray(R, float)
    if P is None or Rc is None or not (np.isfinite(Rc).all() and np.isfinite(P).all()):
        return _taken(z, b, P, Rc)
    P = np.asarray(P, float)
    fused = _pose_update(np.append(np.asarray(x, float), b), P, z, Rc, overshoot_m)
    if fused is None:
        return _taken(z, b, P, Rc)
    out, Pn = fused
    return out[:3], float(out[3]), Pn


def _taken(z: np.ndarray, b: float, P: np.ndarray | None,
           R: np.ndarray | None) -> tuple[np.ndarray, float, np.ndarray | None]:
    """The fix taken as it is: pose ``z`` with covariance ``R``, ``b`` with its own variance."""
    if R is None:
        return z, b, None
    Pn = np.zeros((4, 4))
    Pn[:3, :3] = R
    Pn[3, 3] = np.nan if P is None else float(np.asarray(P, float)[3, 3])  # NaN: unknown
    return z, b, Pn


def update_heading(x: np.ndarray, P: np.ndarray, heading_deg: float, var_deg2: float) -> tuple[np.ndarray, np.ndarray]:
    """The posterior of a state ``x`` (its third entry the heading, degrees; any further ones,
    such as the odometry's scale error, follow) with covariance ``P`` (n, n) and a reading of
    the heading alone (a compass) with variance ``var_deg2``.

    Returns
    -------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)

    Examples
    --------
    >>> x, P = update_heading(np.array([0.0, 0.0, 10.0]), np.diag([1.0, 1.0, 4.0]), 20.0, 4.0)
    >>> round(float(x[2]), 6), round(float(P[2, 2]), 6)
    (15.0, 2.0)
    """
    x = np.asarray(x, float).copy()
    P = np.asarray(P, float)
    S = float(P[2, 2]) + float(var_deg2)
    if not (S > 0 and math.isfinite(S)):
        return x, P.copy()
    K = P[:, 2] / S
    nu = float(angle_diff_deg(heading_deg, x[2]))
    x = x + K * nu
    x[2] = wrap_deg(x[2])
    Pn = P - np.outer(K, P[2, :])
    return x, 0.5 * (Pn + Pn.T)
