"""Priors as soft constraints: the tracker's odometry prediction, and the camera's attitude."""

from __future__ import annotations

from typing import Any

import numpy as np

from .objective import PenalisedObjective

__all__ = ["AttitudePrior", "PositionPrior"]


class PositionPrior(PenalisedObjective):
    """``objective(X) − weight · ½ · (d / sigma)²``, with ``d`` the distance of a candidate's
    ``(x, y)`` from ``centre``; keeps the objective's interface.

    A tracked frame is searched in a small box around the odometry prediction. Without a
    prior, any place in the box that fits slightly better wins, so the pose drifts along a
    lone line and locks onto a near twin of the view; the prior makes the search the
    maximum a posteriori of a Gaussian motion model.

    Parameters
    ----------
    objective : callable
        A fitness (:class:`~mapmatch.fitness.Fitness`, an attitude fitness, a penalised
        one); candidates of shape (n, d ≥ 2) with ``x, y`` first.
    centre : (float, float)
        The predicted position, metres.
    sigma_m : float
        1-σ of the prediction, metres.
    weight : float
        Score (eq. 11 units) of a 1-σ offset is ``weight / 2``.
    heading_deg, sigma_deg : float or None, keyword-only
        A predicted heading and its 1-σ, degrees: candidates that carry a heading (third
        column) pay the same kind of penalty for turning away from it. None: position only.
    """

    def __init__(self, objective: Any, centre: tuple[float, float], sigma_m: float, weight: float, *,
                 heading_deg: float | None = None, sigma_deg: float | None = None) -> None:
        self.centre = (float(centre[0]), float(centre[1]))
        self.sigma_m, self.weight = float(sigma_m), float(weight)
        self.heading_deg = None if heading_deg is None or sigma_deg is None else float(heading_deg)
        self.sigma_deg = None if self.heading_deg is None else float(sigma_deg)
        super().__init__(objective)

    def penalty(self, X: np.ndarray) -> np.ndarray:
        """The subtracted term for candidates of shape (n, d ≥ 2), → (n,)."""
        d2 = ((X[:, 0] - self.centre[0]) ** 2 + (X[:, 1] - self.centre[1]) ** 2) / self.sigma_m**2
        if self.heading_deg is not None and X.shape[1] >= 3:
            dh = (X[:, 2] - self.heading_deg + 180.0) % 360.0 - 180.0
            d2 = d2 + (dh / self.sigma_deg) ** 2
        return 0.5 * self.weight * d2

    def dense_penalty(self, base: np.ndarray) -> np.ndarray:
        """The subtracted term at every cell of the grid, shape (rows, cols)."""
        rows, cols = base.shape[-2:]
        cc, rr = np.meshgrid(np.arange(cols), np.arange(rows))
        xy = self.grid.cell_to_world(np.column_stack([cc.ravel(), rr.ravel()]))
        return self.penalty(xy).reshape(rows, cols)


class AttitudePrior(PenalisedObjective):
    """``objective(X) − weight · ½ · Σ ((c − c₀) / σ)²`` over a full pose's attitude columns
    ``c = (Δtilt, Δroll, height scale)`` (around ``c₀ = (0, 0, 1)``, the nominal camera, or
    an attitude sensor's reading ``(Δtilt, Δroll, 1)``).

    A view of two far, parallel lines fixes four of a full pose's six numbers: the polish
    can slide along the rest (tilt against distance, roll against heading) and eq. (11)
    prefers wherever the paint's small biases push it, centimetres that cost tens of
    centimetres of position. Paying for attitude corrections the camera's wobble makes
    unlikely makes the polished score a maximum a posteriori.

    Parameters
    ----------
    objective : callable
        A fitness of full poses (n, 6), e.g. :class:`~mapmatch.attitude.AttitudeFitness`
        or a penalised one.
    sigma : (float, float, float)
        1-σ of Δtilt (degrees), Δroll (degrees) and the height scale.
    weight : float
        Score (eq. 11 units) of a 1-σ correction is ``weight / 2``.
    centre : (float, float), keyword-only
        ``(Δtilt, Δroll)`` of ``c₀``, degrees (default: the nominal camera's ``(0, 0)``).
    """

    def __init__(self, objective: Any, sigma: tuple[float, float, float], weight: float, *,
                 centre: tuple[float, float] = (0.0, 0.0)) -> None:
        self.sigma = np.asarray(sigma, float).reshape(3)
        self.centre = np.array([float(centre[0]), float(centre[1]), 1.0])
        self.weight = float(weight)
        super().__init__(objective)

    def penalty(self, X: np.ndarray) -> np.ndarray:
        """The subtracted term for full poses of shape (n, 6), → (n,)."""
        e = (X[:, 3:6] - self.centre) / self.sigma
        return 0.5 * self.weight * (e * e).sum(axis=1)

    def dense_penalty(self, base: np.ndarray) -> np.ndarray:
        """Full poses have no dense form."""
        raise NotImplementedError("an attitude prior scores full poses only")
