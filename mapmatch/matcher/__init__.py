"""The matcher: one camera, one map, the pipeline of §3 run on an image.

* :class:`Matcher` composes the stages (``mapmatch.contracts``) and searches;
* :class:`MatchSettings` declares how it searches;
* :class:`Observation` is what one frame shows before any search, :class:`Trace` what a
  search saw and did;
* :func:`assemble_result` turns any matcher's best hypothesis into a ``LocateResult``.
"""

from .assemble import assemble_result, confidence_of_hypotheses, second_of
from .matcher import Matcher
from .observation import Observation, Trace
from .settings import MatchSettings

__all__ = ["Matcher", "MatchSettings", "Observation", "Trace", "assemble_result", "confidence_of_hypotheses",
           "second_of"]
