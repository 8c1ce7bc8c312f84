"""Every lattice point of the box: the paper's 21 600-cell baseline, by dense correlation
when the objective offers it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import OptimiserError
from .result import Objective, OptimiseResult, check_bounds

__all__ = ["Exhaustive"]


@dataclass
class Exhaustive:
    """Evaluate every lattice point of the box and keep the best (the paper's baseline).

    The lattice is the map's cells for ``(x, y)`` (and ``steps`` for other dimensions).
    When the objective has a ``dense()`` method (dense correlation of the whole map), that
    is used for two-dimensional problems instead of evaluating point by point.

    Parameters
    ----------
    chunk : int
        Candidates evaluated per call of the objective when no dense path exists.
    """

    chunk: int = 4096
    name: str = "exhaustive"

    def maximise(
        self,
        f: Objective,
        bounds: np.ndarray,
        *,
        rng: Any = None,
        steps: np.ndarray | None = None,
        record: bool = False,
    ) -> OptimiseResult:
        """Maximise ``f`` over the lattice of ``bounds`` with spacing ``steps``."""
        b = check_bounds(bounds)
        grid = getattr(f, "grid", None)
        if hasattr(f, "dense") and getattr(f, "mode", None) == "nearest" and len(b) in (2, 3):
            return self._dense(f, b, grid)
        if steps is None:
            raise OptimiserError("the exhaustive optimiser needs lattice steps for this objective")
        axes = [_lattice(lo, hi, s) for (lo, hi), s in zip(b, np.asarray(steps, float))]
        mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(b))
        vals = np.concatenate([np.asarray(f(mesh[i:i + self.chunk]), float)
                               for i in range(0, len(mesh), self.chunk)])
        k = int(np.argmax(vals))
        return OptimiseResult(mesh[k].copy(), float(vals[k]), len(mesh), samples=(mesh, vals))

    @staticmethod
    def _dense(f, b, grid) -> OptimiseResult:
        """Dense correlation over every cell (and every candidate heading in a 3-D box)."""
        values = f.dense()
        if values.ndim == 2:
            values = values[None]
        heads = np.asarray(getattr(f, "headings", None) if values.shape[0] > 1 else [0.0], float)
        hmask = np.ones(len(heads), bool) if len(b) == 2 else (heads >= b[2, 0] - 1e-9) & (heads <= b[2, 1] + 1e-9)
        rows, cols = values.shape[1:]
        xs = grid.cell_to_world(np.column_stack([np.arange(cols), np.zeros(cols)]))[:, 0]
        ys = grid.cell_to_world(np.column_stack([np.zeros(rows), np.arange(rows)]))[:, 1]
        cmask = (xs >= b[0, 0] - 1e-9) & (xs <= b[0, 1] + 1e-9)
        rmask = (ys >= b[1, 0] - 1e-9) & (ys <= b[1, 1] + 1e-9)
        if not cmask.any() or not rmask.any() or not hmask.any():
            raise OptimiserError("the search box holds no map cell")
        sub = values[np.ix_(hmask, rmask, cmask)]
        H, Y, Xs = np.meshgrid(heads[hmask], ys[rmask], xs[cmask], indexing="ij")
        cols_ = [Xs.ravel(), Y.ravel()] + ([H.ravel()] if len(b) == 3 else [])
        X = np.column_stack(cols_)
        flat = sub.ravel()
        k = int(np.argmax(flat))
        return OptimiseResult(X[k].copy(), float(flat[k]), int(flat.size), samples=(X, flat))


def _lattice(lo: float, hi: float, step: float) -> np.ndarray:
    if step <= 0 or hi - lo < step:
        return np.array([(lo + hi) / 2])
    n = int(np.floor((hi - lo) / step + 1e-9))
    start = lo + ((hi - lo) - (n - 1) * step) / 2 if n > 0 else lo
    return start + step * np.arange(max(n, 1))
