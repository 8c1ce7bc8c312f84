"""The outputs of ``mapmatch batch``: records in input order, each index once, resumable.

JSON lines are appended as chunks arrive (in input order); Parquet goes through a JSON-lines
journal (``OUT.partial.jsonl``) merged into one file at the end, so a killed run leaves
nothing unreadable. :func:`done_indices` is what a rerun skips.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path
from typing import Any, Iterator

from ..errors import MapmatchError
from .extras import require_extra
from .records import json_line

__all__ = ["PARQUET_COLUMNS", "output_kind", "read_output", "done_indices", "OrderedWriter"]

# typed Parquet columns (the whole record is in record_json too)
PARQUET_COLUMNS = (("index", "int64"), ("source", "string"), ("stamp", "float64"), ("frame_id", "string"),
                   ("error", "string"), ("x", "float64"), ("y", "float64"), ("heading_deg", "float64"),
                   ("score", "float64"), ("confidence", "float64"), ("confident", "bool_"), ("evaluations", "int64"),
                   ("lat", "float64"), ("lon", "float64"), ("record_json", "string"))


def output_kind(out: Path) -> str:
    """``"jsonl"`` or ``"parquet"`` by the name's suffix.

    Raises
    ------
    MapmatchError
        For any other suffix.
    """
    suffix = out.suffix.lower()
    if suffix in (".jsonl", ".ndjson", ".json"):
        return "jsonl"
    if suffix in (".parquet", ".pq"):
        return "parquet"
    raise MapmatchError(f"--out {out}: the name must end in .jsonl or .parquet")


def _journal(out: Path) -> Path:
    return out.with_name(out.name + ".partial.jsonl")


def _jsonl_records(path: Path) -> Iterator[dict[str, Any]]:
    if not path.exists():
        return
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by a kill: its frame is done again
            if isinstance(rec, dict) and isinstance(rec.get("index"), int):
                yield rec


def read_output(out: str | Path) -> list[dict[str, Any]]:
    """The records of a batch output (JSON lines or Parquet, with an unfinished run's
    journal), in the order stored."""
    out = Path(out)
    if output_kind(out) == "jsonl":
        return list(_jsonl_records(out))
    recs: list[dict[str, Any]] = []
    if out.exists():
        pq = require_extra("pyarrow.parquet", "batch", "reading Parquet")
        try:
            table = pq.read_table(out, columns=["record_json"])
        except Exception as exc:
            raise MapmatchError(f"cannot read {out}: {exc}") from None
        recs = [json.loads(s) for s in table.column("record_json").to_pylist()]
    return recs + list(_jsonl_records(_journal(out)))


def done_indices(out: str | Path) -> set[int]:
    """Indices of the frames whose record is in the output already (they are skipped)."""
    return {int(r["index"]) for r in read_output(out)}


class OrderedWriter:
    """Appends records in input order (chunks arrive in any order), each index once."""

    def __init__(self, out: Path, done: set[int]) -> None:
        self.out, self.kind = out, output_kind(out)
        self.path = out if self.kind == "jsonl" else _journal(out)
        self.written = set(done)
        self.pending: dict[int, list[dict[str, Any]]] = {}
        self.next = 0
        cut = False
        if self.path.exists() and self.path.stat().st_size:
            with open(self.path, "rb") as fh:
                fh.seek(-1, os.SEEK_END)
                cut = fh.read(1) != b"\n"  # a line cut by a kill: the next record starts on its own line
        self.fh = open(self.path, "a", encoding="utf-8")
        if cut:
            self.fh.write("\n")
        self.count = self.failed = 0

    def add(self, seq: int, records: list[dict[str, Any]] | None) -> None:
        """Chunk ``seq``'s records (None: the chunk was lost); writes what is now in order."""
        self.pending[seq] = records or []
        while self.next in self.pending:
            for rec in self.pending.pop(self.next):
                if rec["index"] in self.written:
                    continue
                self.fh.write(json_line(rec) + "\n")
                self.written.add(rec["index"])
                self.count += 1
                self.failed += "error" in rec
            self.fh.flush()
            self.next += 1

    def finish(self) -> None:
        """Close; Parquet: merge the old file and the journal into one file, in input order;
        JSON lines: sort the file when a resumed run left it out of order."""
        self.fh.close()
        if self.kind == "jsonl":
            recs = list(_jsonl_records(self.out))
            idx = [r["index"] for r in recs]
            if idx != sorted(idx) or len(idx) != len(set(idx)):
                _atomic_jsonl(self.out, _unique_sorted(recs))
            return
        recs = _unique_sorted(read_output(self.out))
        _write_parquet(self.out, recs)
        self.path.unlink(missing_ok=True)


def _unique_sorted(recs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    seen: dict[int, dict[str, Any]] = {}
    for r in recs:
        seen.setdefault(int(r["index"]), r)
    return [seen[i] for i in sorted(seen)]


def _atomic_jsonl(path: Path, recs: list[dict[str, Any]]) -> None:
    tmp = path.with_name(path.name + f".tmp-{uuid.uuid4().hex}")
    with open(tmp, "w", encoding="utf-8") as fh:
        for r in recs:
            fh.write(json_line(r) + "\n")
    os.replace(tmp, path)


def _write_parquet(path: Path, recs: list[dict[str, Any]]) -> None:
    pa = require_extra("pyarrow", "batch", "writing Parquet")
    pq = require_extra("pyarrow.parquet", "batch", "writing Parquet")
    cols: dict[str, list[Any]] = {name: [] for name, _ in PARQUET_COLUMNS}
    for r in recs:
        for name, kind in PARQUET_COLUMNS:
            if name == "record_json":
                cols[name].append(json_line(r))
                continue
            v = r.get(name)
            if kind == "float64" and v is not None:
                v = float(v)
            cols[name].append(v)
    schema = pa.schema([(n, getattr(pa, k)()) for n, k in PARQUET_COLUMNS])
    table = pa.table(cols, schema=schema)
    tmp = path.with_name(path.name + f".tmp-{uuid.uuid4().hex}")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
