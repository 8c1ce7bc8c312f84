"""How much ground a view's features span: what tells a view that can be located globally
from one that fits every repeat of its corner or line on the map."""

from __future__ import annotations

import numpy as np

from ..contracts import TopView

__all__ = ["view_extent_m"]


def view_extent_m(top: TopView) -> float:
    """The larger side of the bounding box of a top view's feature points, metres.

    The box is taken in the camera's ground frame (+x forward, +y left). A bottom camera's
    view of 0.2–1.25 m of carpet spans about a metre at most; a head camera's view of the
    field several metres.

    Parameters
    ----------
    top : TopView
        The view's points, shape (m, 2), metres.

    Returns
    -------
    float
        Metres; 0 for fewer than two points.

    Examples
    --------
    >>> view_extent_m(TopView(np.array([[0.5, -0.2], [1.5, 0.3], [0.9, 0.0]])))
    1.0
    """
    pts = np.asarray(top.points, float).reshape(-1, 2)
    if len(pts) < 2:
        return 0.0
    # one column at a time: a reduction along axis 0 of an (m, 2) array is 20× slower
    x, y = pts[:, 0], pts[:, 1]
    return float(max(x.max() - x.min(), y.max() - y.min()))
