"""Camera calibration from images at known poses: the fit of the map's lines as the locator
sees them, or of clicked landmarks (``mapmatch calibrate``)."""

from .fit import PARAMETERS, CalibrationResult, CalibrationSettings, calibrate, calibrate_camera
from .views import CalibrationView, Landmark, head_angles, matched_landmarks, read_landmarks, read_views

__all__ = ["calibrate", "calibrate_camera", "CalibrationSettings", "CalibrationResult", "CalibrationView", "Landmark",
           "PARAMETERS", "read_views", "read_landmarks", "matched_landmarks", "head_angles"]
