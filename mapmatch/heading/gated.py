"""A heading estimator that trusts its inner one only near the prior (tracking)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..contracts import HeadingEstimate
from ..geometry import angle_diff_deg, wrap_deg

__all__ = ["GatedHeading"]


@dataclass(frozen=True)
class GatedHeading:
    """A heading estimator that trusts its inner one only near the prior.

    While tracking, the odometry prediction is a better heading than a line seen in a
    single frame (a centre-circle chord or a curve may snap the line heading 45° off);
    a line heading within ``max_deg`` of the prior refines it, any other falls back to
    the prior (the matcher then sweeps headings around it, if its settings say so).

    Parameters
    ----------
    inner : object
        ``inner.estimate(top, prior_deg) -> HeadingEstimate`` (e.g. ``HoughHeading``).
    max_deg : float
        Largest accepted difference from the prior, degrees.
    """

    inner: Any
    max_deg: float = 12.0

    def estimate(self, top: Any, prior_deg: float) -> HeadingEstimate:
        """The inner estimate if it is within ``max_deg`` of ``prior_deg``, else the prior."""
        est = self.inner.estimate(top, prior_deg)
        if est.source != "prior" and abs(float(angle_diff_deg(est.heading_deg, prior_deg))) > self.max_deg:
            return HeadingEstimate(float(wrap_deg(prior_deg)), "prior")
        return est
