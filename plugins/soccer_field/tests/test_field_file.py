"""Field geometry: the built-in models, fields from TOML / JSON files, their checks and landmarks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mapmatch import Locator, MapError
from mapmatch_soccer_field import FieldMap, field_model
from mapmatch_soccer_field.field import field_from_mapping, field_parameters, load_field


def test_spl2013_is_the_field_of_the_2013_rules():
    f = field_model("spl2013")
    assert (f.length, f.width, f.circle_diameter, f.penalty_depth, f.penalty_width, f.penalty_mark,
            f.goal_width) == (6.0, 4.0, 1.2, 0.6, 2.2, 1.8, 1.4)
    assert f.goal_area_depth == 0.0
    # 5 lines of the outline and halfway, the centre dash, two penalty boxes (3 each), two crosses (2 each)
    assert len(f.segments()) == 5 + 1 + 6 + 4
    g = FieldMap(f).grid()
    assert g.shape == (108, 148)  # 7.4 × 5.4 m of carpet at 5 cm
    assert f.distance_to_centrelines(np.array([[-3.0 + 0.6, 1.1]]))[0] == pytest.approx(0.0)  # penalty box corner
    assert f.distance_to_centrelines(np.array([[0.0, 0.6]]))[0] == pytest.approx(0.0)  # the circle


def test_landmarks_are_where_the_lines_meet():
    f = field_model("spl2013")
    lm = f.landmarks()
    assert {(x, y) for x, y, _ in lm["T"]} >= {(0.0, -2.0), (0.0, 2.0), (3.0, 1.1), (-3.0, -1.1)}
    assert {(x, y) for x, y, _ in lm["X"]} == {(0.0, 0.0), (0.0, -0.6), (0.0, 0.6), (1.2, 0.0), (-1.2, 0.0)}
    assert len(lm["L"]) == 8 and np.all(lm["U"][:, 2] == 0.8) and np.all(lm["G"][:, 2] == 0.0)
    for kind in ("L", "T", "X"):  # every one of them lies on paint
        assert f.distance_to_centrelines(lm[kind][:, :2]).max() < 1e-9


def test_a_toml_file_gives_a_field(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text('base = "spl2013"\nborder = 0.35\nname = "lab"\n', encoding="utf-8")
    f = field_model(str(p))
    assert f.name == "lab" and f.border == 0.35 and f.length == 6.0
    assert FieldMap(f).grid().shape == (94, 134)  # 6.7 × 4.7 m
    q = tmp_path / "venue.json"
    q.write_text(json.dumps({"length": 8.0, "width": 5.0, "penalty_width": 3.0}), encoding="utf-8")
    g = load_field(q)
    assert (g.name, g.length, g.width, g.penalty_width, g.circle_diameter) == ("venue", 8.0, 5.0, 3.0, 1.5)


def test_a_field_file_reaches_the_locator(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text("length = 6.0\nwidth = 4.0\npenalty_width = 2.2\ngoal_area_width = 1.6\n", encoding="utf-8")
    loc = Locator("soccer_field", field=str(p), cache=False)
    ext = loc.grid.extent
    assert ext[0].tolist() == pytest.approx([-3.7, 3.7]) and ext[1].tolist() == pytest.approx([-2.7, 2.7])


@pytest.mark.parametrize("text, match", [
    ("lenght = 6\n", "unknown field dimension 'lenght' \\(did you mean 'length'\\?\\)"),
    ('length = "six"\n', "length must be a number of metres"),
    ("length = -1\n", "length must be a number of m in \\[0.5, 200\\]"),
    ("penalty_width = 9\n", "penalty_width \\(9 m\\) must be in \\(0, width = 6 m\\]"),
    ("goal_area_width = 4.5\n", "goal area .* must fit inside the penalty area"),
    ("circle_diameter = 6.5\n", "circle_diameter .* must be less than"),
    ('base = "rugby"\n', "unknown base field 'rugby'"),
    ("length = [", "not valid TOML"),
])
def test_bad_field_files_are_clear_errors(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(MapError, match=match):
        field_model(str(p))


def test_missing_files_and_names():
    with pytest.raises(MapError, match="field file not found"):
        field_model("/nonexistent/field.toml")
    with pytest.raises(MapError, match="unknown field 'spl9'; known fields: kidsize, spl, spl2013"):
        field_model("spl9")
    with pytest.raises(MapError, match="must hold a table"):
        field_from_mapping([1, 2])  # type: ignore[arg-type]


def test_every_dimension_is_declared_with_its_unit():
    names = {d["name"]: d for d in field_parameters()}
    assert {"length", "width", "border", "penalty_mark", "goal_width"} <= set(names)
    assert all(d["unit"] == "m" and d["doc"] for d in names.values())
