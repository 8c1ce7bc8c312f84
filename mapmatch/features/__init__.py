"""From feature pixels to the top view: the inverse perspective map (``GroundRectifier``), a
cheaper look at a shrunk image (``Downsampled``), the ground a view spans (``view_extent_m``) and
the thin-band run test extractors build on (``line_runs``)."""

from .downsample import Downsampled
from .extent import view_extent_m
from .rectify import GroundRectifier
from .runs import line_runs

__all__ = ["Downsampled", "GroundRectifier", "line_runs", "view_extent_m"]
