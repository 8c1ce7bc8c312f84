"""Every calibrated constant of the soccer plugin, with what it was fitted on.

The search's own settings are the presets (:data:`~mapmatch_soccer_field.plugin.PRESETS`);
these are the numbers fitted on the bench afterwards. Change one, rerun the command next
to it, and record the result in ``docs/benchmarks.md``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from mapmatch.uncertainty import Calibration, ConfidenceModel, IntegrityModel

__all__ = ["CALIBRATION", "PAPER_CALIBRATION", "TRACKER"]

# Single frames: the peak covariance's scale κ (fitted on `mapmatch bench --plugin
# soccer_field --frames 2000`), and the integrity model: ``found`` thresholds and the logistic of the evidence,
# fitted by `fit_integrity` on the single-frame groups of `mapmatch bench --plugin
# soccer_field --integrity` (150 frames per group, seeds 0 and 1: ordinary frames, camera
# tilt and height off, the wrong field, something else, off the field). Out of sample
# (judged on seed 3) answers of confidence 0.6–1 are right as often as it says or more.
CALIBRATION = Calibration(
    kappa=1.4, use_integrity=True, confident_at=0.8,
    confidence=ConfidenceModel(margin_mid=0.06, margin_gain=40.0, score_mid=0.45, score_gain=12.0),
    integrity=IntegrityModel(min_score=0.55, min_explained=0.65, min_recall=0.3, bias=-10.42, w_score=0.554,
                             w_margin=12.07, w_explained=0.297, w_tight=0.406, w_recall=4.37, w_attitude=1.53))

# The `paper` preset reproduces the paper, which answers every frame: its unpolished answers
# are not the ones the integrity model was fitted on, so they keep the confidence model.
PAPER_CALIBRATION = replace(CALIBRATION, use_integrity=False)

# Tracking (flat TrackerConfig names): a tracked fix's reported covariance is the lone
# frame's peak covariance times these, so that its 1-σ ellipse holds the truth in ≈ 68 % of
# tracked frames, and its protection radius is `protection_k` σ of the larger axis, so that
# it holds in ≥ 99 % (fitted with `covariance_factor` on the tracked groups of `mapmatch
# bench --plugin soccer_field --integrity --frames 600 --seed 2`: the errors of tracked
# frames are heavy-tailed, a few lag behind a turn by several σ);
# and the motion limits of a humanoid's head camera: 1.5 m/s (walking, turning the head,
# being carried), 360°/s, 12.5 frames a second without timestamps (the paper's rate); a track
# that held (confident, or 5 tracked frames in a row) is held on odometry for up to 5 frames
# against unsure answers: on real NAO walks a cable on the carpet passes for a line
# (`mapmatch bench --plugin soccer_field --real ../shared/data/robocup_dnt2013`, triwalk).
TRACKER: dict[str, Any] = {"covariance_scale_fused": 3.1, "covariance_scale_raw": 4.1, "protection_k": 8.0,
                           "max_speed_mps": 1.5, "max_turn_dps": 360.0, "frame_s": 0.08,
                           "hold_confident_frames": 5}
