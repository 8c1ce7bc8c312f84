"""Argument parsing for plugin benches: bad arguments give one line and exit status 2."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import NoReturn, Sequence

__all__ = ["BenchArgumentParser", "BenchUsageError", "finite_float", "positive_float", "non_negative_int", "output_dir",
           "parse_or_exit_code", "positive_int"]


class BenchUsageError(Exception):
    """Bad bench arguments; the message is the one line to print."""


class BenchArgumentParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` that raises :class:`BenchUsageError` instead of
    printing the usage block and exiting (``--help`` still prints and exits 0)."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse's hook
        raise BenchUsageError(f"{self.prog}: error: {message}")


def positive_int(text: str) -> int:
    """An integer ≥ 1 (argparse ``type``)."""
    v = _int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return v


def non_negative_int(text: str) -> int:
    """An integer ≥ 0 (argparse ``type``): counts and seeds."""
    v = _int(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0 (argparse ``type``): lengths and σ's."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return v


def finite_float(text: str) -> float:
    """A finite number (argparse ``type``)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return v


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def output_dir(text: str) -> Path:
    """``--out DIR``: a folder that exists or can be made (argparse ``type``).

    Raises
    ------
    argparse.ArgumentTypeError
        When the path or one of its parents is a file.
    """
    p = Path(text)
    for q in (p, *p.parents):
        if q.exists() and not q.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} is not a folder ({q} is a file)")
    return p


def parse_or_exit_code(parser: argparse.ArgumentParser, argv: Sequence[str]) -> argparse.Namespace | int:
    """Parse ``argv``; on bad arguments print one line to stderr and return 2 (``--help``: 0).

    Returns
    -------
    argparse.Namespace or int
        The parsed arguments, or the exit status to return.
    """
    import sys

    try:
        return parser.parse_args(list(argv))
    except BenchUsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help / --version
        return int(exc.code or 0)
