"""The aerial plugin's numeric options, each declared with its type, unit, range and meaning.

:func:`~mapmatch_aerial.plugin.build_matcher` checks what a user passes (``-O KEY=VALUE``)
against these declarations before any map is read: a value outside its meaning (a miss
weight of 5, a heading step of a millionth of a degree that would take hours, a count that
is not a whole number) is refused with a message naming the option and its range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mapmatch.errors import PluginError
from mapmatch.params import describe, fields_of, param

__all__ = ["AerialOptions", "check_options"]


@dataclass(frozen=True)
class AerialOptions:
    """The numeric options of ``mapmatch locate --plugin aerial`` (see :data:`~mapmatch_aerial.plugin.OPTIONS`)."""

    cell_m: float | None = param(None, float, "m", low=0.01, high=1000.0, nullable=True,
                                 doc="fine working cell (None: the map's pixel or the camera's ground sampling)")
    coarse_factor: int | None = param(None, int, low=1, high=64, nullable=True,
                                      doc="coarse search cell in fine cells (None: from the camera footprint)")
    heading_range_deg: float = param(15.0, float, "deg", low=0.0, high=180.0,
                                     doc="headings within ± this of the prior are searched (180: all)")
    heading_step_deg: float = param(3.0, float, "deg", low=0.1, high=90.0, doc="coarse heading lattice")
    scale_range: float | None = param(None, float, low=0.0, high=0.9, high_open=True, nullable=True,
                                      doc="relative altitude error searched (0.2: ±20 %; 0: altitude trusted; "
                                          "None: 2.5 σ of the height)")
    height_sigma_m: float | None = param(None, float, "m", low=0.0, high=1e5, nullable=True,
                                         doc="1-σ of the told height (None: camera.json's, else 0: exact)")
    tilt_sigma_deg: float | None = param(None, float, "deg", low=0.0, high=30.0, nullable=True,
                                         doc="1-σ of the told tilt (None: camera.json's, else 0: exact)")
    roll_sigma_deg: float | None = param(None, float, "deg", low=0.0, high=30.0, nullable=True,
                                         doc="1-σ of the told roll (None: camera.json's, else 0: exact)")
    candidates: int | None = param(None, int, low=1, high=50, nullable=True,
                                   doc="coarse peaks refined at the fine level (None: 2, or 6 when the altitude "
                                       "is searched)")
    max_d: float = param(6.0, float, "cells", low=0.5, high=200.0, doc="eq. 8's largest tolerated distance")
    power: float = param(2.0, float, low=0.1, high=10.0, doc="eq. 8's exponent")
    beta: float = param(1.0, float, low=0.0, high=1.0, doc="edge-direction weight (0: plain eq. 8)")
    miss: float = param(-0.25, float, low=-1.0, high=0.0, doc="weight far from map edges (the paper: -1)")
    unknown: float = param(0.0, float, low=-1.0, high=0.0,
                           doc="weight where the map has no data and outside it (0: neither for nor against)")
    edge_keep: float = param(0.14, float, low=0.0, high=1.0, low_open=True, high_open=True,
                             doc="fraction of cells seeding edges")
    max_points: int = param(1000, int, low=16, high=100_000, doc="fine edge points used")
    straight: float = param(2.0, float, low=0.0, high=10.0, doc="camera edges weighted by 0.2 + straightness**this")
    map_straight: float = param(1.0, float, low=0.0, high=10.0, doc="map edges weighted by 0.2 + straightness**this")
    prior_radius_m: float | None = param(None, float, "m", low=1.0, high=1e6, nullable=True,
                                         doc="prior window half-size")
    altitude_m: float | None = param(None, float, "m", low=-1000.0, high=1e5, nullable=True,
                                     doc="with a DEM: the camera's altitude above the DEM's datum")


def check_options(**values: Any) -> None:
    """Refuse any value outside its declaration in :class:`AerialOptions`.

    Raises
    ------
    PluginError
        Naming the option, what it must be and what was given.
    """
    spec = fields_of(AerialOptions)
    for name, value in values.items():
        p = spec[name]
        if not p.accepts(value):
            raise PluginError(f"aerial option {name} must be {p.expected()}, got {value!r}")


def option_table() -> list[dict[str, Any]]:
    """Every declared option as ``{name, default, type, unit, range, doc}`` (docs, ``--help``)."""
    return describe(AerialOptions)
