"""Every tuned constant of the aerial plugin, with what it was fitted on.

Change a number here, rerun the bench command next to it, and record the result in
``docs/benchmarks.md``.
"""

from __future__ import annotations

from typing import Any

from mapmatch.uncertainty import Calibration, ConfidenceModel

__all__ = ["CALIBRATION", "TRACKER", "TERRAIN_RESEARCH", "CAMERA_PRIOR", "POLISH", "CANDIDATES"]

# Confidence: right answers on NAIP cross-epoch views lead their coarse rival by 10–35 % of
# their score (`mapmatch bench --plugin aerial --map ../shared/data/naip/*.tif --frames 30`);
# κ = 3.8 makes the 1-σ ellipse of confident right answers hold 68 % of the views one year
# from the map (69 % of 68 answers of `mapmatch bench --plugin aerial --integrity --frames
# 40`, seeds 0 and 1, where κ = 25, the soccer bench's first value, held 98 %; 55–89 % per
# seed), and 5 σ of its larger axis holds every right answer one and seven years from the
# map (the 99th percentile is 4.4 σ). Confident from 0.9: on the same 560 integrity views
# the failure groups' confident answers drop from 7 wrong of 58 at 0.8 to 4 of 53, and no
# right answer one or seven years from the map lies between 0.8 and 0.9 (from 0.97 the
# wrong ones go but so do half the right ones seven years apart).
# A camera that states its σ: the answer's covariance marginalises the camera, and the
# confidence is multiplied by the chance that covariance gives for the bench's 25 m (the
# soccer plugin's rule). Cross-epoch bench, 2016 map, 40 views each of 2015 and 2009, seed 0,
# the true camera told with the typical σ (`--camera-error 0 0 0`) and the camera off
# (`--camera-error 0.15 3 3`): confident and wrong 8 of 74 and 5 of 64 without it (the polish
# traded a tilt for a shift of 27-75 m on views seven years from the map), 1 of 56 and 0 of 42
# with it (and POLISH's prior_gain 10).
CALIBRATION = Calibration(kappa=3.8, protection_k=5.0, confident_at=0.9, confident_within_m=25.0,
                          confidence=ConfidenceModel(margin_mid=0.05, margin_gain=60.0, score_mid=0.15,
                                                     score_gain=20.0, relative=True))

# Tracking: the soccer bench's covariance scales of tracked fixes (0.57 fused, 0.75 raw,
# for κ = 25: 3.76 and 4.95 of today's κ, which the Kalman update weighs as before,
# `fix_noise_scale` 6.6); on flights, refitted below.
# The motion limits of an aircraft: 100 m/s, 90°/s, a frame every 0.5 s without timestamps
# (a survey camera's interval), not yet fitted on flights.
# A flight's scale, chosen on the flight bench (`mapmatch bench --plugin aerial --track`,
# NAIP 2015/2009 views tracked on the 2016 map): cross-epoch scores of right answers run
# 0.2–0.5 (soccer's lost_score 0.45 lost every frame), so a track is lost below 0.08 (0.12
# while a guess) or below 25 % of its recent mean; the box around the odometry's prediction
# is ± 50 m (a few coarse cells) and a fix 80 m from it is a jump; a survey camera's 1–3 s
# between frames is no gap (10 s is); odometry (VIO or autopilot velocity × dt) errs by
# 0.5 m + 3 % of the distance and 0.5°; a global recheck every 10 frames.
# Re-acquisition: an aircraft with odometry is not kidnapped, so once a confident tracked frame
# has anchored the track, a lost track's global answer does not replace the prediction when it
# is unsure and farther than jump_m from it, or farther than 250 m (the box plus its largest
# growth: what the box search can still reach) at all; the prediction then stands, the box
# grows and rechecks run every frame. On the flight bench's 2009 views (seed 0) this removed
# every answer kilometres off (3 of 110 survey frames, 4 of 50 transect frames; largest error
# 2.3 km → 76 m); seeds 1 and 2: 73.0 → 79.3 % and 75.2 % (unchanged) of the survey.
# The fix noise: with the covariance of a tracked fix marginalising the camera (posecov.py; the
# median σ of its larger axis 12-13 m on 2015 views, 16-19 m on 2009 views; ~3 m with the camera
# held at its polished values), the Kalman
# update takes 3 times it (the consecutive fixes share the same map edges): the mean share within
# 25 m of the flight bench's 8 flights of seeds 0 and 1 (both epochs, both flights) is 83.8 % at
# 3.0, 82.5 % at 6.6 (the soccer value), 80.8 % at 1.5 (82.4 % with the camera held); on the 2009
# flights alone 4.0 and 12 gave 68.5 % and 70.1 % against 6.6's 70.6 % (3.0: 71.2 %).
# A global search's answer starts the track with the same scaled noise (start_noise_scaled): a
# start 30-40 m off was otherwise held by its own covariance against the next fixes for ~10
# frames; the 12 flights of seeds 0-2 (both epochs, both flights) within 25 m 82.4 → 84.6 % on
# average (2015 transects of seeds 1 and 2: 86.5 → 97.3 %, 88.6 → 97.7 %; the camera held and
# 6.6: 83.5 %). A tracked fix's reported covariance is its own (covariance_scale_fused 1.0, it
# only reports): on those flights the 1-σ ellipse holds 89-100 % of the tracked 2015 frames and
# 45-76 % of the 2009 ones (3.76 held 98-100 % and 54-100 %), and every confident tracked frame
# lies within its protection radius (615 of 615).
# A confident track lost to an unsure answer holds its prediction for up to 3 frames
# (hold_confident_frames; soccer 5): an unsure global answer 40-60 m off no longer replaces a
# better prediction; the 12 flights 84.6 → 84.9 % on average (2009 views: seed 0 survey 79.1 →
# 73.6 %, transect 88.0 → 94.0 %, seed 2 survey 79.0 → 82.9 %, the rest unchanged; the seed-0
# 2009 flights' largest errors 115 and 69 m → 44 and 27 m). 6 frames: the seed-0 2009 transect
# 78.0 %.
# The innovation gate (innovation_sigmas) is left off: at 2.5-3 σ of this noise it set aside
# no fix of those flights (nor, at 3 σ, with the options below).
# Flights against a map seven years older (the 2009 views): stretches of 5-15 frames fit at
# scores 0.08-0.2 with fixes 20-60 m off on one side, and the odometry's ±2 % scale bias moves
# the prediction 1-2 m a frame; the track followed both 25-45 m off. Four options: the filter
# estimates the odometry's scale with the pose (odometry_scale_sigma 0.02: a VIO's or an
# autopilot's velocity is good to a few per cent), a fix scoring below 0.3 (where the 2009
# views' right fixes begin) weighs (0.3 / score)² times less (fix_noise_score), each frame's
# compass (σ 5°, an AHRS heading) is fused into the heading (fuse_compass: a predicted stretch
# follows the compass, not a poor fix's heading), and a fix that jumps out of an anchored
# track's box and that the global search does not beat is fused, not restarted from
# (jump_fuses: fix noise of σ ~30 m makes a 50 m jump a 2-σ fix). Fitted on seed 0's 2009
# flights, within 25 m (survey / transect): before 73.6 / 94.0 % (blind); the scale state alone
# 80.0 / 82.0 %, the score weighting alone 80.0 / 88.0 %, both 98.2 / 100 % (blind); all four
# 90.0 / 100 % blind, 99.1 / 100 % from a told start (`--start-sigma-m 10`). Checked on seeds 1
# and 2, 2009: told 83.8 / 69.6 % and 98.1 / 82.9 %, blind 81.1 / 43.5 % and 100 / 62.9 %
# (before, blind: 77.5 / 37.0 % and 82.9 / 60.0 %); the 2015 flights 97.3-100 % either way, as
# before (docs/benchmarks.md). Without the compass (the other three): told, seeds 0-2 the same
# in sum (survey 90.0, 88.3, 100 %; transect 100, 69.6, 85.7 %), blind 6 points less (seed 1
# 70.3 / 39.1 %). Tried and left: fix_noise_scale 6 with these (seeds 1-2 no better), the
# odometry's random part at 2 % (mixed), a re-acquisition gated at 3 σ of the prediction's
# covariance (blind: no change; told: +4.5 points on one flight, −1 on another).
# Three more (issue 26), on the 24 flights of seeds 0-2 (both epochs, both flights, blind and
# told; frames within 25 m, of 888 each way): the prediction's covariance is the extended Kalman
# filter's (heading_jacobian: a degree of heading is 1.6 m across a 90 m step, and a fix that
# moves the track across the motion corrects the heading), told 845 → 848, blind unchanged; a
# lost anchored track's answer within 3 σ of the prediction (its covariance plus the answer's
# noise) is fused, not restarted from (fuse_within_sigmas: confident global answers 40 m off
# replaced a track 5 m off), blind 812 → 820, told the same; a blind start's sure answer anchors
# the track (global_anchors: an unsure answer 1.8 km off replaced a start 30 m off twelve frames
# later), blind 820 → 830. Tried and left (told, the six 2009 flights and the seed-1 2015
# transect): 10 m added in quadrature to each fix's noise (−4 frames), with heading_jacobian
# the fix noise 10 times its covariance (−12), each fix's weak axis weighed 4 times less (−18),
# the odometry's turn at 0.3° + 2 % (−6), the innovation gate at 3 σ (no change), a lost track
# searching only 3 σ of its prediction instead of the map (−4 of 888; blind −1); blind,
# anchoring after 3 tracked frames in a row (a far look-alike anchored: −14 of 888).
TRACKER: dict[str, Any] = {"covariance_scale_fused": 1.0, "covariance_scale_raw": 4.95, "fix_noise_scale": 3.0,
                           "start_noise_scaled": True, "hold_confident_frames": 3,
                           "odometry_scale_sigma": 0.02, "fix_noise_score": 0.3, "fuse_compass": True,
                           "compass_sigma_deg": 5.0, "jump_fuses": True, "heading_jacobian": True,
                           "fuse_within_sigmas": 3.0, "global_anchors": True,
                           "max_speed_mps": 100.0,
                           "max_turn_dps": 90.0, "frame_s": 0.5, "gap_s": 10.0, "box_m": 50.0, "jump_m": 80.0,
                           "max_miss_growth_m": 200.0, "lost_score": 0.08, "doubtful_lost_score": 0.12,
                           "score_drop": 0.25, "recheck_every": 10, "unsure_predicts": True, "reacquire_m": 250.0,
                           "odometry_sigma": (0.5, 0.03, 0.5, 0.05),
                           "predict_sigma": (2.0, 2.0, 1.0)}

# Terrain (a DEM): search again near the answer when the footprint's ground elevation there
# changes the height above ground by more than this fraction of it. A choice, not fitted:
# 2 % of the height is 2 % of the footprint's scale, about one fine cell across a 45-cell view.
TERRAIN_RESEARCH = 0.02

# The 1-σ of a camera as an aircraft typically knows it: a barometer's height above uneven
# ground (±15 % is two of these), a gimbal's tilt and roll (±3°). A choice, not fitted; the
# benches' told cameras state it (`--camera-error`, `--track`), and so may a user
# (camera.json or -O: camerafit.typical_sigmas). A camera that states no σ is exact.
CAMERA_PRIOR: dict[str, float] = {"height": 0.075, "tilt_deg": 1.5, "roll_deg": 1.5}

# The camera polish (camerafit.CameraPolish), fitted on NAIP cross-epoch views with a camera
# off by up to ±15 % / ±3° (`mapmatch bench --plugin aerial ... --camera-error 0.15 3 3`):
# first every point under wide Cauchy losses (``wide_cells``, fine cells: a start a coarse
# cell off reaches the basin), then ``rounds`` rounds of the points that lie near a map edge
# of their own direction (within ``agree_deg``) under ``loss_cells``; Levenberg–Marquardt
# steps per loss; the priors weigh ``prior_gain`` times their σ's worth (the points' errors
# are correlated); the box (σ of each attitude axis, heading degrees, extra cells of
# position); the view points it takes; the distance field's padding (cells). A tracked
# frame (the odometry's prediction a few cells off) takes 800 points, one round and one
# wide loss of 4 cells: on the flight bench (`mapmatch bench --plugin aerial --track`) as
# many frames within 25 m as the global search's stages (98 % of the 2015 survey, 80 % of
# the 2009 transect) at ~25 ms of CPU a step instead of ~31.
# prior_gain 10 (was 3): on views seven years from the map the polish traded a tilt for a shift
# of 27-66 m at the same score, even from the truth. Cross-epoch bench, 40 views each of 2015
# and 2009, seeds 0-2, `--camera-error 0 0 0` and `0.15 3 3`: 2009 within 25 m 72.2 % (3),
# 80.8 % (10), 79.8 % (20) on the mean of the six runs; 2015 96.0, 97.0, 95.3 %. The 36 flights
# (`--track`, seeds 0-2): frames within 25 m blind 829 -> 846, told 844 -> 844, with the gimbal
# read 852 -> 853 of 888 each. The camera check of a camera told exact keeps 3
# (check_prior_gain): at 10 it let an altitude 15-30 % off through, confident (integrity bench,
# seed 2).
POLISH: dict[str, Any] = {"wide_cells": (8.0, 4.0), "loss_cells": (3.0, 1.2), "rounds": 2, "agree_deg": 30.0,
                          "iterations": 10, "prior_gain": 10.0, "check_prior_gain": 3.0, "box_sigmas": 4.0,
                          "box_heading_deg": 5.0,
                          "box_cells": 6.0, "points": 2500, "pad_cells": 16, "tracking_points": 800,
                          "tracking_rounds": 1, "tracking_wide_cells": (4.0,)}

# Coarse peaks refined at the fine level (the `candidates` option's default): 2 with the altitude
# trusted, 6 when it is searched (a camera that states its σ), where peaks of several scales
# compete and the truth's may rank below two others. Nadir cameras, camera off (`mapmatch bench
# --plugin aerial --map …20160816.tif --views-from …20150926.tif …20090818.tif --frames 40
# --camera-error 0.15 3 3 --tilt-deg 90 90`), seeds 0-2, within 25 m: 2015 views 111 -> 115,
# 2009 views 82 -> 85 of 120; in the failures the truth, searched in a box around it, scored
# 0.28-0.50 against the global answer's 0.21-0.26. With the altitude trusted 8 peaks lost a
# 2009 view (88 -> 85 %), so it keeps 2.
CANDIDATES: dict[str, int] = {"trusted": 2, "searched": 6}
