"""Shared fixtures: the conventions' example camera and the shared data folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mapmatch.geometry import Camera

WORKED_CAMERA = {
    "width": 640, "height": 480, "fx": 320.0, "fy": 320.0, "cx": 319.5, "cy": 239.5,
    "height_m": 0.6, "tilt_deg": 30.0,
}


@pytest.fixture(scope="session")
def loc():
    """The soccer field's default Locator, built once: it keeps no state between calls."""
    from mapmatch import Locator

    return Locator("soccer_field")


@pytest.fixture
def camera() -> Camera:
    return Camera.from_dict(WORKED_CAMERA)


def shared_data() -> Path:
    """``../shared/data`` beside the repository (or ``$MAPMATCH_DATA``)."""
    env = os.environ.get("MAPMATCH_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"
