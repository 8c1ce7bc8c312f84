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

# Single frames: the peak covariance's scale κ, so that the 1-σ ellipse of a confident
# answer holds the truth in 68 % of the ordinary frames, and the protection radius in σ of
# its larger axis, so that it holds in 99 % of them (`covariance_factor` and the 99th
# percentile of error / σ over the ordinary groups of `mapmatch bench --plugin soccer_field
# --integrity --frames 600`, seeds 0–3: the errors are heavy-tailed, a few confident answers
# lie 10–50 σ out). A global answer's held covariance is scaled by 0.546 + 1.365 per σ of the
# polish's camera correction, up to 1 σ (`held_scale`, `held_gain`, `held_cap_sigmas`): with κ
# alone the ellipse held 77–85 % of the integrity bench's ordinary frames (camera as told; the
# polish moves it a median 0.08 σ) and 55–61 % of the default bench's (a walking robot's
# jitter; 0.7–0.8 σ). A tracker fuses the curvature's (the factor divided out). Fitted by
# `mapmatch.bench.fit.fit_held_scale`, a grid over gain and cap (the scale pooling to 68 %), on the
# right confident answers of the ordinary groups of `single_rows(150, seed=S)`, S = 0–2, and of
# `bench_rows(500, seed=S)`, S = 1, 2: 66–70 % on each; held out, integrity seed 3 63 % and the
# default bench's seed 0 71 %; error / σ stays under 12 (`protection_k`) in 99.7–100 % of
# them. And the integrity model: ``found`` thresholds and the logistic of the evidence,
# fitted by `fit_integrity` (l2 1, every weight) on the single-frame groups of
# `mapmatch_soccer_field.bench.integrity.single_rows(150, seed=S)` for S = 0, 1 (ordinary frames,
# camera tilt and height off, the wrong field, something else, off the field) and the default
# bench's frames, `bench_rows(500, seed=S)` for S = 1, 2, at half weight (`ordinary_weight` 0.5:
# the jitter of a walking robot, whose polish moves the camera more). Out of sample at
# `confident_at` 0.8 — integrity seeds 2 and 3 (150 and 100 frames a group), the default bench's
# seed 0 — it flags 91.8 and 89.0 % of the right ordinary answers and 472 of the bench's 498 (the
# model of score, margin, shares, recall and attitude alone, fitted on the integrity groups
# before: 88.8 %, 83.5 %, 466), with as many confident and wrong answers in the failure groups
# (9 of 94 and 2 of 65; before 9 of 91, 2 of 63), none of them more than 1 m off. The √margin
# alone (no linear term) flagged a point or two more but let through answers 2.4 and 7.3 m off
# whose rival was 0.09–0.13 behind.
# A view whose paint spans under 1.5 m (a bottom camera's metre of carpet: 0.45–1.03 m on the
# nao-v6-bottom profile, against 2.06 m and more for every answer of the default camera) is
# never confident: 12 of its 17 confident answers in one match were wrong corners. One under 25 cm
# is not found (`found_extent_m`): of the 124 such answers of that profile's match (`--frames 1500
# --seed 0`, 1–20 points) 5 were right, and a tracked match took one of 3 points 1.6 m off.
# The covariance holds the camera at the polished attitude (``camera_sigma_scale`` 0): marginalising
# the attitude (scale 1) cut the single-frame error / σ at the 99th percentile from 8.3 to 5.1 (seed
# 0), but the tracked fixes' wider covariance let a rival place 4.5 m off take over one match's
# track (seed 13), so the tracker's fusion keeps the covariance it was fitted with. A tracked
# frame predicted without odometry (``unaided_alone`` in TRACKER) is confident only if its fix
# would be as a single frame's answer (the integrity model's verdict on its evidence, the rival
# unknown) and its covariance with the camera known to the polish's priors alone
# (``alone_camera_sigma_scale`` 1: the fit's own information on the tilt is not trusted, since a
# view of far lines pays a degree of tilt with a 0.2–0.4 m shift at a score 0.01 lower) puts it
# within 30 cm with 90 % chance; its confidence is at most the verdict times that chance. On the
# integrity bench's tracked matches without odometry (seeds 0, 3, 13, both speeds) that cut the
# confident and wrong frames from 21 of 910 to 3 of 391, and the right ones confident from
# 80–94 % to 25–68 %; with odometry unchanged (99.3, 96.0, 93.3 %). Such a frame's protection
# radius is at least 4 σ of that covariance (``unaided_protection_k`` in TRACKER): on seed 3 its
# confident frames erred up to 3.99 of those σ and 0.34–0.36 m past radii of 0.31–0.34 m; with it
# seed 3 holds 100 % (was 97.9 %), seeds 0 and 13 the same, the median radius 2–4 % wider.
# Tried and left: ``alone_camera_sigma_scale`` 0.67 (the bench's unannounced wobble, 1°) raised
# the right ones confident on seeds 0 and 13 (25 → 40 %, 53 → 64 %) with none wrong, but on seed
# 3 let 3 of 131 wrong through at 98.5 % protection (0.8: 3 of 113).
# A camera.json that states its σ (tilt_sigma_deg, roll_sigma_deg, height_sigma_m) is taken at
# its word: the covariance marginalises that uncertainty, and the confidence is multiplied by the
# chance that it puts the truth within the bench's 30 cm.
# An answer whose looks at other attitudes fit as well more than 1 m away is at most 0.5
# confident (a level camera's view that trades its tilt for its place).
# A confident answer whose held covariance would not keep it confident is polished again 30 cm
# either way along its longer axis; if a start stays there and fits as well (`within_held`), its
# confidence is multiplied by the covariance's chance for 30 cm: a touchline seen alone from a
# NAO head camera (nao-v6-top seed 2, frame 76) was confident 1.9 m along the line. The 25 right
# answers of the default bench (seed 0) whose 2 cm finite differences read σ ≈ 2 m pull both
# starts back and stay confident.
CALIBRATION = Calibration(
    kappa=0.46, held_scale=0.546, held_gain=1.365, held_cap_sigmas=1.0,
    protection_k=12.0, use_integrity=True, confident_at=0.8, min_view_extent_m=1.5, found_extent_m=0.25,
    confident_within_m=0.3, within_held=True, max_looks_spread_m=1.0, alone_camera_sigma_scale=1.0,
    confidence=ConfidenceModel(margin_mid=0.06, margin_gain=40.0, score_mid=0.45, score_gain=12.0),
    integrity=IntegrityModel(min_score=0.55, min_explained=0.65, min_recall=0.3, bias=-9.676, w_score=0.341,
                             w_margin=3.505, w_sqrt_margin=5.721, w_explained=0.389, w_tight=0.354, w_recall=3.804,
                             w_attitude=0.908, w_attitude_excess=0.499, w_unpolished=-0.224))

# The `paper` preset reproduces the paper, which answers every frame: its unpolished answers
# are not the ones the integrity model was fitted on, so they keep the confidence model.
PAPER_CALIBRATION = replace(CALIBRATION, use_integrity=False)

# Tracking (flat TrackerConfig names): a tracked frame reports the track's posterior
# covariance (the fix fused with the odometry's prediction: a view of one line leaves the
# position along it to odometry) times `covariance_scale_fused`, so that its 1-σ ellipse
# holds the truth in ≈ 68 % of tracked frames with odometry, and its protection radius is
# `protection_k` σ of the larger axis, so that it holds in ≥ 99 % (fitted on the tracked
# groups of `mapmatch bench --plugin soccer_field --integrity --frames 600`, seeds 0, 3 and
# 13: fused fixes of one view are correlated (the Kalman update weighs each at a third,
# `fix_noise_scale`), and the scale that holds 68 % varies 1.2–5.3
# between matches; the errors are heavy-tailed). A tracked answer is confident only where
# that covariance puts the truth within 30 cm with 90 % chance, and without odometry the
# track moves on at the velocity of its last confident fixes (constant velocity);
# and the motion limits of a humanoid's head camera: 1.5 m/s (walking, turning the head,
# being carried), 360°/s, 12.5 frames a second without timestamps (the paper's rate); a track
# that held (confident, or 5 tracked frames in a row) is held on odometry for up to 5 frames
# against unsure answers: on real NAO walks a cable on the carpet passes for a line
# (`mapmatch bench --plugin soccer_field --real ../shared/data/robocup_dnt2013`, triwalk), and so
# also against its own fix when that beat an unsure global search (`hold_unsure_search`: after the
# triwalk's turn the cable pulled the polish 0.5 m off, the global search agreed, unsure, and the
# fix took the track); a tracked fix more than 3 σ from its prediction is set aside
# (`innovation_sigmas`) and an unsure global answer farther than `jump_m` from an anchored track's
# prediction does not replace it (`unsure_predicts`), nor does the track's own lost fix that beat
# such a search (`unsure_fix_predicts`: triwalk seed 2's fix 0.74 m off, score 0.61, against the
# search's 0.58), for at most 3 frames counted with the held
# ones (`refuse_frames`: a kidnapped robot is searched afresh after 5 frames at most): triwalk
# seeds 0–4 86.3 → 94.2 %, the integrity bench's tracked groups no more confident and wrong
# (seed 3); but a far answer that the previous frame's agrees with (within 15 cm and 5°, that
# answer carried by the prediction's step) is taken at once (`confirm_far_m` 1 m: a kidnapped
# robot, where the walks' cable pulls answers 0.5–0.8 m off): `mapmatch bench --plugin
# soccer_field --track --frames 600 --seed 1` kidnap recovery 4 → 1 frames, 99.33 → 99.83 %
# tracked. The previous frame's search may have found nothing there (`confirm_rejected`: a
# robot kidnapped behind a goal line is first found where the view shows under 30 % of the
# map's lines in it): the default sequence's third kidnap 6 → 5 frames (`--imu 0.5`: 7 → 6). A track
# that rests on a global answer from a view spanning under 1.5 m is never flagged confident
# until a sure recheck agrees: a NAO bottom camera sees 0.2–1.25 m of carpet (views of
# 0.3–1.0 m), a head camera 2–6 m (`mapmatch bench --plugin soccer_field --track
# --camera-profile nao-v6-bottom --frames 600 --kidnaps 0`: no right single answer's view
# spans under 2 m on the default camera, none of the bottom camera's over 1.1 m).
# `full_look_below` (a tracked fix scoring under it polished again on the full-size look,
# levelled afresh) stays off: at 0.9 it cut the integrity bench's confident and wrong tracked
# frames from 35 to 18 of ~4 300 (seeds 0, 3, 13; the half-size look loses thin far lines, and a
# carried tilt a degree off makes a far view pay with a 25 cm shift), but on the real NAO
# triwalk the full look fits the cable on the carpet: 86.8 / 84.2 / 84.2 % tracked → 68.4 /
# 44.7 / 78.9 % (seeds 0–2), with 3 and 7 confident wrong frames.
# A lost anchored track's answer within 3 σ of its prediction is fused with it as a tracked
# fix, not a new start (`fuse_within_sigmas`, as the aerial tracker does; an answer the track
# refuses, unsure and farther than `jump_m`, is not fused however wide the prediction has
# grown): after the triwalk's corner, where odometry alone carried most of six frames, an
# unsure global answer 7° off restarted the track and the next three frames stayed 0.34–0.36 m
# off. Triwalk seeds 0–4 94.2 → 96.3 % tracked; the straightwalk's share, the default sequence
# bench's and the integrity bench's tracked groups (seeds 3, 2, 0; on 13 one of 75 fast frames
# without odometry less right) unchanged.
TRACKER: dict[str, Any] = {"covariance_scale_fused": 2.0, "covariance_scale_raw": 4.1, "protection_k": 16.0,
                           "fix_noise_scale": 3.0, "report_posterior": True, "constant_velocity": True,
                           "confident_within_m": 0.3, "max_speed_mps": 1.5, "max_turn_dps": 360.0, "frame_s": 0.08,
                           "hold_confident_frames": 5, "sure_extent_m": 1.5, "innovation_sigmas": 3.0,
                           "unsure_predicts": True, "refuse_frames": 3, "hold_unsure_search": True,
                           "unsure_fix_predicts": True, "confirm_far_m": 1.0, "confirm_rejected": True, "unaided_alone": True,
                           "unaided_protection_k": 4.0, "fuse_within_sigmas": 3.0}
