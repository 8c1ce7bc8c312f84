"""The global search of the aerial matcher: a sweep of the whole box at a coarser level,
then each of its peaks checked at the coarse level.

Every heading a compass allows (or the whole circle without one) and every scale the
altitude's uncertainty allows is correlated with the map at the **sweep level** (twice the
coarse cell by default): there a heading or scale off by half a lattice step moves the
view's rim by about one cell, so the lattice can be twice as coarse as at the coarse level,
and the map has a quarter of the cells — an eighth of the work per heading and scale
(:class:`~mapmatch_aerial.scan.SpectralScan` transforms the map once for all of them). The
sweep's best distinct places are then scanned again at the **coarse level** in a small box
around each, at the neighbouring headings and scales of the finer lattice: their scores
there rank them (and give the margin the confidence reads), as the coarse scan of the whole
box would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mapmatch.errors import NoFeaturesError
from mapmatch.result import AttitudeCorrection, Hypothesis
from mapmatch.search import grid_peaks, separated_peaks

from .fitness import LevelMap, ViewPoints
from .scan import SpectralScan, template_extent

__all__ = ["Lattice", "SweepSearch", "pooled"]


def pooled(view: ViewPoints, cell_m: float) -> ViewPoints:
    """One point per cell of ``cell_m`` (metres): the one of largest weight (the first of
    equal weights), as a level pools the map's edges."""
    key = np.floor(view.xy / cell_m).astype(np.int64)
    order = np.argsort(-view.weight, kind="stable")
    _, first = np.unique(key[order], axis=0, return_index=True)
    sel = order[np.sort(first)]
    return ViewPoints(view.xy[sel], view.theta[sel], view.weight[sel])


@dataclass(frozen=True)
class Lattice:
    """The headings and scales a level steps through.

    Attributes
    ----------
    headings : ndarray, shape (n,)
        Degrees.
    scales : ndarray, shape (m,)
        Factors on the view's offsets.
    heading_step, scale_step : float
        Their spacing (a step of 0 means only that value).
    """

    headings: np.ndarray
    scales: np.ndarray
    heading_step: float
    scale_step: float


@dataclass(frozen=True)
class SweepSearch:
    """Sweep level, then coarse level (see the module docstring).

    Parameters
    ----------
    sweep : LevelMap
        The sweep level.
    coarse : LevelMap
        The coarse level (its scores are the hypotheses').
    peaks : int
        Distinct sweep peaks checked at the coarse level.
    keep : int
        Hypotheses returned (best first).
    separation_m : float
        Peaks closer than this are one place.
    scale_limits : (float, float)
        The scales the check may reach (the altitude's allowed range).
    """

    sweep: LevelMap
    coarse: LevelMap
    peaks: int
    keep: int
    separation_m: float
    scale_limits: tuple[float, float] = (1.0, 1.0)

    def run(self, sweep_view: ViewPoints, coarse_view: ViewPoints, lattice: Lattice, fine: Lattice,
            bounds: np.ndarray) -> tuple[list[Hypothesis], int]:
        """The best distinct hypotheses (coarse-level scores; ``attitude.height_scale`` is the scale).

        Parameters
        ----------
        sweep_view, coarse_view : ViewPoints
            The view pooled to each level's cell.
        lattice : Lattice
            What the sweep steps through.
        fine : Lattice
            The coarse level's steps (its ``headings`` and ``scales`` are unused).
        bounds : ndarray, shape (2, 2)
            ``[[xmin, xmax], [ymin, ymax]]`` of the camera's ground point, metres.

        Returns
        -------
        hypotheses : list of Hypothesis
        evaluations : int
            Placements scored.

        Raises
        ------
        NoFeaturesError
            When no placement scores at all.
        """
        rows, evals = self._sweep(sweep_view, lattice, bounds)
        if not rows:
            raise NoFeaturesError("no placement of the view matches the map")
        starts = separated_peaks(np.array(rows), None, self.peaks, self.separation_m, strict=True)
        out: list[np.ndarray] = []
        for r in starts:
            row, n = self._check(coarse_view, r, fine, bounds)
            out.append(row)
            evals += n
        keep = separated_peaks(np.array(out), None, self.keep, self.separation_m, strict=True)
        return [Hypothesis(float(r[0]), float(r[1]), float(r[2]), float(r[3]),
                           attitude=AttitudeCorrection(height_scale=float(r[4]))) for r in keep], evals

    def _sweep(self, view: ViewPoints, lattice: Lattice, bounds: np.ndarray) -> tuple[list[tuple], int]:
        level = self.sweep
        box = level.cell_box(bounds)
        scan = SpectralScan(level, box, extent=template_extent(view, lattice.headings, lattice.scales, level.cell_m))
        rows: list[tuple] = []
        evals = 0
        for k in lattice.scales:
            for h in lattice.headings:
                f = scan.dense(view, float(h), float(k))
                evals += f.size
                rr, cc, vals = grid_peaks(f, self.peaks)
                xy = level.cell_centre(cc + box[0], rr + box[2])
                rows.extend((float(p[0]), float(p[1]), float(h), float(v), float(k)) for v, p in zip(vals, xy))
        return rows, evals

    def _check(self, view: ViewPoints, start: np.ndarray, fine: Lattice, bounds: np.ndarray) -> tuple[np.ndarray, int]:
        """One sweep peak at the coarse level: a box of one sweep cell around it, then the
        neighbouring headings, then the neighbouring scales at the best heading; the best
        ``(x, y, heading, score, scale)``."""
        level, reach = self.coarse, self.sweep.cell_m
        x, y, h, _, k = (float(v) for v in start[:5])
        b = np.array([[max(x - reach, bounds[0, 0]), min(x + reach, bounds[0, 1])],
                      [max(y - reach, bounds[1, 0]), min(y + reach, bounds[1, 1])]])
        box = level.cell_box(b)
        evals = 0

        def best_of(h: float, k: float) -> np.ndarray:
            nonlocal evals
            f = level.dense(view, h, box, k)
            evals += f.size
            r, c = divmod(int(np.argmax(f)), f.shape[1])
            p = level.cell_centre(c + box[0], r + box[2])
            return np.array([p[0], p[1], h, float(f[r, c]), k])

        best = best_of(h, k)
        if fine.heading_step > 0:
            best = max([best] + [best_of(h + d, k) for d in (-fine.heading_step, fine.heading_step)],
                       key=lambda r: r[3])
        lo, hi = self.scale_limits
        if fine.scale_step > 0:
            ks = [k + d for d in (-fine.scale_step, fine.scale_step) if lo - 1e-9 <= k + d <= hi + 1e-9]
            best = max([best] + [best_of(best[2], kk) for kk in ks], key=lambda r: r[3])
        return best, evals
