"""The polish: full poses ``(x, y, heading, Δtilt, Δroll, height scale)`` scored on the
re-projected pixels (``AttitudeFitness``) and pulled in by least squares
(``refine_least_squares``)."""

from .attitude import AttitudeFitness, camera_rays, padding_cells, tilt_sensitivity_m_per_deg
from .least_squares import refine_least_squares

__all__ = ["AttitudeFitness", "camera_rays", "padding_cells", "refine_least_squares", "tilt_sensitivity_m_per_deg"]
