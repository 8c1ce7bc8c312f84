"""Option files as users write them: read with a size bound, a TOML or JSON table parsed,
each failure a one-line error."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..errors import MapmatchError

__all__ = ["parse_table", "read_text"]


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


def read_text(path: str | Path, *, what: str, max_chars: int, error: type[MapmatchError] = MapmatchError) -> str:
    """A small text file's contents, reading no more than ``max_chars + 1`` characters.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str, keyword-only
        What the file is, as errors name it (``"field"`` gives "field file not found: …").
    max_chars : int, keyword-only
        A longer file is refused (before more of it is read).
    error : type, keyword-only
        The :class:`~mapmatch.errors.MapmatchError` subclass raised.

    Raises
    ------
    MapmatchError
        ``error`` when the file is missing, unreadable, not UTF-8 or too long.
    """
    p = Path(path)
    try:
        with p.open(encoding="utf-8") as f:
            text = f.read(max_chars + 1)
    except FileNotFoundError:
        raise error(f"{what} file not found: {p}") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise error(f"cannot read {what} file {p}: {exc}") from None
    if len(text) > max_chars:
        raise error(f"{what} file {p} is longer than {max_chars} characters")
    return text
