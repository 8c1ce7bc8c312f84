"""Declared parameters: every tunable number with its type, unit, range and meaning.

A settings dataclass declares each field with :func:`param`; :func:`validate` checks a whole
instance against those declarations (one validator, one message format), and
:func:`describe` lists them for documentation and ``--help`` texts. Modelled on how
Bit-Bots' localisation declares its parameters: type, bounds and a description each.

Examples
--------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Search:
...     radius_m: float = param(4.5, float, "m", low=0, low_open=True, doc="reach of the view")
...     rounds: int = param(10, int, low=1, doc="iterations")
...     def __post_init__(self): validate(self)
>>> Search(radius_m=2.0).radius_m
2.0
>>> Search(rounds=0)
Traceback (most recent call last):
...
mapmatch.errors.MapmatchError: Search.rounds must be an integer ≥ 1, got 0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import MapmatchError

__all__ = ["Param", "param", "validate", "check_value", "describe", "fields_of", "checked_rng"]


@dataclass(frozen=True)
class Param:
    """The declaration of one parameter.

    Attributes
    ----------
    kind : type
        ``float``, ``int``, ``bool``, ``str`` or ``tuple`` (a fixed-length tuple of numbers).
    unit : str
        Unit of the value (``"m"``, ``"deg"``, ``"s"``, ``""`` for none).
    low, high : float or None
        Bounds of a number (or of every entry of a tuple); None: unbounded.
    low_open, high_open : bool
        Whether the bound itself is excluded.
    choices : tuple or None
        The allowed values of a string.
    nullable : bool
        Whether None is allowed (it then means what ``doc`` says).
    length : int or None
        Entries of a tuple (None: any number, at least one).
    item : type
        ``float`` or ``int``: what each entry of a tuple is.
    finite : bool
        Whether infinity is refused (NaN always is).
    doc : str
        One line: what the parameter does.
    """

    kind: type
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] | None = None
    nullable: bool = False
    length: int | None = None
    doc: str = ""
    item: type = float
    finite: bool = True

    def expected(self) -> str:
        """What a valid value is, in words (``"a number of m > 0"``)."""
        if self.kind is bool:
            what = "True or False"
        elif self.kind is str:
            what = "one of " + ", ".join(repr(c) for c in self.choices or ())
        else:
            noun = "an integer" if self.kind is int else "a number"
            if self.kind is tuple:
                entries = "integers" if self.item is int else "numbers"
                noun = f"{self.length} {entries}" if self.length else entries
            unit = f" of {self.unit}" if self.unit and self.unit not in ("fraction",) else ""
            what = noun + unit + self._range()
        return what + (" or None" if self.nullable else "")

    def _range(self) -> str:
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            return f" in {'(' if self.low_open else '['}{_num(lo)}, {_num(hi)}{')' if self.high_open else ']'}"
        if lo is not None:
            return f" {'>' if self.low_open else '≥'} {_num(lo)}"
        if hi is not None:
            return f" {'<' if self.high_open else '≤'} {_num(hi)}"
        return " (finite)" if self.kind is float and self.finite else ""

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` satisfies the declaration."""
        if value is None:
            return self.nullable
        if self.kind is bool:
            return isinstance(value, bool)
        if self.kind is str:
            return isinstance(value, str) and (self.choices is None or value in self.choices)
        if self.kind is tuple:
            try:
                items = tuple(value)
            except TypeError:
                return False
            if len(items) != self.length if self.length is not None else not items:
                return False
            return all(self._number_ok(v, self.item) for v in items)
        return self._number_ok(value, self.kind)

    def _number_ok(self, v: Any, kind: type) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float)) and not _is_numpy_number(v):
            return False
        try:
            x = float(v)
        except OverflowError:  # an integer beyond any float: outside every range
            return False
        if kind is int and not x.is_integer():
            return False
        if math.isnan(x) or (self.finite and math.isinf(x)):
            return False
        if self.low is not None and (x < self.low or (self.low_open and x == self.low)):
            return False
        if self.high is not None and (x > self.high or (self.high_open and x == self.high)):
            return False
        return True


def _is_numpy_number(v: Any) -> bool:
    kind = getattr(getattr(v, "dtype", None), "kind", None)
    return kind in ("i", "u", "f") and getattr(v, "ndim", 1) == 0


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def param(default: Any, kind: type, unit: str = "", *, low: float | None = None, high: float | None = None,
          low_open: bool = False, high_open: bool = False, choices: tuple[Any, ...] | None = None,
          nullable: bool = False, length: int | None = None, item: type = float, finite: bool = True,
          doc: str = "") -> Any:
    """A dataclass field declared with its :class:`Param` (default, type, unit, range, meaning)."""
    spec = Param(kind, unit, low, high, low_open, high_open, choices, nullable, length, doc, item, finite)
    return field(default=default, metadata={"param": spec})


def check_value(owner: str, name: str, value: Any, spec: Param) -> None:
    """Raise :class:`MapmatchError` naming ``owner.name`` unless ``value`` fits ``spec``."""
    if not spec.accepts(value):
        raise MapmatchError(f"{owner}.{name} must be {spec.expected()}, got {value!r}")


def fields_of(cls_or_obj: Any) -> dict[str, Param]:
    """The declared parameters of a settings dataclass, by name."""
    return {f.name: f.metadata["param"] for f in dataclasses.fields(cls_or_obj) if "param" in f.metadata}


def validate(obj: Any) -> None:
    """Check every declared field of the dataclass instance ``obj``.

    Raises
    ------
    MapmatchError
        For the first field whose value does not fit its declaration.
    """
    owner = type(obj).__name__
    for name, spec in fields_of(obj).items():
        check_value(owner, name, getattr(obj, name), spec)


def describe(cls_or_obj: Any) -> list[dict[str, Any]]:
    """Every declared parameter as ``{name, default, type, unit, range, doc}`` (for docs and help)."""
    out = []
    for f in dataclasses.fields(cls_or_obj):
        spec = f.metadata.get("param")
        if spec is None:
            continue
        out.append({"name": f.name, "default": f.default, "type": spec.kind.__name__, "unit": spec.unit,
                    "valid": spec.expected(), "doc": spec.doc})
    return out


def checked_rng(rng: Any) -> Any:
    """``rng`` unchanged when ``numpy.random.default_rng`` accepts it (None, a non-negative
    integer or sequence of them, a SeedSequence, BitGenerator or Generator).

    Raises
    ------
    MapmatchError
        Otherwise (a string, a negative seed, a float, ...).
    """
    if isinstance(rng, bool) or isinstance(rng, (str, bytes, float)):
        raise MapmatchError(f"rng must be a non-negative integer seed, a sequence of them or a numpy Generator, "
                            f"got {rng!r}")
    try:
        np.random.default_rng(rng)
    except (TypeError, ValueError, OverflowError):
        raise MapmatchError(f"rng must be a non-negative integer seed, a sequence of them or a numpy Generator, "
                            f"got {rng!r}") from None
    return rng
