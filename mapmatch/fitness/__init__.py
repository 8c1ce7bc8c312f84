"""The fitness of a placement: equations (9)–(11) on the map's ``w`` (``Fitness``), the
negative evidence of expected but unseen map features (``Coverage``) and soft priors on
position and attitude (``PositionPrior``, ``AttitudePrior``)."""

from .cells import Fitness, SearchMatrix, bilinear, search_matrix
from .coverage import Coverage, Footprint, Penalised
from .objective import PenalisedObjective
from .priors import AttitudePrior, PositionPrior

__all__ = ["AttitudePrior", "Coverage", "Fitness", "Footprint", "Penalised", "PenalisedObjective", "PositionPrior",
           "SearchMatrix", "bilinear", "search_matrix"]
