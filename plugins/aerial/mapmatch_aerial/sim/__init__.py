"""The aerial simulator: views of an orthophoto (``render_view``), poses that see it
(``sample_pose``), and a procedural demo map of several seasons (``demo_map``)."""

from .procedural import demo_map, demo_options
from .render import render_view, sample_pose

__all__ = ["demo_map", "demo_options", "render_view", "sample_pose"]
