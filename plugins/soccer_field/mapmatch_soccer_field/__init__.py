"""mapmatch plugin: locate a robot on a RoboCup soccer field from its camera image."""

from .field import FIELDS, FieldModel, field_model
from .mapsource import FieldMap

__all__ = ["FIELDS", "FieldModel", "field_model", "FieldMap"]
