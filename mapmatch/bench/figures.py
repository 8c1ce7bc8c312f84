"""The paper's figures as PNGs (matplotlib with the Agg backend: no display needed).

* :func:`fitness_surface` — Fig. 9: equation (11) for every placement of one frame;
* :func:`swarm_snapshots` — Fig. 10: the particles at iterations 1, 10, 20 and 40;
* :func:`error_rounds` — Fig. 11–12: mean position and heading error per round;
* :func:`error_histograms` — the distribution of both errors;
* :func:`sequence_errors` — position error along a tracked sequence, with its events.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import MapmatchError

__all__ = ["available", "fitness_surface", "swarm_snapshots", "error_rounds", "error_histograms", "sequence_errors"]


def available() -> bool:
    """Whether matplotlib is installed (the ``bench`` extra: ``pip install 'mapmatch[bench]'``)."""
    return importlib.util.find_spec("matplotlib") is not None


def _plt():
    if not available():
        raise MapmatchError("figures need matplotlib: pip install 'mapmatch[bench]'")
    import matplotlib

    matplotlib.use("Agg", force=True)  # files only; never a window
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return p


def _marks(ax: Any, truth: Sequence[float] | None, found: Sequence[float] | None) -> None:
    if truth is not None:
        ax.plot(truth[0], truth[1], "o", mfc="none", mec="red", ms=12, mew=2, label="truth")
    if found is not None:
        ax.plot(found[0], found[1], "x", color="cyan", ms=10, mew=2, label="located")
    if truth is not None or found is not None:
        ax.legend(loc="upper right", fontsize=8)


def fitness_surface(path: str | Path, values: np.ndarray, extent: np.ndarray, *,
                    truth: Sequence[float] | None = None, found: Sequence[float] | None = None,
                    title: str = "Fitness (eq. 11) for every placement") -> Path:
    """Fig. 9: a heat map of the fitness over the map.

    Parameters
    ----------
    path : str or Path
        PNG to write.
    values : ndarray, shape (rows, cols)
        Fitness per cell; rows grow with +y (the map grid's orientation).
    extent : ndarray, shape (2, 2)
        ``[[xmin, xmax], [ymin, ymax]]`` of the cells' outer edges, metres.
    truth, found : (x, y), optional, keyword-only
        Markers for the true and the located position, metres.
    title : str, keyword-only
        Figure title.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5.4))
    (x0, x1), (y0, y1) = np.asarray(extent, float)
    im = ax.imshow(values, origin="lower", extent=(x0, x1, y0, y1), cmap="viridis", aspect="equal")
    fig.colorbar(im, ax=ax, shrink=0.8, label="f")
    _marks(ax, truth, found)
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
    return _save(fig, path)


def swarm_snapshots(path: str | Path, history: Sequence[Mapping[str, Any]], *, extent: np.ndarray,
                    background: np.ndarray | None = None, iterations: Sequence[int] = (1, 10, 20, 40),
                    truth: Sequence[float] | None = None,
                    title: str = "Particle swarm") -> Path:
    """Fig. 10: the swarm's particles (and gBest) at some iterations.

    Parameters
    ----------
    path : str or Path
        PNG to write.
    history : sequence of mapping
        Per iteration: ``positions`` (n, d ≥ 2), ``best_x`` (d,), ``best_value`` (the
        optimiser's record; iteration 1 is ``history[0]``).
    extent : ndarray, shape (2, 2)
        Map extent, metres.
    background : ndarray, shape (rows, cols), optional, keyword-only
        Drawn under the particles (e.g. the fitness surface).
    iterations : sequence of int, keyword-only
        1-based iterations to show (clamped to the recorded ones).
    truth : (x, y), optional, keyword-only
        True position marker.
    title : str, keyword-only
        Figure title.
    """
    plt = _plt()
    its = [max(1, min(int(i), len(history))) for i in iterations] if history else []
    fig, axes = plt.subplots(1, max(1, len(its)), figsize=(4.2 * max(1, len(its)), 3.4), squeeze=False)
    (x0, x1), (y0, y1) = np.asarray(extent, float)
    for ax, it in zip(axes[0], its):
        h = history[it - 1]
        if background is not None:
            ax.imshow(background, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys_r", aspect="equal")
        P = np.asarray(h["positions"], float)
        ax.plot(P[:, 0], P[:, 1], ".", color="orange", ms=5)
        b = np.asarray(h["best_x"], float)
        ax.plot(b[0], b[1], "*", color="red", ms=12)
        if truth is not None:
            ax.plot(truth[0], truth[1], "o", mfc="none", mec="lime", ms=12, mew=2)
        ax.set(xlim=(x0, x1), ylim=(y0, y1), title=f"iteration {it} (gBest f={float(h['best_value']):.3f})")
        ax.tick_params(labelsize=7)
    if not its:
        axes[0][0].text(0.5, 0.5, "no swarm history", ha="center", va="center")
    fig.suptitle(title)
    return _save(fig, path)


def error_rounds(path: str | Path, series: Mapping[str, tuple[np.ndarray, np.ndarray]], *,
                 paper: tuple[float, float] | None = (11.23, 6.25)) -> Path:
    """Fig. 11–12: mean position error (cm) and heading error (°) per round.

    Parameters
    ----------
    path : str or Path
        PNG to write.
    series : mapping of label to (position_cm, heading_deg)
        Per-round means, each shape (rounds,).
    paper : (float, float) or None, keyword-only
        The paper's overall means, drawn as dashed reference lines.
    """
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8))
    for label, (p, h) in series.items():
        r = np.arange(1, len(p) + 1)
        a.plot(r, p, "o-", label=label)
        b.plot(r, h, "o-", label=label)
    if paper is not None:
        a.axhline(paper[0], ls="--", color="grey", label="paper (mean)")
        b.axhline(paper[1], ls="--", color="grey", label="paper (mean)")
    a.set(xlabel="round", ylabel="mean position error (cm)", title="Position error per round (Fig. 11)")
    b.set(xlabel="round", ylabel="mean heading error (°)", title="Heading error per round (Fig. 12)")
    for ax in (a, b):
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return _save(fig, path)


def error_histograms(path: str | Path, series: Mapping[str, tuple[np.ndarray, np.ndarray]], *,
                     limits: tuple[float, float] = (30.0, 15.0)) -> Path:
    """Histograms of position error (cm) and heading error (°), every answered frame.

    Errors beyond twice the limit are collected in the last bin, so wrong-place answers
    stay visible without flattening the rest.
    """
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, k, lim, unit in ((a, 0, limits[0], "cm"), (b, 1, limits[1], "°")):
        bins = np.linspace(0, 2 * lim, 41)
        for label, s in series.items():
            v = np.asarray(s[k], float)
            v = v[np.isfinite(v)]
            ax.hist(np.minimum(v, 2 * lim - 1e-9), bins=bins, histtype="step", lw=1.5, label=label)
        ax.axvline(lim, color="red", ls="--", lw=1, label="success limit")
        ax.set(xlabel=f"error ({unit}; last bin: ≥ {2 * lim:g})", ylabel="frames", yscale="log")
        ax.legend(fontsize=8)
    a.set_title("Position error")
    b.set_title("Heading error")
    return _save(fig, path)


def sequence_errors(path: str | Path, pos_err_m: np.ndarray, *, fps: float, events: Sequence[int] = (),
                    flagged: np.ndarray | None = None, limit_m: float = 0.30) -> Path:
    """Position error along a tracked sequence, with events (kidnaps) and flagged frames."""
    plt = _plt()
    t = np.arange(len(pos_err_m)) / fps
    fig, ax = plt.subplots(figsize=(11, 3.4))
    ax.plot(t, 100 * np.asarray(pos_err_m, float), lw=0.6, label="position error")
    if flagged is not None and np.any(flagged):
        f = np.asarray(flagged, bool)
        ax.plot(t[f], 100 * np.asarray(pos_err_m, float)[f], ".", ms=2, color="orange", label="not confident")
    for i, e in enumerate(events):
        ax.axvline(e / fps, color="red", lw=0.8, label="kidnap" if i == 0 else None)
    ax.axhline(100 * limit_m, color="grey", ls="--", lw=0.8)
    ax.set(xlabel="time (s)", ylabel="cm", yscale="symlog", title="Tracking: position error")
    ax.legend(fontsize=8)
    return _save(fig, path)
