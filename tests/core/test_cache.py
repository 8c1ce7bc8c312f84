"""The on-disk cache's array store (a plugin's prepared map that is more than one grid), and
the Locator's GeoJSON for plugins that make none of their own."""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch import Locator, MapCache
from mapmatch.errors import PluginError
from mapmatch.plugins import make_registry
from mapmatch.testing import lines_plugin


def test_arrays_come_back_bit_for_bit_and_a_damaged_file_is_rebuilt(tmp_path):
    cache = MapCache(tmp_path / "c")
    calls = []
    gen = np.random.default_rng(0)
    made = {"w": gen.random((40, 30)).astype(np.float32), "mask": gen.random((40, 30)) > 0.5}

    def build():
        calls.append(1)
        return made

    key = {"raster": "abc", "settings": {"k": 1}}
    first = cache.arrays(key, build, code=[__file__])
    second = cache.arrays(key, build, code=[__file__])
    assert len(calls) == 1
    for name, a in made.items():
        assert second[name].dtype == a.dtype and np.array_equal(second[name], a) and np.array_equal(first[name], a)
    cache.arrays({**key, "settings": {"k": 2}}, build)  # another key: built again
    assert len(calls) == 2
    for f in (tmp_path / "c" / "arrays").iterdir():
        f.write_bytes(b"not a cache file")
    assert np.array_equal(cache.arrays(key, build, code=[__file__])["w"], made["w"]) and len(calls) == 3
    off = MapCache(tmp_path / "off", enabled=False)
    off.arrays(key, build)
    assert len(calls) == 4 and not (tmp_path / "off").exists()


def test_a_plugin_without_its_own_geojson_gives_a_point_or_a_clear_error():
    reg = make_registry(entry_points=False, plugins=[lines_plugin()])
    loc = Locator("lines", registry=reg)
    assert not loc.matcher.capabilities.geojson
    s = loc.plugin.sample(rng=0)
    r = loc.locate(s.image, heading_deg=s.prior_heading_deg, rng=0)
    with pytest.raises(PluginError, match="latitude/longitude"):
        loc.geojson(r)
    r2 = type(r)(**{**r.__dict__, "extra": {"lat": 47.0, "lon": -99.0}})
    feat = loc.geojson(r2)
    assert feat["geometry"] == {"type": "Point", "coordinates": [-99.0, 47.0]} and "lat" not in feat["properties"]
