"""The camera's unannounced tilt and roll from the view's lines (``LineLevelling``)."""

from .lines import LineLevelling

__all__ = ["LineLevelling"]
