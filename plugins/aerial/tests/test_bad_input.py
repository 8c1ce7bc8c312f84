"""Bad aerial inputs: options outside their meaning and damaged maps are one clear error."""

from __future__ import annotations

import pytest

pytest.importorskip("rasterio")

from mapmatch import Locator  # noqa: E402
from mapmatch.cli import main as cli  # noqa: E402
from mapmatch.errors import MapError, PluginError  # noqa: E402
from mapmatch.testing import shared_data  # noqa: E402

NAIP = shared_data(__file__) / "naip" / "m_4709963_se_14_1_20160816.tif"


@pytest.mark.parametrize("option, value, needle", [
    ("candidates", "abc", "candidates must be an integer in [1, 50]"),
    ("candidates", 2.5, "candidates must be an integer"),
    ("coarse_factor", 0, "coarse_factor must be an integer in [1, 64]"),
    ("heading_step_deg", 1e-6, "heading_step_deg must be a number of deg in [0.1, 90]"),  # would take hours
    ("heading_range_deg", 400, "heading_range_deg must be a number of deg in [0, 180]"),
    ("miss", 5, "miss must be a number in [-1, 0]"),  # gave a score of 4.94
    ("max_points", -3, "max_points must be an integer in [16, 100000]"),
    ("power", float("nan"), "power must be a number"),
    ("cell_m", 0.0, "cell_m must be a number of m in [0.01, 1000]"),
])
def test_an_option_outside_its_meaning_is_refused_before_any_map_is_read(option, value, needle):
    with pytest.raises(PluginError, match=None) as err:
        Locator("aerial", **{option: value})
    assert needle in str(err.value) and repr(value) in str(err.value)


def test_a_fine_stage_keypoint_count_is_bounded():
    from mapmatch.errors import MapmatchError

    with pytest.raises(MapmatchError, match=r"tile_features must be an integer in \[16, 1000000\]"):
        Locator("aerial", fine_tile_features=1e308)  # OpenCV's SIFT_create overflowed


@pytest.mark.skipif(not NAIP.is_file(), reason=f"shared data not found: {NAIP}")
@pytest.mark.parametrize("cut", [3000, 300_000])
def test_a_truncated_geotiff_is_one_line(tmp_path, capsys, cut):
    """A GeoTIFF that opens but ends early (a broken download) is a MapError naming the file."""
    bad = tmp_path / "trunc.tif"
    bad.write_bytes(NAIP.read_bytes()[:cut])
    with pytest.raises(MapError, match="trunc.tif"):
        Locator("aerial", map=str(bad))
    assert cli(["locate", "--plugin", "aerial", "--map", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mapmatch: error: cannot read map") and "Traceback" not in err
