"""A progress bar for long runs: tqdm on a terminal (when installed), silent otherwise."""

from __future__ import annotations

import sys
from typing import Any, Iterable, Iterator, TypeVar

__all__ = ["progress"]

T = TypeVar("T")


def progress(items: Iterable[T], *, total: int | None = None, desc: str = "", enabled: bool | None = None,
             stream: Any = None) -> Iterator[T]:
    """Iterate over ``items`` with a tqdm bar on ``stream`` (stderr) when it is a terminal.

    Parameters
    ----------
    items : iterable
        What to iterate over (passed through unchanged).
    total : int, optional, keyword-only
        Number of items (for iterables without ``len``).
    desc : str, keyword-only
        Label in front of the bar.
    enabled : bool, optional, keyword-only
        Force the bar on or off; by default it is on only when ``stream`` is a TTY, so
        logs and pipes get no carriage-return noise.
    stream : file-like, optional, keyword-only
        Where the bar goes (default ``sys.stderr``).

    Yields
    ------
    The items of ``items``.
    """
    out = sys.stderr if stream is None else stream
    on = bool(getattr(out, "isatty", lambda: False)()) if enabled is None else bool(enabled)
    if not on:
        yield from items
        return
    try:
        from tqdm import tqdm  # only a terminal run pays for the import
    except ImportError:  # the bench extra is not installed: no bar
        yield from items
        return

    with tqdm(items, total=total, desc=desc, file=out, dynamic_ncols=True, smoothing=0.05) as bar:
        yield from bar
