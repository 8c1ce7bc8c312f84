"""Negative evidence: map features a pose says the camera should see, but it does not.

Equation (11) only asks whether the *seen* points fall on map features. A view of one
straight line fits every placement along that line equally well; what tells them apart
is the carpet the camera sees *without* lines. :class:`Coverage` samples the camera's
ground footprint once, marks per frame which samples are far from every observed
feature, and scores a pose by the share of its expected map features that went unseen::

    missed(X) = Σ_k L(X ∘ F_k) · U_k / (Σ_k L(X ∘ F_k) + ε)

with ``F_k`` the footprint samples, ``L`` the (slightly dilated) map feature raster and
``U_k`` = 1 where nothing was observed near ``F_k``. A sample whose pixel does not show
the ground (a robot or a goal stands in front of it: ``FeaturePixels.visible``) is left
out of both sums: what the camera could not see is no evidence. Matchers subtract
``λ · missed`` from equation (11); see :class:`Penalised`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ..errors import MapmatchError
from ..geometry import Camera
from ..grid import MapGrid
from ..polish.attitude import camera_rays
from . import _kernels as kernels
from .cells import _rotate
from .objective import PenalisedObjective

__all__ = ["Footprint", "Coverage", "Penalised"]


@dataclass(frozen=True)
class Footprint:
    """Ground samples the camera sees, in its ground frame (+x forward, +y left), metres.

    Attributes
    ----------
    samples : ndarray, shape (k, 2)
        Lattice points on the ground whose pixels fall inside the image.
    spacing_m : float
        Lattice spacing.
    uv : ndarray of int, shape (k, 2), or None
        The samples' pixels (column, row) in the nominal camera, rounded (visibility masks).
    pixels : ndarray, shape (k, 2), or None
        The same pixels unrounded: where :meth:`seen_by` and attitude-corrected poses
        re-project the samples from.
    """

    samples: np.ndarray
    spacing_m: float
    uv: np.ndarray | None = None
    pixels: np.ndarray | None = None

    def visible(self, mask: np.ndarray | None, *, scale: int = 1) -> np.ndarray:
        """Which samples a visibility mask (``FeaturePixels.visible``) shows, shape (k,), bool.

        ``scale``: the mask is that many times smaller than the image (``FeaturePixels.scale``);
        each sample is looked up in the block that holds its pixel.
        """
        if mask is None or self.uv is None:
            return np.ones(len(self.samples), bool)
        mask = np.asarray(mask, bool)
        k = int(scale)
        u = np.clip(self.uv[:, 0] // k, 0, mask.shape[1] - 1)
        v = np.clip(self.uv[:, 1] // k, 0, mask.shape[0] - 1)
        return mask[v, u]

    def seen_by(self, camera: Camera) -> "Footprint":
        """The same pixels' ground points as ``camera`` (e.g. the nominal one re-tilted by a
        frame's levelled attitude) sees them: the frame in which that camera's top view lies.

        Samples whose rays miss the ground or land beyond twice the footprint's reach (a
        camera turned far up, as no levelling returns: rays near the horizon) are left out.
        Without ``pixels``, the footprint itself.
        """
        if self.pixels is None or len(self.samples) == 0:
            return self
        reach = float(np.hypot(self.samples[:, 0], self.samples[:, 1]).max())
        ground, keep = camera.pixels_to_ground(self.pixels, max_range_m=2.0 * reach)
        if keep.all():
            return Footprint(ground, self.spacing_m, self.uv, self.pixels)
        uv = None if self.uv is None else self.uv[keep]
        return Footprint(ground[keep], self.spacing_m, uv, self.pixels[keep])

    @classmethod
    def of(cls, camera: Camera, *, range_m: float = 3.5, spacing_m: float = 0.1,
           margin_px: float = 4.0) -> "Footprint":
        """The lattice of ground points within ``range_m`` that ``camera`` images."""
        r = np.arange(-range_m, range_m + 1e-9, spacing_m)
        g = np.stack(np.meshgrid(r, r), axis=-1).reshape(-1, 2)
        g = g[np.hypot(g[:, 0], g[:, 1]) <= range_m]
        uv, front = camera.project(g)
        inside = front & (uv[:, 0] >= margin_px) & (uv[:, 0] <= camera.width - 1 - margin_px)
        inside &= (uv[:, 1] >= margin_px) & (uv[:, 1] <= camera.height - 1 - margin_px)
        return cls(g[inside], spacing_m, np.rint(uv[inside]).astype(np.int64), uv[inside])


class Coverage:
    """Share of expected map features that the frame did not show, for candidate poses.

    Parameters
    ----------
    grid : MapGrid
        The map (its ``features`` are dilated by ``dilate`` cells so that a lattice
        coarser than a line still hits every line it crosses).
    footprint : Footprint
        The camera's ground samples.
    points : ndarray, shape (m, 2)
        Observed feature points of this frame (camera ground frame, metres).
    tolerance_m : float, keyword-only
        A sample counts as "seen" when an observed point lies within this distance
        (plus ``slope`` × its range, for the larger errors of far points).
    slope : float, keyword-only
        Growth of the tolerance with range.
    epsilon : float, keyword-only
        Added to the expected count so that a handful of expected samples does not
        decide a pose (in samples).
    pad : int, optional, keyword-only
        Pad the feature raster by at least this many cells: with a
        :class:`~mapmatch.fitness.Fitness`'s padding the two read the same cell indices
        (:meth:`missed_cells`).
    visible : ndarray of bool, shape (k,), optional, keyword-only
        Which footprint samples the frame shows (:meth:`Footprint.visible`); the others
        count neither as expected nor as missed. Default: all.
    camera : Camera, optional, keyword-only
        The nominal camera that poses of six columns ``(x, y, heading, Δtilt, Δroll,
        height scale)`` correct (:class:`~mapmatch.attitude.AttitudeFitness`'s): such a
        pose's footprint is the samples' pixels re-projected through its own attitude,
        so that the negative evidence moves with the lines a polish re-projects (needs
        ``footprint.pixels``). None: every pose reads the footprint as given.
    """

    def __init__(self, grid: MapGrid, footprint: Footprint, points: np.ndarray, *, tolerance_m: float = 0.12,
                 slope: float = 0.04, epsilon: float = 20.0, dilate: int = 1, pad: int | None = None,
                 visible: np.ndarray | None = None, camera: Camera | None = None) -> None:
        self.grid, self.footprint, self.epsilon = grid, footprint, epsilon
        F = footprint.samples
        self.unseen = self._unseen(F, np.asarray(points, float), tolerance_m, slope)
        reach = float(np.hypot(F[:, 0], F[:, 1]).max()) if len(F) else 0.0
        self._reach = int(math.ceil(reach / grid.cell_m))
        self._pad = max(self._reach + 2, 0 if pad is None else int(pad))
        self._L = grid.features_padded(self._pad, dilate=dilate)  # built once per map
        self._Lflat = self._L.ravel()
        vis = np.ones(len(F), np.float32) if visible is None else np.asarray(visible, bool).astype(np.float32)
        if vis.shape != (len(F),):
            raise MapmatchError(f"visible must have one flag per footprint sample ({len(F)}), got shape {vis.shape}")
        self._visible_f = vis
        self._unseen_f = self.unseen.astype(np.float32) * vis  # an unseen sample counts only if visible
        self._shown = np.flatnonzero(vis)  # the samples that count at all
        self._unseen_shown = self._unseen_f[self._shown].astype(np.float64)
        self._Fc_shown = np.ascontiguousarray(F[self._shown] / grid.cell_m)  # footprint in cells
        self._geo = np.array([*grid.origin, grid.cell_m, self._pad], float)
        self._reach_flat = self._reach * (self._L.shape[1] + 1)  # farthest flat offset of a sample
        self._offsets: dict[float, np.ndarray] = {}  # flat footprint offsets per heading
        self._rays = self._cam = None
        if camera is not None and footprint.pixels is not None:
            self._rays = np.ascontiguousarray(camera_rays(camera, footprint.pixels[self._shown]))
            self._cam = np.array([*camera.attitude_deg, camera.height_m], float)
        self.evaluations = 0

    def _unseen(self, F: np.ndarray, pts: np.ndarray, tol: float, slope: float) -> np.ndarray:
        """Samples with no observed point (both on the map's cells) within ``tol + slope × range``."""
        tolerance = tol + slope * np.hypot(F[:, 0], F[:, 1])
        return kernels.unseen_samples(np.ascontiguousarray(pts.reshape(-1, 2)), float(self.grid.cell_m),
                                      np.ascontiguousarray(F, float), tolerance)

    def missed(self, X: np.ndarray) -> np.ndarray:
        """Share of expected features unseen for poses ``(x, y, heading, ...)``, shape (n,).

        Poses of six columns read the footprint through their own attitude when the
        coverage has a ``camera``.
        """
        X = np.ascontiguousarray(np.atleast_2d(np.asarray(X, float)))
        self.evaluations += len(X)
        if self._rays is not None and X.shape[1] >= 6:
            return kernels.missed_attitude_poses(X, self._rays, self._cam, self._geo, self._L, self._unseen_shown,
                                                 float(self.epsilon))
        return kernels.missed_poses(X, self._geo, self._L, self._Fc_shown, self._unseen_shown, float(self.epsilon))

    def missed_at(self, X: np.ndarray, heading_deg: float) -> np.ndarray:
        """:meth:`missed` of positions ``(x, y)`` (n, 2) at one heading, on the map's cells.

        The rotated footprint is rounded to cells once per heading and each position to
        its cell, as equation (11)'s ``"nearest"`` mode does: one gather per candidate.
        """
        X = np.atleast_2d(np.asarray(X, float))
        # a centre inside the padding keeps every rotated sample inside the raster
        return self.missed_cells(self.grid.flat_index(X[:, :2], pad=self._pad), heading_deg)

    @property
    def padded_shape(self) -> tuple[int, int]:
        """Shape of the padded feature raster that :meth:`missed_cells` indexes."""
        return self._L.shape  # type: ignore[return-value]

    def missed_cells(self, base: np.ndarray, heading_deg: float) -> np.ndarray:
        """:meth:`missed_at` with the camera on flat cell indices of :attr:`padded_shape`
        (each at least the footprint's reach inside the raster), shape (n,)."""
        self.evaluations += len(base)
        base = np.asarray(base, np.int64).reshape(-1)
        if base.size and not (self._reach_flat <= base.min() and base.max() < self._Lflat.size - self._reach_flat):
            raise MapmatchError("missed_cells: a base cell lies closer to the raster's edge than the footprint's reach")
        return kernels.missed_shares(self._Lflat, base, self._flat_offsets(float(heading_deg)), self._unseen_shown,
                                     float(self.epsilon))

    def _cell_terms(self, heading_deg: float) -> tuple:
        """What the C kernel reads of the negative evidence."""
        return self._Lflat, self._flat_offsets(heading_deg), self._unseen_shown, float(self.epsilon)

    def _flat_offsets(self, heading_deg: float) -> np.ndarray:
        """Flat raster offsets of the shown samples, rotated to ``heading_deg`` (cached)."""
        if heading_deg not in self._offsets:
            samples = self.footprint.samples[self._shown]
            off = np.rint(_rotate(samples, heading_deg) / self.grid.cell_m).astype(np.int64)
            self._offsets[heading_deg] = off[:, 1] * self._L.shape[1] + off[:, 0]
        return self._offsets[heading_deg]

    def dense_missed(self, heading_deg: float) -> np.ndarray:
        """:meth:`missed` at every cell of the grid for one heading, shape (rows, cols)."""
        cell = self.grid.cell_m
        off = np.rint(_rotate(self.footprint.samples, heading_deg) / cell).astype(np.int64)
        R = self._reach
        all_t = np.zeros((2 * R + 1, 2 * R + 1), np.float32)
        un_t = np.zeros_like(all_t)
        np.add.at(all_t, (off[:, 1] + R, off[:, 0] + R), self._visible_f)
        np.add.at(un_t, (off[:, 1] + R, off[:, 0] + R), self._unseen_f)
        k = self._pad - R
        L = self._L[k:-k, k:-k]
        expected = cv2.matchTemplate(L, all_t, cv2.TM_CCORR)
        missed = cv2.matchTemplate(L, un_t, cv2.TM_CCORR)
        self.evaluations += expected.size
        return (missed / (expected + self.epsilon)).astype(np.float64)


class Penalised(PenalisedObjective):
    """``objective(X) − weight · coverage.missed(X)``, keeping the objective's interface.

    Parameters
    ----------
    objective : callable
        A fitness such as :class:`~mapmatch.fitness.Fitness` (its ``dense()`` is kept).
    coverage : Coverage
        The negative-evidence term.
    weight : float
        λ, in units of equation (11).
    heading_deg : float or None
        The fixed heading of a two-column objective (None when candidates carry it).
    """

    def __init__(self, objective: Any, coverage: Coverage, weight: float, heading_deg: float | None) -> None:
        self.coverage, self.weight, self.heading_deg = coverage, weight, heading_deg
        super().__init__(objective)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """The penalised objective for candidates of shape (n, d), → (n,)."""
        X = np.atleast_2d(np.asarray(X, float))
        obj = self.objective
        terms = self._fused() if X.shape[1] == 2 else None
        if terms is not None:
            # both read the same cells: one compiled pass per candidate (the swarm's hot path)
            obj.evaluations += len(X)
            self.coverage.evaluations += len(X)
            return kernels.penalised_cells(np.ascontiguousarray(X), *terms)
        return obj(X) - self.penalty(X)

    def cell_terms(self) -> tuple | None:
        """The C kernel's arguments after the candidates for this objective of ``(x, y)`` on
        map cells (:class:`~mapmatch.search.CellObjective`), or None."""
        return self._fused()

    def add_evaluations(self, n: int) -> None:
        """Count ``n`` evaluations made by the kernel, as :meth:`__call__` counts them."""
        self.objective.evaluations += int(n)
        self.coverage.evaluations += int(n)

    def _fused(self) -> tuple | None:
        """The arguments of the C kernel for this objective, or
        None when it is not a one-heading ``"nearest"`` fitness on the coverage's raster
        (built on first use)."""
        if "_terms" not in self.__dict__:
            obj = self.objective
            ok = (getattr(obj, "mode", None) == "nearest" and len(obj.matrices) == 1
                  and obj.padded_shape == self.coverage.padded_shape and self.heading_deg is not None)
            self._terms = ((*obj._cell_terms(), *self.coverage._cell_terms(float(self.heading_deg)), float(self.weight))
                           if ok else None)
        return self._terms

    def penalty(self, X: np.ndarray) -> np.ndarray:
        """``λ · missed`` for candidates of shape (n, d), → (n,)."""
        if X.shape[1] == 2:
            return self.weight * self.coverage.missed_at(X, float(self.heading_deg))
        return self.weight * self.coverage.missed(X)

    def dense_penalty(self, base: np.ndarray) -> np.ndarray:
        """``λ · missed`` at every cell (and candidate heading), by dense correlation."""
        if base.ndim == 2:
            return self.weight * self.coverage.dense_missed(float(self.heading_deg))
        return self.weight * np.stack([self.coverage.dense_missed(float(h)) for h in self.headings])
