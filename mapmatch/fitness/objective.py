"""An objective with a penalty subtracted, keeping the inner objective's interface."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

__all__ = ["PenalisedObjective"]


class PenalisedObjective:
    """``objective(X) − penalty(X)``, keeping the wrapped objective's interface.

    The base of the terms the matcher subtracts from a fitness (negative evidence, a
    position prior). Attributes it lacks (``grid``, ``headings``, ``n_points``, ...) are
    the wrapped objective's; its ``coarse`` version, if any, is wrapped the same way.
    Subclasses define :meth:`penalty` and :meth:`dense_penalty`.

    Parameters
    ----------
    objective : callable
        A fitness of candidates (n, d) → (n,), e.g. :class:`Fitness`.
    """

    def __init__(self, objective: Any) -> None:
        self.objective = objective
        inner = getattr(objective, "coarse", None)
        if inner is not None:
            self.coarse = self._around(inner)

    def _around(self, inner: Any) -> "PenalisedObjective":
        """The same penalty around another objective."""
        other = copy.copy(self)
        other.__dict__.pop("coarse", None)
        other.__dict__.pop("_terms", None)  # what a subclass cached of the old objective
        PenalisedObjective.__init__(other, inner)
        return other

    def __getattr__(self, name: str) -> Any:
        if name == "objective":
            raise AttributeError(name)
        return getattr(self.objective, name)

    def penalty(self, X: np.ndarray) -> np.ndarray:
        """The subtracted term for candidates of shape (n, d), → (n,)."""
        raise NotImplementedError

    def dense_penalty(self, base: np.ndarray) -> np.ndarray:
        """The subtracted term at every cell of ``base`` (the objective's dense values)."""
        raise NotImplementedError

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """The penalised objective for candidates of shape (n, d), → (n,)."""
        X = np.atleast_2d(np.asarray(X, float))
        return self.objective(X) - self.penalty(X)

    def cell_terms(self) -> tuple | None:
        """None: a penalty of its own has no compiled kernel (a subclass with one returns its
        arguments; see :class:`~mapmatch.search.CellObjective`)."""
        return None

    def add_evaluations(self, n: int) -> None:
        """Count ``n`` evaluations made outside :meth:`__call__`."""
        self.objective.evaluations += int(n)

    def dense(self) -> np.ndarray:
        """The penalised objective at every cell (and candidate heading)."""
        base = self.objective.dense()
        return base - self.dense_penalty(base)
