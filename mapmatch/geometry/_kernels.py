"""The compiled geometry of the pinhole camera: the inverse perspective map and the
world-from-camera rotation (``_ckernels.c``, built at install time; these wrappers allocate
the outputs). The rotation helpers in C are shared with the fitness, polish and levelling
kernels (``mapmatch/_native/common.h``)."""

from __future__ import annotations

import numpy as np

from .._native import f8 as _f8
from .._native import rows as _rows
from . import _ckernels as _c

_empty = np.empty

__all__ = ["ground_points"]


# ----------------------------------------------------------------- the camera
def ground_points(uv, intrinsics, R, height, max_range):
    """The inverse perspective map of a pinhole camera (no lens distortion), in one pass.

    ``uv`` (n, 2) pixels; ``intrinsics`` = (fx, fy, cx, cy); ``R`` (3, 3) world-from-camera
    rotation; ``max_range`` < 0 for no range limit. Returns ground offsets (n, 2), NaN
    where the ray does not hit the ground ahead or lands beyond range, and the valid flags
    (n,): the arithmetic of :meth:`mapmatch.camera.Camera.pixels_to_ground`, in its order.
    """
    try:
        n = len(uv)
        ground, valid = _empty((n, 2)), _empty(n, np.bool_)
        _c.ground_points(uv, intrinsics, R, height, max_range, ground, valid)
    except TypeError:
        uv, intrinsics, R = _f8(uv), _f8(intrinsics), _f8(R)
        n = _rows(uv)
        ground, valid = _empty((n, 2)), _empty(n, np.bool_)
        _c.ground_points(uv, intrinsics, R, height, max_range, ground, valid)
    return ground, valid


def _rotation(h_deg, tilt_deg, roll_deg):
    """World-from-camera rotation (conventions: Rz · Ry · Rx · B), its 9 entries, and the
    heading's and tilt's cosine and sine."""
    return _c._rotation(h_deg, tilt_deg, roll_deg)
