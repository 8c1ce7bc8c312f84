"""From feature pixels to the top view: the inverse perspective map (``GroundRectifier``) and a
cheaper look at a shrunk image (``Downsampled``)."""

from .downsample import Downsampled
from .rectify import GroundRectifier

__all__ = ["Downsampled", "GroundRectifier"]
