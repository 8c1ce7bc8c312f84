"""Fitting a plugin's calibration on its integrity bench: the confidence logistic and the
covariance scale.

The numbers in a plugin's ``tuning.py`` come from here (``mapmatch bench --integrity
--fit``): the logistic of :class:`~mapmatch.uncertainty.IntegrityModel` by regularised
maximum likelihood over the bench's found answers (ordinary frames and failure modes
together), and the factor that makes the 1-σ ellipse hold the truth in 68 % of the right,
confident answers.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..uncertainty.integrity import WEIGHTS, Evidence, IntegrityModel

__all__ = ["fit_integrity", "covariance_factor", "evidence_of"]


def evidence_of(row: Mapping[str, Any]) -> Evidence | None:
    """The :class:`Evidence` of an integrity row (its ``ev_*`` entries), or None."""
    if "ev_score" not in row:
        return None
    f = lambda k, d=math.nan: d if row.get(f"ev_{k}") is None else float(row[f"ev_{k}"])  # noqa: E731
    return Evidence(score=f("score"), margin=f("margin", math.inf), chance_z=f("chance_z"),
                    log10_nfa=f("log10_nfa"), explained=f("explained"), attitude_sigmas=f("attitude_sigmas", 0.0),
                    points=int(f("points", 0.0)), tight=f("tight"), recall=f("recall"))


def fit_integrity(rows: Iterable[Mapping[str, Any]], base: IntegrityModel, *, l2: float = 0.01,
                  ordinary_weight: float = 1.0, ordinary: tuple[str, ...] = ("ordinary",),
                  weights: Sequence[str] = WEIGHTS) -> IntegrityModel:
    """``base`` with its logistic's bias and weights fitted to the rows' found answers.

    Parameters
    ----------
    rows : iterable of mapping
        Integrity rows (:func:`~mapmatch.bench.integrity.row_of`) with their evidence.
    base : IntegrityModel
        The tolerances and the ``found`` thresholds (kept).
    l2 : float, keyword-only
        Ridge penalty on the weights (not the bias).
    ordinary_weight : float, keyword-only
        Weight of the rows of the ``ordinary`` groups in the likelihood (the mix of a
        user's frames is mostly ordinary).
    ordinary : tuple of str, keyword-only
        The ordinary groups.
    weights : sequence of str, keyword-only
        The weights fitted (names of :data:`~mapmatch.uncertainty.integrity.WEIGHTS`); the
        others are set to 0.

    Returns
    -------
    IntegrityModel
    """
    unknown = [k for k in weights if k not in WEIGHTS]
    if unknown or not weights:
        raise ValueError(f"weights must be some of {', '.join(WEIGHTS)}, got {list(weights)!r}")
    cols = [WEIGHTS.index(k) for k in weights]
    X, y, w = [], [], []
    for r in rows:
        e = evidence_of(r)
        if e is None or not r.get("truth", True) and not r["found"] or not base.found(e):
            continue
        X.append(np.concatenate([[1.0], base.terms(e)[cols]]))
        y.append(float(bool(r["right"])))
        w.append(ordinary_weight if r["group"] in ordinary else 1.0)
    if len(X) < 20 or len(set(y)) < 2:
        raise ValueError("too few found answers (or all alike) to fit a confidence")
    A, t, wt = np.array(X), np.array(y), np.array(w)
    beta = np.zeros(A.shape[1])
    ridge = l2 * np.eye(A.shape[1])
    ridge[0, 0] = 0.0
    for _ in range(100):  # Newton's method on the penalised log-likelihood
        p = 1.0 / (1.0 + np.exp(-np.clip(A @ beta, -700, 700)))
        g = A.T @ (wt * (t - p)) - ridge @ beta
        H = A.T @ (A * (wt * p * (1 - p))[:, None]) + ridge
        step = np.linalg.solve(H + 1e-9 * np.eye(len(beta)), g)
        beta += step
        if np.abs(step).max() < 1e-8:
            break
    fitted = dict.fromkeys(WEIGHTS, 0.0) | {k: float(v) for k, v in zip(weights, beta[1:])}
    return replace(base, bias=float(beta[0]), **fitted)


def covariance_factor(rows: Iterable[Mapping[str, Any]], *, groups: tuple[str, ...]) -> float:
    """The factor the position covariances of the right, confident answers of ``groups``
    need for their 1-σ ellipse (Mahalanobis² ≤ 2.30) to hold 68 % of them.

    Returns
    -------
    float
        Multiply the covariance (its scale ``κ``) by this; NaN with fewer than 20 answers.
    """
    d2 = []
    for r in rows:
        if r["group"] in groups and r["right"] and r["confident"] and r.get("cov_xy") is not None:
            c = np.asarray(r["cov_xy"], float)
            d = np.array([r["dx"], r["dy"]])
            try:
                d2.append(float(d @ np.linalg.solve(c, d)))
            except np.linalg.LinAlgError:
                continue
    if len(d2) < 20:
        return math.nan
    return float(np.quantile(d2, 0.68) / 2.30)
