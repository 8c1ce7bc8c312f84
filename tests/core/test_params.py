"""Declared parameters: one validator, one message format, for every settings dataclass."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.errors import MapmatchError
from mapmatch.matcher import MatchSettings
from mapmatch.params import Param, describe
from mapmatch.tracking import TrackerConfig
from mapmatch.uncertainty import Calibration, ConfidenceModel


@pytest.mark.parametrize("spec, good, bad", [
    (Param(float, low=0, low_open=True), [1e-9, 3, 2.5, np.float32(1.0)], [0, -1, math.nan, math.inf, "1", True, None]),
    (Param(int, low=1, high=5), [1, 5, np.int64(3), 2.0], [0, 6, 2.5, True, None, "3"]),
    (Param(float, low=0, finite=False), [0.0, math.inf], [math.nan, -1.0]),
    (Param(bool), [True, False], [1, 0, None, "yes"]),
    (Param(str, choices=("a", "b")), ["a", "b"], ["c", 1, None]),
    (Param(tuple, length=2, item=int, low=1), [(1, 2), [3, 4]], [(1,), (1, 2, 3), (1.5, 2), (0, 1), "ab", 5]),
    (Param(tuple, low=0, low_open=True), [(0.1,), (0.2, 0.1)], [(), (0.0,), (-1.0, 2.0)]),
    (Param(float, nullable=True), [None, 1.0], [math.nan]),
])
def test_a_declaration_accepts_what_it_says_and_nothing_else(spec, good, bad):
    assert all(spec.accepts(v) for v in good)
    assert not any(spec.accepts(v) for v in bad)


def test_messages_name_the_field_and_the_valid_values():
    with pytest.raises(MapmatchError, match=r"^MatchSettings\.radius_m must be a number of m > 0, got -1$"):
        MatchSettings(radius_m=-1)
    with pytest.raises(MapmatchError, match=r"refine_method must be one of 'pattern', 'least_squares', got 'lm'"):
        MatchSettings(refine_method="lm")
    with pytest.raises(MapmatchError, match=r"retry_swarm must be 2 integers ≥ 1"):
        MatchSettings(retry_swarm=(25.5, 12))
    with pytest.raises(MapmatchError, match=r"ConfidenceModel\.score_gain"):
        ConfidenceModel(score_gain=-1.0)
    with pytest.raises(MapmatchError, match=r"Calibration\.kappa"):
        Calibration(kappa=0.0)


def test_every_settings_field_is_declared_with_a_description():
    for cls in (MatchSettings, ConfidenceModel):
        rows = describe(cls)
        assert rows and all(r["doc"] and r["valid"] for r in rows)
    rows = TrackerConfig.describe()
    assert len(rows) == len(TrackerConfig.names()) >= 40
    assert all(r["doc"] for r in rows)


def test_tracker_options_reach_their_group_by_flat_name():
    c = TrackerConfig().with_values(lost_score=0.3, box_m=1.0, fuse=False, gap_s=None)
    assert (c.gate.lost_score, c.search.box_m, c.motion.fuse, c.gate.gap_s) == (0.3, 1.0, False, None)
    assert c.flat()["lost_score"] == 0.3 and TrackerConfig().flat()["lost_score"] == 0.45
    with pytest.raises(MapmatchError, match=r"unknown tracker option 'box' \(did you mean 'box_m'\?\)"):
        TrackerConfig().with_values(box=1.0)
    with pytest.raises(MapmatchError, match=r"LocalSearch\.box_m must be a number of m > 0, got 0"):
        TrackerConfig().with_values(box_m=0)
    with pytest.raises(MapmatchError, match="carry_attitude"):
        TrackerConfig().with_values(carry_attitude=1.5)
