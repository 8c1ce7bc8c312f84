"""Every tuned constant of the aerial plugin, with what it was fitted on.

Change a number here, rerun the bench command next to it, and record the result in
``docs/benchmarks.md``.
"""

from __future__ import annotations

from typing import Any

from mapmatch.uncertainty import Calibration, ConfidenceModel

__all__ = ["CALIBRATION", "TRACKER", "TERRAIN_RESEARCH"]

# Confidence: right answers on NAIP cross-epoch views lead their coarse rival by 10–35 % of
# their score (`mapmatch bench --plugin aerial --map ../shared/data/naip/*.tif --frames 30`);
# κ = 25 is the covariance scale first fitted on the soccer bench, not yet refitted on
# aerial views. Confident from 0.8: on the integrity groups (`mapmatch bench --plugin aerial
# --integrity --frames 12`, seeds 0 and 1) views of other places, prior windows that miss
# and images of something else reach 0.77 at most, right answers one and seven years apart
# 0.89–1.0 (one of 48 at 0.6).
CALIBRATION = Calibration(kappa=25.0, confident_at=0.8,
                          confidence=ConfidenceModel(margin_mid=0.05, margin_gain=60.0, score_mid=0.15,
                                                     score_gain=20.0, relative=True))

# Tracking: the soccer bench's covariance scales of tracked fixes (0.57 fused, 0.75 raw),
# not yet refitted on flights.
# The motion limits of an aircraft: 100 m/s, 90°/s, a frame every 0.5 s without timestamps
# (a survey camera's interval), not yet fitted on flights.
TRACKER: dict[str, Any] = {"covariance_scale_fused": 0.57, "covariance_scale_raw": 0.75, "max_speed_mps": 100.0,
                           "max_turn_dps": 90.0, "frame_s": 0.5}

# Terrain (a DEM): search again near the answer when the footprint's ground elevation there
# changes the height above ground by more than this fraction of it. A choice, not fitted:
# 2 % of the height is 2 % of the footprint's scale, about one fine cell across a 45-cell view.
TERRAIN_RESEARCH = 0.02
