"""What an optimiser returns, and the box it searches."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from ..errors import OptimiserError

__all__ = ["CellObjective", "Objective", "OptimiseResult", "check_bounds"]

Objective = Callable[[np.ndarray], np.ndarray]


@runtime_checkable
class CellObjective(Protocol):
    """An objective of positions ``(x, y)`` whose value a compiled kernel can compute itself
    (:class:`~mapmatch.fitness.Penalised` on map cells): a swarm then runs its rounds in one call.
    """

    def cell_terms(self) -> tuple | None:
        """The compiled kernel's arguments after the candidates
        (:func:`mapmatch.fitness._kernels.penalised_cells`), or None when this objective has none."""
        ...

    def add_evaluations(self, n: int) -> None:
        """Count ``n`` evaluations made by the kernel (as calling the objective counts them)."""
        ...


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
