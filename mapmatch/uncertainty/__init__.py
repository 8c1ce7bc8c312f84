"""How sure a located pose is: a covariance from the fitness peak and a calibrated confidence."""

from .confidence import Calibration, ConfidenceModel, Uncertainty, confidence_of
from .covariance import peak_covariance

__all__ = ["Calibration", "ConfidenceModel", "Uncertainty", "confidence_of", "peak_covariance"]
