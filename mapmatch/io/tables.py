"""Option files as users write them: a TOML or JSON table, parsed with a one-line error."""

from __future__ import annotations

import json
from typing import Any

from ..errors import MapmatchError

__all__ = ["parse_table"]


def parse_table(text: str, *, json_format: bool, what: str, error: type[MapmatchError] = MapmatchError) -> Any:
    """The value a TOML or JSON file's ``text`` holds.

    Parameters
    ----------
    text : str
        The file's contents.
    json_format : bool, keyword-only
        JSON (a ``.json`` file) rather than TOML.
    what : str, keyword-only
        The file as the error names it, e.g. ``"field file f.toml"``.
    error : type, keyword-only
        The :class:`~mapmatch.errors.MapmatchError` subclass raised.

    Returns
    -------
    Any
        TOML always gives a table (dict); JSON any value, which the caller checks.

    Raises
    ------
    MapmatchError
        ``error`` when the text does not parse (nesting too deep included).
    """
    if json_format:
        try:
            return json.loads(text)
        except (ValueError, RecursionError) as exc:
            raise error(f"{what} is not valid JSON: {exc}") from None
    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError is a ValueError
        raise error(f"{what} is not valid TOML: {exc}") from None
