"""Every test session caches prepared maps in its own temporary folder, never in the user's."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_map_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("MAPMATCH_CACHE_DIR", str(tmp_path_factory.mktemp("map-cache")))
    yield
    mp.undo()
