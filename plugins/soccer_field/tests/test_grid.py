"""Equation (8) and the SPL map grid."""

from __future__ import annotations

import numpy as np
import pytest

from mapmatch.errors import MapError
from mapmatch.grid import MapGrid, distance_in_cells, eq8_weights
from mapmatch_soccer_field import FieldMap, field_model


def test_eq8_values():
    d = np.array([0.0, 1.0, 2.0, 5.0, 9.0, 10.0, 10.5, 30.0])
    w = eq8_weights(d)
    expected = [1.0, 0.9**4, 0.8**4, 0.5**4, 0.1**4, 0.0, -1.0, -1.0]
    np.testing.assert_allclose(w, expected, atol=1e-7)


def test_eq8_on_a_known_grid():
    feats = np.zeros((31, 31), bool)
    feats[15, 15] = True
    g = MapGrid.from_features(feats, cell_m=0.05, origin=(0.0, 0.0))
    assert g.weights[15, 15] == pytest.approx(1.0)
    assert g.weights[15, 18] == pytest.approx(0.7**4, abs=1e-6)      # 3 cells away
    assert g.weights[18, 19] == pytest.approx(0.5**4, abs=1e-6)      # (3, 4): 5 cells
    assert g.weights[15, 25] == pytest.approx(0.0, abs=1e-6)         # exactly 10
    assert g.weights[15, 26] == -1.0 and g.weights[0, 0] == -1.0     # beyond 10
    d = distance_in_cells(feats)
    assert d[17, 17] == pytest.approx(np.sqrt(8), abs=1e-3)


def test_spl_grid_is_the_papers():
    g = FieldMap(field_model("spl")).grid()
    assert g.shape == (148, 208)
    assert g.cell_m == 0.05
    np.testing.assert_allclose(g.extent, [[-5.2, 5.2], [-3.7, 3.7]])
    # the paper's 21 600 field cells: cell centres between the outer lines
    xs = g.cell_to_world(np.column_stack([np.arange(208), np.zeros(208)]))[:, 0]
    ys = g.cell_to_world(np.column_stack([np.zeros(148), np.arange(148)]))[:, 1]
    inside = ((xs >= -4.5) & (xs <= 4.5)).sum() * ((ys >= -3.0) & (ys <= 3.0)).sum()
    assert inside == 21600


def test_spl_weights_are_symmetric_about_lines():
    g = FieldMap(field_model("spl")).grid()
    w = g.weights
    # the field is symmetric about x = 0 and y = 0: w must be too
    np.testing.assert_allclose(w, w[:, ::-1], atol=1e-6)
    np.testing.assert_allclose(w, w[::-1, :], atol=1e-6)
    # halfway line at x = 0 sits between columns 103 and 104: both are line cells
    row = 74 + 20  # y = 1.025, away from the circle and the centre mark
    assert g.features[row, 103] and g.features[row, 104] and not g.features[row, 102]
    np.testing.assert_allclose(w[row, 100:108], w[row, 100:108][::-1], atol=1e-7)
    assert w[row, 102] == pytest.approx(0.9**4, abs=1e-6)


def test_kidsize_grid():
    g = FieldMap(field_model("kidsize")).grid()
    assert g.shape == (160, 220)  # 11 × 8 m carpet at 5 cm


def test_unknown_field():
    with pytest.raises(MapError, match="unknown field 'nope'; known fields: kidsize, spl"):
        field_model("nope")


def test_empty_feature_raster_is_an_error():
    with pytest.raises(MapError, match="no feature cell"):
        MapGrid.from_features(np.zeros((5, 5), bool), cell_m=1.0, origin=(0, 0))


def test_grid_is_read_only():
    g = FieldMap(field_model("spl")).grid()
    with pytest.raises(ValueError):
        g.weights[0, 0] = 5.0


def test_optional_features_fit_but_are_not_required():
    feats = np.zeros((31, 31), bool)
    feats[15, 5] = True
    opt = np.zeros_like(feats)
    opt[15, 25] = True
    g = MapGrid.from_features(feats, cell_m=0.05, origin=(0.0, 0.0), optional=opt)
    assert g.weights[15, 25] == pytest.approx(1.0)                   # w counts them
    assert g.weights[15, 22] == pytest.approx(0.7**4, abs=1e-6)
    assert not g.features[15, 25] and g.support[15, 25]              # coverage expects only features
    assert g.distance_padded(2)[17, 27] == 0.0                       # the polish pulls to them
    assert g.reweighted(max_d=20.0).weights[15, 25] == pytest.approx(1.0)
    with pytest.raises(MapError, match="optional"):
        MapGrid.from_features(feats, cell_m=0.05, origin=(0.0, 0.0), optional=np.zeros((3, 3), bool))


def test_goal_frame_bars_are_optional_cells_behind_the_goal_lines():
    spl = field_model("spl")
    plain = FieldMap(spl).grid()
    g = FieldMap(spl, goal_frame=True).grid()
    assert plain.optional is None
    np.testing.assert_array_equal(g.features, plain.features)
    bars = g.optional & ~g.features
    xy = g.cell_to_world(np.argwhere(bars)[:, ::-1].astype(float))
    # back bars at |x| = 4.5 + 0.5 between the posts, side bars at |y| = 0.8 behind the goal line
    assert np.all(np.abs(xy[:, 0]) >= 4.5) and np.all(np.abs(xy[:, 0]) <= 5.05)
    assert np.all(np.abs(xy[:, 1]) <= 0.8 + 0.05)
    back = np.abs(np.abs(xy[:, 0]) - 5.0) < 0.03
    assert back.sum() >= 2 * 2 * 30  # two cells thick, 1.6 m long, both goals
    assert g.weights[bars].min() == pytest.approx(1.0)
    assert plain.weights[bars].max() < 1.0


def test_flat_index_rounds_to_cells_and_keeps_a_margin_inside_the_padding():
    g = MapGrid.from_features(np.eye(10, 20, dtype=bool), cell_m=0.5, origin=(0.0, 0.0))  # 10 rows, 20 cols
    pad, width = 3, 20 + 2 * 3
    xy = np.array([[0.25, 0.25], [2.6, 1.4], [-50.0, 2.25], [9.9, 99.0]])
    idx = g.flat_index(xy, pad=pad)
    # cell (col 0, row 0); (5, 2) by rounding; far left → col 0; far up → the last row
    assert idx.tolist() == [(0 + pad) * width + 0 + pad, (2 + pad) * width + 5 + pad,
                            (4 + pad) * width + 0 + pad, (9 + pad) * width + 19 + pad]
