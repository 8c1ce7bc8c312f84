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

__all__ = ["fit_integrity", "covariance_factor", "fit_held_scale", "evidence_of"]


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
    d2, _ = _ellipse_d2(rows, groups=groups)
    if len(d2) < 20:
        return math.nan
    return float(np.quantile(d2, 0.68) / 2.30)


def _ellipse_d2(rows: Iterable[Mapping[str, Any]], *, groups: tuple[str, ...],
                used: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """The squared Mahalanobis distances of the right, confident answers of ``groups`` under
    their position covariance (with ``used``, a Calibration, its held factor divided out), and
    each answer's camera correction in σ (NaN: 0); both shape (n,)."""
    d2, a = [], []
    for r in rows:
        if r["group"] not in groups or not (r["right"] and r["confident"]) or r.get("cov_xy") is None:
            continue
        c = float(r.get("ev_attitude_sigmas") or 0.0)
        cov = np.asarray(r["cov_xy"], float)
        if used is not None:
            cov = cov / used.held_factor(c)
        d = np.array([r["dx"], r["dy"]])
        try:
            d2.append(float(d @ np.linalg.solve(cov, d)))
        except np.linalg.LinAlgError:
            continue
        a.append(c if math.isfinite(c) else 0.0)
    return np.array(d2), np.array(a)


def fit_held_scale(sets: Sequence[Iterable[Mapping[str, Any]]], *, used: Any,
                   groups: tuple[str, ...] = ("ordinary", "bench"),
                   gains: Sequence[float] = tuple(np.arange(0.0, 5.01, 0.25)),
                   caps: Sequence[float] = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0)) -> dict[str, Any]:
    """The held covariance's scale (``Calibration.held_scale``, ``held_gain``,
    ``held_cap_sigmas``) under which the 1-σ ellipse holds 68 % of the right, confident
    answers of every set alike.

    For each relative gain ``g`` and cap ``c`` on a grid, the scale ``f`` that pools the sets to
    68 % is found (as :func:`covariance_factor`), and the pair whose worst set lies nearest 68 %
    wins; the covariance is then ``f × (1 + g × min(correction, c))`` of the curvature's.

    Parameters
    ----------
    sets : sequence of iterable of mapping
        Integrity rows (``cov_xy``, ``dx``, ``dy``, ``ev_attitude_sigmas``), one iterable per
        bench run (e.g. each seed of the ordinary frames and of the default bench).
    used : Calibration, keyword-only
        The calibration the rows were made with: its held factor is divided out first.
    groups : tuple of str, keyword-only
        The rows' groups that count (frames as the camera was told).
    gains, caps : sequence of float, keyword-only
        The grid.

    Returns
    -------
    dict
        ``held_scale``, ``held_gain``, ``held_cap_sigmas`` and ``shares`` (each set's share
        inside its ellipse under them).

    Raises
    ------
    ValueError
        When a set has fewer than 20 right, confident answers with a covariance.
    """
    data = [_ellipse_d2(rows, groups=groups, used=used) for rows in sets]
    for d2, _ in data:
        if len(d2) < 20:
            raise ValueError(f"a set has {len(d2)} right, confident answers with a covariance; need 20")
    best = None
    for g in gains:
        for cap in caps:
            scaled = [d2 / (1.0 + g * np.minimum(a, cap)) for d2, a in data]
            f = float(np.quantile(np.concatenate(scaled), 0.68) / 2.30)
            shares = [float(np.mean(s / f <= 2.30)) for s in scaled]
            worst = max(abs(s - 0.68) for s in shares)
            if best is None or worst < best[0] - 1e-12:
                best = (worst, f, float(g), float(cap), shares)
    _, f, g, cap, shares = best
    return {"held_scale": f, "held_gain": f * g, "held_cap_sigmas": cap, "shares": shares}
