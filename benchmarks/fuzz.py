"""Run the bounded fuzz campaign of ``tests/integration/test_fuzz.py`` and print its counts.

Usage::

    python benchmarks/fuzz.py [--examples 10000] [--seed 0] [--known]

``--known`` also feeds the inputs of the core bugs already reported (they then fail).
Exit status 1 when any property failed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=10_000, help="total examples (default 10 000)")
    ap.add_argument("--seed", type=int, default=0, help="hypothesis seed (default 0)")
    ap.add_argument("--known", action="store_true", help="include the inputs of known, reported core bugs")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if args.known:
        os.environ["MAPMATCH_FUZZ_KNOWN"] = "1"
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    warnings.simplefilter("ignore", RuntimeWarning)  # numpy's on NaN maps; errors are what count
    from tests.integration.test_fuzz import fuzz_campaign

    t0 = time.perf_counter()
    res = fuzz_campaign(args.examples, seed=args.seed)
    secs = time.perf_counter() - t0
    total = sum(r["examples"] for r in res.values())
    failed = [k for k, r in res.items() if r["failure"]]
    if args.json:
        print(json.dumps({"examples": total, "failures": len(failed), "seconds": round(secs, 1),
                          "properties": res}))
    else:
        for name, r in res.items():
            status = "FAIL " + r["failure"] if r["failure"] else "ok"
            print(f"{name:<12} {r['examples']:>6} / {r['planned']:<6} {status}")
        print(f"total: {total} examples, {len(failed)} failing properties, {secs:.0f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
