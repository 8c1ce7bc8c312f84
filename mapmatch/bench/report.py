"""Report files: Markdown tables and a JSON summary written side by side into one folder."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["md_table", "fmt", "jsonable", "write_report"]


def fmt(v: Any, digits: int = 2) -> str:
    """A table cell: floats with ``digits`` decimals, NaN/None as "n/a", the rest as str."""
    if v is None:
        return "n/a"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "n/a" if not math.isfinite(float(v)) else f"{float(v):.{digits}f}"
    return str(v)


def md_table(headers: Sequence[str], rows: Sequence[Sequence[Any]], *, digits: int = 2) -> str:
    """A GitHub-flavoured Markdown table.

    Parameters
    ----------
    headers : sequence of str
        Column titles.
    rows : sequence of sequence
        Cells; non-strings go through :func:`fmt`.
    digits : int, keyword-only
        Decimals of float cells.

    Returns
    -------
    str
        The table, one line per row, without a trailing newline.
    """
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(" --- " for _ in headers) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(c if isinstance(c, str) else fmt(c, digits) for c in r) + " |")
    return "\n".join(lines)


def jsonable(v: Any) -> Any:
    """``v`` with numpy scalars/arrays turned into Python ones and NaN/inf into None (strict JSON)."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return v


def write_report(out: str | Path, *, markdown: str, data: dict[str, Any], name: str = "report") -> dict[str, Path]:
    """Write ``<name>.md`` and ``<name>.json`` into ``out`` (created if needed).

    Returns
    -------
    dict of str to Path
        ``{"markdown": path, "json": path}``.
    """
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    md, js = d / f"{name}.md", d / f"{name}.json"
    md.write_text(markdown.rstrip() + "\n", encoding="utf-8")
    js.write_text(json.dumps(jsonable(data), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return {"markdown": md, "json": js}
