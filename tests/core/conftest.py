"""Fixtures of the core's tests: nothing here needs a plugin installed."""

from __future__ import annotations

import pytest

from mapmatch.geometry import Camera
from mapmatch.testing import WORKED_CAMERA


@pytest.fixture
def camera() -> Camera:
    """The conventions' example camera (its worked projection values)."""
    return Camera.from_dict(WORKED_CAMERA)
