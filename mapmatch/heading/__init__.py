"""Heading estimators: the top view's longest line (``HoughHeading``) and a gate around a
predicted heading (``GatedHeading``)."""

from ..contracts import HeadingEstimate
from .gated import GatedHeading
from .hough import HoughHeading

__all__ = ["GatedHeading", "HeadingEstimate", "HoughHeading"]
