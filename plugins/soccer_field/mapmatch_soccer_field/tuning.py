"""Every calibrated constant of the soccer plugin, with what it was fitted on.

The search's own settings are the presets (:data:`~mapmatch_soccer_field.plugin.PRESETS`);
these are the numbers fitted on the bench afterwards. Change one, rerun the command next
to it, and record the result in ``docs/benchmarks.md``.
"""

from __future__ import annotations

from typing import Any

from mapmatch.uncertainty import Calibration, ConfidenceModel

__all__ = ["CALIBRATION", "TRACKER"]

# Single frames: the peak covariance's scale κ (1-σ ellipse holds the truth in ≈ 68 % of
# frames) and the confidence logistic, fitted on `mapmatch bench --plugin soccer_field
# --frames 2000` (the default preset).
CALIBRATION = Calibration(kappa=1.4, confidence=ConfidenceModel(margin_mid=0.06, margin_gain=40.0, score_mid=0.45,
                                                                score_gain=12.0))

# Tracking (flat TrackerConfig names): a tracked fix's covariance is the lone frame's peak
# covariance times these, so that the 1-σ ellipse holds the truth in 68 % of tracked frames
# (`mapmatch bench --plugin soccer_field --track --frames 2000 --seed 0`: 0.57 with fuse,
# 0.75 without).
# and the motion limits of a humanoid's head camera: 1.5 m/s (walking, turning the head,
# being carried), 360°/s, 12.5 frames a second without timestamps (the paper's rate).
TRACKER: dict[str, Any] = {"covariance_scale_fused": 0.57, "covariance_scale_raw": 0.75, "max_speed_mps": 1.5,
                           "max_turn_dps": 360.0, "frame_s": 0.08}
