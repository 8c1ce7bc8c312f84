"""The matcher: one camera, one map, the pipeline of §3 run on an image."""

from .matcher import Matcher, MatchSettings, Observation, Trace, separated_peaks

__all__ = ["Matcher", "MatchSettings", "Observation", "Trace", "separated_peaks"]
