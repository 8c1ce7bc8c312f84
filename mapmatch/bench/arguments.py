"""Argument parsing for plugin benches: bad arguments give one line and exit status 2."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NoReturn, Sequence

__all__ = ["BenchArgumentParser", "BenchUsageError", "output_dir", "parse_or_exit_code"]


class BenchUsageError(Exception):
    """Bad bench arguments; the message is the one line to print."""


class BenchArgumentParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` that raises :class:`BenchUsageError` instead of
    printing the usage block and exiting (``--help`` still prints and exits 0)."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse's hook
        raise BenchUsageError(f"{self.prog}: error: {message}")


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
