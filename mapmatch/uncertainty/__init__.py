"""How sure a located pose is: a covariance from the fitness peak and a calibrated confidence."""

from .confidence import Calibration, ConfidenceModel, Uncertainty, confidence_of, protection_radius, within_probability
from .covariance import marginal_covariance, peak_covariance
from .integrity import Evidence, IntegrityModel

__all__ = ["Evidence", "IntegrityModel", "Calibration", "ConfidenceModel", "Uncertainty", "confidence_of", "marginal_covariance", "peak_covariance", "protection_radius",
           "within_probability"]
