"""The command line: bad input gives one line on stderr and exit status 2."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from mapmatch.cli import main
from mapmatch_soccer_field import field_model

from mapmatch.testing import WORKED_CAMERA, camera_file
from mapmatch_soccer_field.sim import plain_frame


@pytest.fixture
def frame(tmp_path, camera):
    img = plain_frame(field_model("spl"), camera, x=-2.0, y=1.2, heading_deg=-30.0, rng=0)
    p = tmp_path / "frame.png"
    cv2.imwrite(str(p), img)
    return p


@pytest.fixture
def camfile(tmp_path):
    p = tmp_path / "camera.json"
    p.write_text(json.dumps(WORKED_CAMERA))
    return p


def _err(capsys, argv, needle):
    assert main(argv) == 2
    out = capsys.readouterr()
    lines = [ln for ln in out.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("mapmatch: error:"), out.err
    assert needle in lines[0], lines[0]
    assert "Traceback" not in out.err


def test_locate_json(capsys, frame, camfile):
    assert main(["locate", "--plugin", "soccer_field", "--image", str(frame), "--camera", str(camfile),
                 "--heading-deg", "-20", "--json", "--optimiser", "exhaustive", "--preset", "paper"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {"x", "y", "heading_deg", "score", "evaluations"} <= set(d)
    assert abs(d["x"] + 2.0) < 0.3 and abs(d["y"] - 1.2) < 0.3 and abs(d["heading_deg"] + 30) < 15
    assert d["evaluations"] == 21600 and -1 <= d["score"] <= 1


def test_locate_builtin_sample_prints_truth(capsys):
    assert main(["locate", "--plugin", "soccer_field", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["position_error_m"] < 0.3 and d["heading_error_deg"] < 15
    assert d["truth"]["x"] == pytest.approx(1.85)


def test_render_then_locate(tmp_path, capsys, camfile):
    out = tmp_path / "r.png"
    assert main(["render", "--plugin", "soccer_field", "--x", "1.0", "--y", "-1.5", "--heading-deg", "120",
                 "--camera", str(camfile), "-o", str(out), "--seed", "3"]) == 0
    img = cv2.imread(str(out))
    assert img.shape == (480, 640, 3)
    capsys.readouterr()
    assert main(["locate", "--image", str(out), "--camera", str(camfile), "--heading-deg", "110", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert np.hypot(d["x"] - 1.0, d["y"] + 1.5) < 0.3


def test_missing_image(capsys, tmp_path):
    _err(capsys, ["locate", "--camera", camera_file(tmp_path), "--image", str(tmp_path / "none.png"), "--heading-deg", "0"], "image file not found")


def test_empty_image(capsys, tmp_path):
    p = tmp_path / "empty.png"
    p.write_bytes(b"")
    _err(capsys, ["locate", "--camera", camera_file(tmp_path), "--image", str(p), "--heading-deg", "0"], "image file is empty")


def test_corrupt_image(capsys, tmp_path):
    p = tmp_path / "bad.png"
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 50)
    _err(capsys, ["locate", "--camera", camera_file(tmp_path), "--image", str(p), "--heading-deg", "0"], "cannot decode image")


def test_wrong_size(capsys, tmp_path, frame):
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.resize(cv2.imread(str(frame)), (320, 240)))
    _err(capsys, ["locate", "--camera", camera_file(tmp_path), "--image", str(small), "--heading-deg", "0"], "image is 320×240 but the camera is 640×480")


@pytest.mark.parametrize(
    "change, needle",
    [({"fx": None}, "missing required key(s): fx"), ({"lens": "wide"}, "unknown key(s): lens"),
     ({"fy": float("nan")}, "'fy' must be finite"), ({"tilt_deg": -45.0}, "sees no ground")],
)
def test_bad_camera_file(capsys, tmp_path, frame, change, needle):
    d = dict(WORKED_CAMERA)
    for k, v in change.items():
        d.pop(k) if v is None else d.__setitem__(k, v)
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(d))  # json writes NaN, which Python's json reads back
    _err(capsys, ["locate", "--image", str(frame), "--camera", str(p), "--heading-deg", "0"], needle)


def test_no_line_pixels(capsys, tmp_path):
    green = np.zeros((480, 640, 3), np.uint8)
    green[:] = (40, 140, 50)
    p = tmp_path / "green.png"
    cv2.imwrite(str(p), green)
    _err(capsys, ["locate", "--camera", camera_file(tmp_path), "--image", str(p), "--heading-deg", "0"], "no line pixels found")


def test_no_field(capsys, tmp_path):
    p = tmp_path / "grey.png"
    cv2.imwrite(str(p), np.full((480, 640, 3), 128, np.uint8))
    _err(capsys, ["locate", "--camera", camera_file(tmp_path), "--image", str(p), "--heading-deg", "0"], "no green field in view")


def test_unknown_plugin_and_optimiser(capsys, frame):
    _err(capsys, ["locate", "--camera", camera_file(frame.parent), "--plugin", "golf", "--image", str(frame), "--heading-deg", "0"],
         "unknown plugin 'golf'; valid:")
    _err(capsys, ["locate", "--camera", camera_file(frame.parent), "--image", str(frame), "--heading-deg", "0", "--optimiser", "ga"],
         "unknown optimiser 'ga'; valid: exhaustive, pso")


def test_without_heading_every_heading_is_searched_and_a_given_one_is_finite(capsys, frame):
    assert main(["locate", "--camera", camera_file(frame.parent), "--image", str(frame), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ambiguous"] == "symmetry" and len(d["hypotheses"]) == 2
    assert any(abs(h["x"] + 2.0) < 0.3 and abs(h["y"] - 1.2) < 0.3 for h in d["hypotheses"])
    _err(capsys, ["locate", "--camera", camera_file(frame.parent), "--image", str(frame), "--heading-deg", "nan"],
         "--heading-deg must be a finite")


def test_input_file_untouched(frame, capsys):
    before = frame.read_bytes()
    main(["locate", "--camera", camera_file(frame.parent, "soccer_field"), "--image", str(frame), "--heading-deg", "-30"])
    assert frame.read_bytes() == before


def test_plugins_listing(capsys):
    assert main(["plugins"]) == 0
    assert "soccer_field" in capsys.readouterr().out
    assert main(["plugins", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert "pso" in d["optimisers"] and "soccer_field" in d["maps"]


def test_render_unwritable(capsys, tmp_path):
    _err(capsys, ["render", "--x", "0", "--y", "0", "--heading-deg", "0", "-o", str(tmp_path / "no" / "f.png")],
         "cannot write image")


def test_locate_with_an_attitude_reading(capsys):
    # the sample camera is level with camera.json: the reading says so, and the polish stays there
    assert main(["locate", "--plugin", "soccer_field", "--json", "--attitude-deg", "30", "0",
                 "--attitude-sigma-deg", "0.2"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["position_error_m"] < 0.05 and d["heading_error_deg"] < 1.0
    assert abs(d["tilt_correction_deg"]) < 0.3 and abs(d["roll_correction_deg"]) < 0.3
    _err(capsys, ["locate", "--attitude-deg", "nan", "0"], "attitude_deg must be two finite")
    _err(capsys, ["locate", "--attitude-deg", "30", "0", "--attitude-sigma-deg", "0"], "attitude_sigma_deg")


def test_render_at_lat_lon_needs_a_plugin_that_has_them(capsys, tmp_path):
    out = str(tmp_path / "v.png")
    assert main(["render", "--plugin", "soccer_field", "--lat", "47", "--lon", "-99", "--heading-deg", "0",
                 "-o", out]) == 2
    assert "--x/--y only" in capsys.readouterr().err
    assert main(["render", "--plugin", "soccer_field", "--x", "1", "--heading-deg", "0", "-o", out]) == 2
    assert "needs --x and --y" in capsys.readouterr().err


def test_a_users_image_needs_its_camera_and_map(capsys, frame, tmp_path):
    """The built-in camera and demo map describe the sample frame only: a user's image
    without them is refused, naming the option."""
    _err(capsys, ["locate", "--image", str(frame), "--heading-deg", "0"], "--camera CAMERA.json is required with --image")
    _err(capsys, ["locate", "--plugin", "aerial", "--camera", camera_file(tmp_path, "aerial"), "--image", str(frame),
                  "--heading-deg", "0"], "--map is required with --image for plugin 'aerial'")
    _err(capsys, ["locate", "--images", str(frame), "--heading-deg", "0"], "--camera CAMERA.json is required with --images")


def test_render_to_an_unknown_format_and_bench_onto_a_file(capsys, tmp_path):
    _err(capsys, ["render", "--x", "0", "--y", "0", "--heading-deg", "0", "-o", str(tmp_path / "x.xyz")],
         "not an image format OpenCV writes")
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    assert main(["bench", "--plugin", "soccer_field", "--frames", "2", "--out", str(afile)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not a folder" in err and "Traceback" not in err
    assert afile.read_text() == "keep me"
    assert main(["bench", "--plugin", "aerial", "--frames", "2", "--out", str(afile / "sub")]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_file_system_errors_and_bugs_are_one_line(capsys, monkeypatch):
    """What no check caught is still one line: a file system error exits 2, a bug 1."""
    from mapmatch.cli import tools

    def denied(args):
        raise PermissionError(13, "Permission denied", "/root/x.png")

    monkeypatch.setattr(tools, "cmd_plugins", denied)
    assert main(["plugins"]) == 2
    assert capsys.readouterr().err == "mapmatch: error: Permission denied: /root/x.png\n"
    monkeypatch.setattr(tools, "cmd_plugins", lambda args: 1 / 0)
    monkeypatch.delenv("MAPMATCH_DEBUG", raising=False)
    assert main(["plugins"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("mapmatch: internal error: ZeroDivisionError") and err.count("\n") == 1
