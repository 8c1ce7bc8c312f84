"""The ``mapmatch`` command line."""

from .main import build_parser, main, parse_key_values

__all__ = ["build_parser", "main", "parse_key_values"]
