"""The answer of one tracking step."""

from __future__ import annotations

from dataclasses import dataclass

from ..result import Hypothesis, LocateResult

__all__ = ["TrackResult"]


@dataclass(frozen=True)
class TrackResult(LocateResult):
    """A :class:`~mapmatch.result.LocateResult` of one tracking step, plus the tracker's view.

    Attributes
    ----------
    mode : {"track", "global", "predict"}
        ``"track"``: found in the small box around the prediction; ``"global"``: the
        locator's full search ran (start, lost track, kidnap, a recheck that replaced an
        unsure track); ``"predict"``: the frame showed no feature (the stands, the sky), so
        the pose is the odometry's prediction (``score`` NaN, not ``confident``).
    reason : str
        Why the global search ran (``"start"``, ``"score"``, ``"jump"``, ``"heading"``,
        ``"compass"``, ``"no-box-search"``, ``"recheck"``) or the pose was predicted
        (``"no-features"``; ``"not-found"``: the view matched the map nowhere; ``"unsure"``: a
        lost track's global answer was a guess far from the prediction, ``unsure_predicts``;
        ``"innovation"``: the tracked fix lay too many σ from the prediction,
        ``innovation_sigmas``), empty when tracking.
    hypotheses : tuple of Hypothesis
        Every hypothesis still alive after this step, the reported one first (e.g. the
        field's 180° twin while neither compass nor view has told them apart).
    predicted : Hypothesis or None
        The odometry prediction of the best hypothesis before the search (with its score of
        the previous frame) when tracking; None after a global search.
    timestamp : float or None
        The frame's timestamp as given, seconds.
    frame : int
        Index of the step, from 0.
    odometry_rejected : bool
        The step's odometry moved farther than the camera can (``max_speed_mps``,
        ``odometry_gate``): it was left out and the frame predicted without it.
    """

    mode: str = "global"
    reason: str = ""
    hypotheses: tuple[Hypothesis, ...] = ()
    predicted: Hypothesis | None = None
    timestamp: float | None = None
    frame: int = 0
    odometry_rejected: bool = False
