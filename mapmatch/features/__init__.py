"""From feature pixels to the top view: the inverse perspective map (``GroundRectifier``), a
cheaper look at a shrunk image (``Downsampled``) and the ground a view spans (``view_extent_m``)."""

from .downsample import Downsampled
from .extent import view_extent_m
from .rectify import GroundRectifier

__all__ = ["Downsampled", "GroundRectifier", "view_extent_m"]
