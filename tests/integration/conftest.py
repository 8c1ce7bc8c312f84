"""Fixtures: the soccer field's default Locator (built once) and the conventions' camera."""

from __future__ import annotations

import pytest

from mapmatch.geometry import Camera
from mapmatch.testing import WORKED_CAMERA


@pytest.fixture(scope="session")
def loc():
    """The soccer field's default Locator, built once: it keeps no state between calls."""
    from mapmatch import Locator

    return Locator("soccer_field")


@pytest.fixture
def camera() -> Camera:
    """The conventions' example camera (its worked projection values)."""
    return Camera.from_dict(WORKED_CAMERA)
