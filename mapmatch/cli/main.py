"""The ``mapmatch`` command line: ``locate``, ``batch``, ``render``, ``plugins``, ``bench``.

Results go to stdout, messages to stderr; a bad input ends with a one-line error and
exit status 2, never a traceback. A stream in which frames failed exits 1 (unless
``--allow-failures``). Each command lives in its own module: :mod:`.locate` (one frame, and
the options of streams), :mod:`.stream` (``--images``, ``--bag``, the outputs),
:mod:`.batch` (Dask), :mod:`.tools` (render, plugins, bench).
"""

from __future__ import annotations

import argparse
import os
import warnings
import sys
from typing import Any, NoReturn, Sequence

from .. import __version__
from ..errors import MapmatchError
from . import batch, locate, tools
from .common import parse_key_values

__all__ = ["main", "build_parser", "parse_key_values"]


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2), not a usage block."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse's hook
        self.exit(2, f"mapmatch: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``mapmatch`` command."""
    ap = OneLineParser(prog="mapmatch", description="Find where a camera is by matching its view to a map.")
    ap.add_argument("--version", action="version", version=f"mapmatch {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    locate.add_parser(sub)
    batch.add_parser(sub)
    tools.add_parsers(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``mapmatch`` command; returns the exit status."""
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if args.command == "bench":
        args.func = lambda a: tools.cmd_bench(a, rest)
    elif rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    with warnings.catch_warnings():
        # a command's warnings are one line each, shown once (the library's stay Python's)
        warnings.simplefilter("once")
        warnings.showwarning = _one_line_warning
        return _run(args)


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                      file: Any = None, line: str | None = None) -> None:
    text = str(message)
    print(text if text.startswith("mapmatch:") else f"mapmatch: warning: {text}", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    try:
        return int(args.func(args) or 0)
    except MapmatchError as exc:
        print(f"mapmatch: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except OSError as exc:  # a file the user named cannot be read or written
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"mapmatch: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mapmatch: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line for the user, the traceback on request
        if os.environ.get("MAPMATCH_DEBUG"):
            raise
        print(f"mapmatch: internal error: {type(exc).__name__}: {exc} (please report it; MAPMATCH_DEBUG=1 "
              "shows the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
