"""Angles in degrees: wrapping to (−180, 180], signed differences, checked headings."""

from __future__ import annotations

import math

import numpy as np

from ..errors import MapmatchError

__all__ = ["wrap_deg", "angle_diff_deg", "finite_heading"]


def wrap_deg(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles to (−180, 180] degrees."""
    r = -((-np.asarray(a, dtype=float) + 180.0) % 360.0 - 180.0)
    return float(r) if np.ndim(r) == 0 else r


def finite_heading(h: object) -> float:
    """A heading prior as a finite float, degrees.

    Raises
    ------
    MapmatchError
        When ``h`` is not a number or not finite.
    """
    try:
        v = float(h)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise MapmatchError(f"heading prior must be a number of degrees, got {h!r}") from None
    if not math.isfinite(v):
        raise MapmatchError(f"heading prior must be finite, got {h!r}")
    return v


def angle_diff_deg(a: float | np.ndarray, b: float | np.ndarray) -> float | np.ndarray:
    """Signed smallest difference ``a − b`` in (−180, 180] degrees."""
    return wrap_deg(np.asarray(a, float) - np.asarray(b, float))
