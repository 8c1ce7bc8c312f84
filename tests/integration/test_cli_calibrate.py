"""``mapmatch calibrate``: a camera rendered at known poses is recovered from a wrong guess."""

from __future__ import annotations

import json

import cv2
import pytest

from mapmatch.cli import main
from mapmatch.testing import WORKED_CAMERA
from mapmatch_soccer_field import field_model
from mapmatch_soccer_field.sim import plain_frame
from mapmatch.geometry import Camera

TRUE = Camera.from_dict({**WORKED_CAMERA, "fx": 330.0, "fy": 330.0, "height_m": 0.62, "tilt_deg": 32.0,
                         "roll_deg": 0.8})
POSES = [(-2.0, 1.2, -30.0), (1.5, -1.0, 40.0), (3.0, 2.0, -120.0), (-3.2, -1.5, 70.0), (0.5, 0.4, 170.0)]


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    d = tmp_path_factory.mktemp("views")
    rows = ["image,x,y,heading_deg"]
    for i, (x, y, h) in enumerate(POSES):
        cv2.imwrite(str(d / f"v{i}.png"), plain_frame(field_model("spl"), TRUE, x=x, y=y, heading_deg=h, rng=i))
        rows.append(f"v{i}.png,{x},{y},{h}")
    (d / "views.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    (d / "guess.json").write_text(json.dumps(WORKED_CAMERA), encoding="utf-8")
    return d


def test_calibrate_recovers_the_rendered_camera(views, capsys):
    out = views / "fitted.json"
    assert main(["calibrate", "--camera", str(views / "guess.json"), "--views", str(views / "views.csv"),
                 "-o", str(out), "--json", "--pose-sigma-m", "0", "--pose-sigma-deg", "0"]) == 0
    rep = json.loads(capsys.readouterr().out)
    cam = json.loads(out.read_text())
    assert cam["height_m"] == pytest.approx(0.62, abs=0.02)
    assert cam["tilt_deg"] == pytest.approx(32.0, abs=0.4)
    assert cam["roll_deg"] == pytest.approx(0.8, abs=0.3)
    assert cam["fx"] == pytest.approx(330.0, abs=10.0) and cam["fy"] == cam["fx"]
    assert rep["uncertainty"] == "jackknife" and set(rep["sigma"]) == {"height_m", "tilt_deg", "roll_deg", "focal_px"}
    assert rep["line_median_m"] < 0.02 and len(rep["views"]) == len(POSES)
    Camera.from_file(out)  # a valid camera.json
    # the written camera says how well its focal length is known, as the fit measured it
    assert cam["focal_sigma_px"] == pytest.approx(rep["sigma"]["focal_px"]) and 0 < cam["focal_sigma_px"] < 10


def _err(capsys, argv, needle):
    assert main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("mapmatch: error:") and needle in err[0], err


def test_calibrate_bad_input(views, capsys, tmp_path):
    guess, vfile = str(views / "guess.json"), str(views / "views.csv")
    _err(capsys, ["calibrate", "--views", vfile, "-o", str(tmp_path / "c.json")], "--camera GUESS.json is required")
    _err(capsys, ["calibrate", "--camera", guess, "-o", str(tmp_path / "c.json")], "give the images and their poses")
    _err(capsys, ["calibrate", "--camera", guess, "--views", str(tmp_path / "none.csv"), "-o", str(tmp_path / "c.json")],
         "views file not found")
    bad = tmp_path / "bad.csv"
    bad.write_text("image,x,y\nv0.png,1,2\n", encoding="utf-8")
    _err(capsys, ["calibrate", "--camera", guess, "--views", str(bad), "-o", str(tmp_path / "c.json")],
         "missing 'heading_deg'")
    _err(capsys, ["calibrate", "--camera", guess, "--views", vfile, "--free", "height_m,zoom", "-o",
                  str(tmp_path / "c.json")], "calibration parameters")
    _err(capsys, ["calibrate", "--camera", guess, "--view", "x.png", "1", "two", "3", "-o", str(tmp_path / "c.json")],
         "must be numbers")
    _err(capsys, ["calibrate", "--camera", guess, "--views", vfile, "--no-lines", "-o", str(tmp_path / "c.json")],
         "no view has landmarks")
    _err(capsys, ["calibrate", "--camera", guess, "--views", vfile, "-o", str(tmp_path / "no" / "c.json")],
         "is not a directory")
