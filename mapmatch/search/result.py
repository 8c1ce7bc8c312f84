"""What an optimiser returns, and the box it searches."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..errors import OptimiserError

__all__ = ["Objective", "OptimiseResult", "check_bounds"]

Objective = Callable[[np.ndarray], np.ndarray]


@dataclass
class OptimiseResult:
    """What an optimiser found.

    Attributes
    ----------
    x : ndarray, shape (d,)
        Best position.
    value : float
        Objective at ``x``.
    evaluations : int
        Objective evaluations spent.
    history : list of dict
        Optional per-iteration record (``positions`` (n, d), ``best_x``, ``best_value``).
    samples : tuple of ndarray or None
        Optional ``(X (k, d), f (k,))`` of evaluated points worth keeping (good particles),
        used for second-best hypotheses and confidence.
    """

    x: np.ndarray
    value: float
    evaluations: int
    history: list[dict[str, Any]] = field(default_factory=list)
    samples: tuple[np.ndarray, np.ndarray] | None = None


def check_bounds(bounds: Any) -> np.ndarray:
    """Validate a ``(d, 2)`` box of finite ``[low, high]`` rows with ``low ≤ high``."""
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise OptimiserError(f"bounds must have shape (d, 2), got {b.shape}")
    if not np.isfinite(b).all():
        raise OptimiserError("bounds must be finite")
    if (b[:, 1] < b[:, 0]).any():
        raise OptimiserError(f"bounds need low ≤ high in every row, got {b.tolist()}")
    return b
