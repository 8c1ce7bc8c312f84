"""Soccer field geometry (``conventions.md``): the painted lines as segments and circles.

Field frame: origin at the centre spot, +x along the long axis, +y to the left,
metres. Line coordinates are the centres of the painted (5 cm) lines.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mapmatch.errors import MapError
from mapmatch.io.tables import parse_table, read_text
from mapmatch.params import describe, fields_of, param

__all__ = ["FieldModel", "FIELDS", "field_model", "load_field", "field_from_mapping", "field_parameters"]


@dataclass(frozen=True)
class FieldModel:
    """Dimensions of a soccer field, metres.

    Every dimension is a declared parameter (:func:`mapmatch.params.param`: unit, range,
    meaning; :func:`field_parameters` lists them), and the whole is checked for geometry that
    fits together (a penalty area inside its half, a goal area inside the penalty area, the
    centre circle inside the field, the penalty mark inside the penalty area's half). A
    depth of 0 leaves the area (or the mark) out: the SPL field of 2012–2013 has no goal
    area.

    Attributes
    ----------
    name : str
        Model name (``"spl"``, ``"spl2013"``, ``"kidsize"``, or a file's).
    length, width : float
        Between the outer line centres (x and y extent).
    border : float
        Carpet beyond the outer lines.
    line_width : float
        Width of the painted lines.
    circle_diameter : float
        Centre circle diameter (of the line centre).
    penalty_depth, penalty_width : float
        Penalty area (depth 0: none).
    goal_area_depth, goal_area_width : float
        Goal area (depth 0: the rules have none).
    penalty_mark : float
        Distance of the penalty mark's centre from the goal line (0: no mark).
    mark_size : float
        Arm length of the penalty cross and length of the centre dash.
    goal_width : float
        Distance between the goal posts' centres.
    post_diameter, goal_height, goal_depth : float
        Goal posts and net frame.
    goal_bar_diameter : float
        Diameter of the goal frame's bars; the white ones lying on the ground behind the
        goal line (:meth:`goal_frame_segments`) look like paint to a camera.

    Raises
    ------
    MapError
        On a dimension outside its range or geometry that does not fit, naming the field
        and the dimension.
    """

    name: str
    length: float = param(9.0, float, "m", low=0.5, high=200, doc="between the goal lines' centres (x extent)")
    width: float = param(6.0, float, "m", low=0.5, high=200, doc="between the touch lines' centres (y extent)")
    border: float = param(0.7, float, "m", low=0, high=50, doc="carpet beyond the outer lines")
    line_width: float = param(0.05, float, "m", low=0.005, high=0.5, doc="width of the painted lines")
    circle_diameter: float = param(1.5, float, "m", low=0, high=200,
                                   doc="centre circle diameter, of the line centre (0: no circle)")
    penalty_depth: float = param(1.65, float, "m", low=0, high=100,
                                 doc="penalty area depth from the goal line (0: no penalty area)")
    penalty_width: float = param(4.0, float, "m", low=0, high=200, doc="penalty area width")
    goal_area_depth: float = param(0.6, float, "m", low=0, high=100,
                                   doc="goal area depth from the goal line (0: no goal area)")
    goal_area_width: float = param(2.2, float, "m", low=0, high=200, doc="goal area width")
    penalty_mark: float = param(1.3, float, "m", low=0, high=100,
                                doc="penalty mark's centre from the goal line (0: no mark)")
    mark_size: float = param(0.1, float, "m", low=0, high=1,
                             doc="arm of the penalty cross and length of the centre dash (0: none)")
    goal_width: float = param(1.6, float, "m", low=0, high=200, doc="between the goal posts' centres")
    post_diameter: float = param(0.1, float, "m", low=0, high=1, doc="goal post diameter")
    goal_height: float = param(0.8, float, "m", low=0, high=10, doc="goal posts' height")
    goal_depth: float = param(0.5, float, "m", low=0, high=10, doc="goal frame's depth behind the goal line")
    goal_bar_diameter: float = param(0.04, float, "m", low=0, high=1,
                                     doc="the goal frame's ground bars (white bars behind the goal line)")

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise MapError(f"a field's name must be a non-empty string, got {self.name!r}")
        for key, spec in fields_of(self).items():
            v = getattr(self, key)
            if not spec.accepts(v):
                raise MapError(f"field '{self.name}': {key} must be {spec.expected()}, got {v!r}")
        for problem in _misfits(self):
            raise MapError(f"field '{self.name}': {problem}")

    # ---------------------------------------------------------------- lines
    def segments(self) -> np.ndarray:
        """Straight line centres as segments ``[[x0, y0, x1, y1], ...]``, shape (k, 4), metres."""
        L, W = self.length / 2, self.width / 2
        h = self.mark_size / 2
        s = [
            [-L, -W, L, -W], [-L, W, L, W],      # touch lines
            [-L, -W, -L, W], [L, -W, L, W],      # goal lines
            [0.0, -W, 0.0, W],                   # halfway line
        ]
        if h > 0:
            s.append([-h, 0.0, h, 0.0])          # centre mark (dash across)
        for sx in (-1.0, 1.0):
            if self.penalty_depth > 0:
                s += self._box(sx, self.penalty_depth, self.penalty_width)
            if self.goal_area_depth > 0:
                s += self._box(sx, self.goal_area_depth, self.goal_area_width)
            if self.penalty_mark > 0 and h > 0:
                mx = sx * (L - self.penalty_mark)
                s += [[mx - h, 0.0, mx + h, 0.0], [mx, -h, mx, h]]
        return np.array(s, dtype=float)

    def _box(self, sx: float, depth: float, width: float) -> list[list[float]]:
        L = self.length / 2
        x0, x1, hw = sx * L, sx * (L - depth), width / 2
        return [[x1, -hw, x1, hw], [x0, -hw, x1, -hw], [x0, hw, x1, hw]]

    def goal_frame_segments(self) -> np.ndarray:
        """The goals' ground bars (back and sides, behind each goal line) as segments
        ``[[x0, y0, x1, y1], ...]``, shape (6, 4), metres. Not paint: not every field's goals
        have them, so maps use them as optional features."""
        L, g, dp = self.length / 2, self.goal_width / 2, self.goal_depth
        s = []
        for sx in (-1.0, 1.0):
            xb = sx * (L + dp)
            s += [[xb, -g, xb, g], [sx * L, -g, xb, -g], [sx * L, g, xb, g]]
        return np.array(s, dtype=float)

    def circles(self) -> np.ndarray:
        """Circles as ``[[cx, cy, radius], ...]``, shape (k, 3), metres."""
        if self.circle_diameter <= 0:
            return np.zeros((0, 3))
        return np.array([[0.0, 0.0, self.circle_diameter / 2]])

    def goal_posts(self) -> np.ndarray:
        """Goal post centres ``[[x, y], ...]``, shape (4, 2), metres."""
        L, g = self.length / 2, self.goal_width / 2
        return np.array([[-L, -g], [-L, g], [L, -g], [L, g]])

    def landmarks(self) -> dict[str, np.ndarray]:
        """Named points of the field by kind, as robot-vision datasets click them.

        ``"L"`` corners of the lines (field corners, the areas' inner corners), ``"T"``
        junctions (halfway and area lines meeting the touch and goal lines), ``"X"``
        crossings (the circle over the halfway line, the penalty and centre marks), ``"G"``
        goal posts' feet and ``"U"`` their tops (``z`` = ``goal_height``).

        Returns
        -------
        dict of str to ndarray, shape (k, 3)
            ``(x, y, z)`` in metres, field frame.
        """
        L, W = self.length / 2, self.width / 2
        corners = [(sx * L, sy * W) for sx in (-1, 1) for sy in (-1, 1)]
        tees = [(0.0, -W), (0.0, W)]
        for depth, width in ((self.penalty_depth, self.penalty_width), (self.goal_area_depth, self.goal_area_width)):
            if depth > 0:
                corners += [(sx * (L - depth), sy * width / 2) for sx in (-1, 1) for sy in (-1, 1)]
                tees += [(sx * L, sy * width / 2) for sx in (-1, 1) for sy in (-1, 1)]
        crosses = [(0.0, 0.0)] if self.mark_size > 0 else []
        if self.circle_diameter > 0:
            crosses += [(0.0, -self.circle_diameter / 2), (0.0, self.circle_diameter / 2)]
        if self.penalty_mark > 0 and self.mark_size > 0:
            crosses += [(sx * (L - self.penalty_mark), 0.0) for sx in (-1, 1)]
        posts = self.goal_posts()

        def z0(pts: list[tuple[float, float]] | np.ndarray, z: float = 0.0) -> np.ndarray:
            p = np.asarray(pts, float).reshape(-1, 2)
            return np.column_stack([p, np.full(len(p), z)])

        return {"L": z0(corners), "T": z0(tees), "X": z0(crosses), "G": z0(posts),
                "U": z0(posts, self.goal_height)}

    @property
    def carpet(self) -> np.ndarray:
        """``[[xmin, xmax], [ymin, ymax]]`` of the carpet (field plus border), metres."""
        L, W, b = self.length / 2, self.width / 2, self.border
        return np.array([[-L - b, L + b], [-W - b, W + b]])

    @property
    def bounds(self) -> np.ndarray:
        """``[[xmin, xmax], [ymin, ymax]]`` between the outer lines, metres."""
        L, W = self.length / 2, self.width / 2
        return np.array([[-L, L], [-W, W]])

    # ------------------------------------------------------------- distance
    def distance_to_centrelines(self, xy: np.ndarray) -> np.ndarray:
        """Distance from ground points to the nearest line centre, metres.

        Parameters
        ----------
        xy : ndarray, shape (..., 2)
            Points in the field frame, metres.

        Returns
        -------
        d : ndarray, shape (...)
        """
        p = np.asarray(xy, dtype=float)
        best = _distance_to_segments(p, self.segments())
        for cx, cy, r in self.circles():
            best = np.minimum(best, np.abs(np.hypot(p[..., 0] - cx, p[..., 1] - cy) - r))
        return best

    def distance_to_goal_frame(self, xy: np.ndarray) -> np.ndarray:
        """Distance from ground points to the nearest goal ground bar's centre line
        (:meth:`goal_frame_segments`), metres, shape (...)."""
        return _distance_to_segments(np.asarray(xy, dtype=float), self.goal_frame_segments())

    def distance_to_paint(self, xy: np.ndarray) -> np.ndarray:
        """Distance from ground points to the nearest painted line (0 on the paint), metres."""
        return np.maximum(self.distance_to_centrelines(xy) - self.line_width / 2, 0.0)


def _distance_to_segments(p: np.ndarray, segments: np.ndarray) -> np.ndarray:
    best = np.full(p.shape[:-1], np.inf)
    for x0, y0, x1, y1 in segments:
        best = np.minimum(best, _segment_distance(p, x0, y0, x1, y1))
    return best


def _segment_distance(p: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    dx, dy = x1 - x0, y1 - y0
    L2 = dx * dx + dy * dy
    px, py = p[..., 0] - x0, p[..., 1] - y0
    t = np.clip((px * dx + py * dy) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(px.shape)
    return np.hypot(px - t * dx, py - t * dy)


def _misfits(f: FieldModel) -> list[str]:
    """What does not fit together in a field's dimensions (empty when it all does)."""
    L, W = f.length / 2, f.width / 2
    out = []
    if f.penalty_depth > 0:
        if f.penalty_depth >= L:
            out.append(f"penalty_depth ({f.penalty_depth:g} m) must be less than half the length ({L:g} m)")
        if not 0 < f.penalty_width <= f.width:
            out.append(f"penalty_width ({f.penalty_width:g} m) must be in (0, width = {f.width:g} m]")
    if f.goal_area_depth > 0:
        if f.goal_area_depth >= L:
            out.append(f"goal_area_depth ({f.goal_area_depth:g} m) must be less than half the length ({L:g} m)")
        if not 0 < f.goal_area_width <= f.width:
            out.append(f"goal_area_width ({f.goal_area_width:g} m) must be in (0, width = {f.width:g} m]")
        if f.penalty_depth > 0 and (f.goal_area_depth > f.penalty_depth or f.goal_area_width > f.penalty_width):
            out.append(f"the goal area ({f.goal_area_depth:g} × {f.goal_area_width:g} m) must fit inside the "
                       f"penalty area ({f.penalty_depth:g} × {f.penalty_width:g} m)")
    if f.circle_diameter >= min(f.length, f.width):
        out.append(f"circle_diameter ({f.circle_diameter:g} m) must be less than the field's "
                   f"{'width' if f.width <= f.length else 'length'} ({min(f.length, f.width):g} m)")
    if f.penalty_mark >= L:
        out.append(f"penalty_mark ({f.penalty_mark:g} m) must be less than half the length ({L:g} m)")
    if f.goal_width >= f.width:
        out.append(f"goal_width ({f.goal_width:g} m) must be less than the width ({f.width:g} m)")
    if f.line_width >= 0.5 * min(L, W):
        out.append(f"line_width ({f.line_width:g} m) is too wide for a {f.length:g} × {f.width:g} m field")
    return out


FIELDS: dict[str, FieldModel] = {
    # the SPL rules of today (conventions.md)
    "spl": FieldModel("spl"),
    # the SPL rules of 2012–2013: 6 × 4 m, a 0.6 × 2.2 m penalty area and no goal area, the
    # penalty mark 1.8 m out, a 1.2 m circle, goals 1.4 m wide (carpet 7.4 × 5.4 m)
    "spl2013": FieldModel(
        "spl2013", length=6.0, width=4.0, border=0.7, circle_diameter=1.2, penalty_depth=0.6,
        penalty_width=2.2, goal_area_depth=0.0, goal_area_width=0.0, penalty_mark=1.8, goal_width=1.4,
        goal_height=0.8, goal_depth=0.5,
    ),
    "kidsize": FieldModel(
        "kidsize", border=1.0, penalty_depth=2.0, penalty_width=5.0,
        goal_area_depth=1.0, goal_area_width=3.0, penalty_mark=1.5,
        goal_width=2.6, post_diameter=0.1, goal_height=1.2, goal_depth=0.6,
    ),
}

# a field file holds at most a few hundred characters of dimensions
_MAX_FILE_CHARS = 100_000


def field_parameters() -> list[dict[str, Any]]:
    """Every dimension a field file may give: name, default (SPL), unit, valid values, meaning."""
    return describe(FieldModel)


def field_from_mapping(data: Mapping[str, Any], *, name: str = "custom", where: str = "field") -> FieldModel:
    """A field model from a mapping of dimensions (metres), as a field file holds them.

    ``base`` (optional) names the built-in field the mapping starts from (default ``"spl"``);
    ``name`` (optional) names the model; every other key is a :class:`FieldModel` dimension.

    Parameters
    ----------
    data : mapping
        The dimensions.
    name : str, keyword-only
        The model's name when ``data`` gives none.
    where : str, keyword-only
        What to call the source in error messages (a file name).

    Raises
    ------
    MapError
        On an unknown key (with the closest known one), an unknown base, a value that is not
        a number in its range, or geometry that does not fit.
    """
    if not isinstance(data, Mapping):
        raise MapError(f"{where} must hold a table of dimensions, got {type(data).__name__}")
    d = dict(data)
    base_name = d.pop("base", "spl")
    if base_name not in FIELDS:
        raise MapError(f"{where}: unknown base field {base_name!r}; built-in fields: {', '.join(sorted(FIELDS))}")
    model_name = d.pop("name", name)
    known = fields_of(FieldModel)
    for key in d:
        if key not in known:
            close = difflib.get_close_matches(str(key), list(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f"; known: {', '.join(known)}"
            raise MapError(f"{where}: unknown field dimension {key!r}{hint}")
    for key, value in d.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MapError(f"{where}: {key} must be a number of metres, got {value!r}")
    if not isinstance(model_name, str) or not model_name:
        raise MapError(f"{where}: name must be a non-empty string, got {model_name!r}")
    return dataclasses.replace(FIELDS[base_name], name=model_name, **{k: float(v) for k, v in d.items()})


def load_field(path: str | PathLike[str]) -> FieldModel:
    """Read a field model from a TOML or JSON file of dimensions in metres.

    Examples of a file (``field.toml``; keys as :func:`field_parameters` lists them, every one
    optional, starting from ``base``)::

        name = "lab"
        base = "spl"
        length = 7.5
        width = 5.0
        border = 0.4

    Raises
    ------
    MapError
        When the file cannot be read or parsed, or its dimensions are not a valid field.
    """
    p = Path(path)
    text = read_text(p, what="field", max_chars=_MAX_FILE_CHARS, error=MapError)
    data = parse_table(text, json_format=p.suffix.lower() == ".json", what=f"field file {p}", error=MapError)
    return field_from_mapping(data, name=p.stem, where=f"field file {p}")


def field_model(spec: str | PathLike[str] | FieldModel | Mapping[str, Any]) -> FieldModel:
    """The field model ``spec`` names: a built-in name, a ``.toml``/``.json`` file, a mapping of
    dimensions or a :class:`FieldModel` (returned as it is).

    Raises
    ------
    MapError
        For an unknown name (the message lists the known ones) or a bad file or mapping.
    """
    if isinstance(spec, FieldModel):
        return spec
    if isinstance(spec, Mapping):
        return field_from_mapping(spec)
    if isinstance(spec, str) and spec in FIELDS:
        return FIELDS[spec]
    if isinstance(spec, (str, PathLike)):
        p = Path(spec)
        if p.suffix.lower() in (".toml", ".json") or p.is_file():
            return load_field(p)
    raise MapError(f"unknown field {str(spec)!r}; known fields: {', '.join(sorted(FIELDS))} "
                   "(or a field.toml / field.json file)")
