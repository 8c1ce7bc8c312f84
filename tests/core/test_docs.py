"""The docs: the API reference is generated from the docstrings and must be current; the
guides' examples are what the code reads."""

from __future__ import annotations

import importlib.util
from pathlib import Path

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_api_reference_is_current():
    spec = importlib.util.spec_from_file_location("gen_api", DOCS / "gen_api.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (DOCS / "api.md").read_text(encoding="utf-8") == mod.render(), "run: python docs/gen_api.py"


def test_public_functions_have_docstrings():
    spec = importlib.util.spec_from_file_location("gen_api", DOCS / "gen_api.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert "(no docstring)" not in mod.render()


def test_the_trust_guides_camera_json_is_a_camera_with_its_sigmas():
    import json
    import re

    from mapmatch.geometry import Camera

    blocks = re.findall(r"```json\n(.*?)```", (DOCS / "trust.md").read_text(encoding="utf-8"), re.S)
    assert blocks
    cam = Camera.from_dict(json.loads(blocks[0]))
    assert (cam.tilt_sigma_deg, cam.roll_sigma_deg, cam.height_sigma_m) == (1.0, 1.0, 0.01)
