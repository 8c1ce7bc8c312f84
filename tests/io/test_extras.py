"""The extras stay optional: importing mapmatch imports none; a missing one is one line naming it."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from mapmatch.cli import main
from mapmatch.testing import camera_file

EXTRAS = ("rosbags", "pymavlink", "dask", "distributed", "pyarrow", "jsonschema")


def test_importing_mapmatch_imports_no_extra():
    code = ("import sys, mapmatch, mapmatch.io, mapmatch.cli, mapmatch.io.ros, mapmatch.io.mavlink, "
            "mapmatch.io.batch, mapmatch.io.schema; print(sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{EXTRAS!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("argv, module, extra", [
    (["locate", "--camera", "{cam}", "--bag", "b", "--image-topic", "/i", "--heading-deg", "0"], "rosbags.highlevel",
     "ros"),
    (["batch", "--camera", "{cam}", "--images", "{d}/*.png", "--heading-deg", "0", "--out", "{d}/o.jsonl"],
     "distributed", "batch"),
    (["locate", "--camera", "{cam}", "--images", "{d}/f.png", "--heading-deg", "0", "--mavlink",
      "udpout:127.0.0.1:9"],
     "pymavlink.dialects.v20.common", "mavlink"),
])
def test_a_missing_extra_is_one_line(argv, module, extra, tmp_path, monkeypatch, capsys):
    (tmp_path / "f.png").write_bytes(b"")
    monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    cam = camera_file(tmp_path)
    assert main([a.replace("{d}", str(tmp_path)).replace("{cam}", cam) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"pip install 'mapmatch[{extra}]'" in err, err


def test_the_ros2_node_example_parses_and_uses_public_helpers():
    src = (Path(__file__).resolve().parents[2] / "docs" / "examples" / "ros2_node.py").read_text(encoding="utf-8")
    tree = ast.parse(src)
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module.startswith("mapmatch")
             for a in n.names}
    import mapmatch.io
    import mapmatch.io.poses
    import mapmatch.io.ros

    public = set(mapmatch.io.__all__) | set(mapmatch.io.ros.__all__) | set(mapmatch.io.poses.__all__) | {
        "Locator", "MapmatchError"}
    assert names <= public, names - public
