"""The soccer plugin's simulator: frames of a field camera, and a simulated match.

* :mod:`.scene` — :class:`Scene` (a frame's difficulty), :func:`render_frame` and the
  ground truth :func:`visible_line_points`; the renderer's parts are :mod:`.rays` (the
  per-camera ray grid), :mod:`.texture` (carpet and paint), :mod:`.room` (walls),
  :mod:`.shapes` (goals, robots, balls), :mod:`.caster` (drawing them), :mod:`.light`
  (sunlight patches and hard shadows on the carpet) and :mod:`.photometric` (lighting and
  noise);
* :mod:`.jittered_camera` — :class:`JitteredCamera`: a per-frame tilt, roll and height the
  locator is not told, by warping one render (through a lens map for a distorted camera);
* :mod:`.profiles` — the bench's camera profiles (the default, a NAO v6's two cameras, a
  KidSize wide-angle lens);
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
