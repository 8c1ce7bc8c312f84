"""docs/writing-a-plugin.md, run as a reader would: its files written out, installed, used.

Every block the page marks with ``<!-- file: PATH -->`` is written to PATH in a temporary
folder; the distribution is installed there (``pip install --target``, no network); then
``mapmatch plugins``, ``mapmatch locate --plugin floorplan`` and the page's own test file
run against it in subprocesses that find the plugin by its entry point.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[2] / "docs" / "writing-a-plugin.md"
FILE_BLOCK = re.compile(r"<!-- file: (?P<path>[^ ]+) -->\n```[a-z]*\n(?P<body>.*?)```", re.S)


def page_files() -> dict[str, str]:
    """The page's files: path → text, in the order the page gives them."""
    return {m["path"]: m["body"] for m in FILE_BLOCK.finditer(PAGE.read_text(encoding="utf-8"))}


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict[str, str]:
    """The page's plugin written out and installed into a private folder; the environment
    of a process that sees it."""
    root = tmp_path_factory.mktemp("tutorial")
    for rel, text in page_files().items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    site = root / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--no-index", "--target", str(site), str(root / "mapmatch-floorplan")], check=True,
                   capture_output=True)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    return {"env": env, "root": str(root)}


def test_the_page_gives_a_whole_distribution():
    files = page_files()
    assert set(files) == {"mapmatch-floorplan/pyproject.toml", "mapmatch-floorplan/mapmatch_floorplan/__init__.py",
                          "mapmatch-floorplan/mapmatch_floorplan/plan.py",
                          "mapmatch-floorplan/mapmatch_floorplan/plugin.py",
                          "mapmatch-floorplan/tests/test_floorplan.py"}
    assert '[project.entry-points."mapmatch.plugins"]' in files["mapmatch-floorplan/pyproject.toml"]


def test_the_installed_plugin_is_listed(installed):
    out = subprocess.run([sys.executable, "-m", "mapmatch", "plugins", "--json"], env=installed["env"],
                         capture_output=True, text=True, check=True)
    assert "floorplan" in json.loads(out.stdout)["maps"]


def test_mapmatch_locate_finds_the_sample_frame(installed):
    out = subprocess.run([sys.executable, "-m", "mapmatch", "locate", "--plugin", "floorplan", "--json"],
                         env=installed["env"], capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert d["position_error_m"] < 0.10 and d["heading_error_deg"] < 3.0 and d["confident"]
    assert math.isclose(d["truth"]["x"], 3.0) and d["score"] > 0.9


def test_the_pages_own_tests_pass(installed):
    test = Path(installed["root"]) / "mapmatch-floorplan" / "tests" / "test_floorplan.py"
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir",
                          str(test.parent), str(test)], env=installed["env"], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "4 passed" in out.stdout
