"""The soccer plugin's simulator: frames of a field camera, and a simulated match.

* :mod:`.scene` — :class:`Scene` (a frame's difficulty), :func:`render_frame` and the
  ground truth :func:`visible_line_points`; the renderer's parts are :mod:`.rays` (the
  per-camera ray grid), :mod:`.texture` (carpet and paint), :mod:`.room` (walls),
  :mod:`.shapes` (goals, robots, ball), :mod:`.caster` (drawing them) and
  :mod:`.photometric` (lighting and noise);
* :mod:`.jittered_camera` — :class:`JitteredCamera`: a per-frame tilt, roll and height the
  locator is not told, by warping one render;
* :mod:`.match` — :func:`simulate_match`: the robot's walk and each frame's trouble;
* :mod:`.plain` — :func:`plain_frame`: a deliberately independent, plain renderer for
  cross-checks.

The runtime plugin imports none of this until a frame is rendered.
"""

from .jittered_camera import JitteredCamera
from .match import MatchFrame, MatchScenario, simulate_match
from .plain import plain_frame
from .scene import Scene, render_frame, visible_line_points

__all__ = ["Scene", "render_frame", "visible_line_points", "MatchScenario", "MatchFrame", "simulate_match",
           "JitteredCamera", "plain_frame"]
