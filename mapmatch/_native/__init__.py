"""What the compiled kernels share: the C headers (``common.h``: the geometry and raster
helpers every kernel inlines; ``buffers.h``: argument checking through the buffer protocol)
and the conversions of their Python wrappers.

Each stage's kernels live beside it (``mapmatch/<stage>/_ckernels.c``, built at install
time; ``mapmatch/<stage>/_kernels.py`` allocates the outputs and calls them). An input that
already is a C-contiguous array of the dtype the callers pass goes to C as it is; anything
else is converted here, once.
"""

from __future__ import annotations

import numpy as np

__all__ = ["f8", "real", "i8", "rows"]

F8 = np.dtype(np.float64)
F4 = np.dtype(np.float32)
I8 = np.dtype(np.int64)


# ----------------------------------------------------------------- conversions (slow path)
def f8(a):
    """``a`` as an aligned, C-contiguous float64 array (itself when it already is one)."""
    return np.require(a, F8, "CA")


def real(a):
    """A raster as an aligned, C-contiguous float32 or float64 array: float32 stays float32
    (the kernels read it in float32), anything else becomes float64."""
    a = np.asarray(a)
    return np.require(a, F4 if a.dtype == F4 else F8, "CA")


def i8(a, name: str):
    """Indices as an aligned, C-contiguous int64 array; indices must be integers."""
    a = np.asarray(a)
    if a.dtype.kind not in "iub":
        raise TypeError(f"{name} must be an integer array, got {a.dtype}")
    return np.require(a, I8, "CA")


def rows(a) -> int:
    """Length of the first axis (0 for a scalar: the C layer then names the wrong ndim)."""
    return a.shape[0] if a.ndim else 0
