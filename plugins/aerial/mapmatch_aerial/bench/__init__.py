"""``mapmatch bench --plugin aerial``: cross-epoch success, errors, speed and scaling."""

from .crossepoch import locate_frames, main, make_frames, mosaic, run_pair, run_scaling, summarise

__all__ = ["locate_frames", "main", "make_frames", "mosaic", "run_pair", "run_scaling", "summarise"]
