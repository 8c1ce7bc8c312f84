"""Write docs/api.md, the API reference, from the numpydoc docstrings of the public modules.

Run ``python docs/gen_api.py``; ``tests/test_docs.py`` fails when docs/api.md is stale.
"""

from __future__ import annotations

import importlib
import inspect
import sys
from pathlib import Path

MODULES = [
    "mapmatch", "mapmatch.locator", "mapmatch.result", "mapmatch.contracts", "mapmatch.errors", "mapmatch.geometry",
    "mapmatch.grid", "mapmatch.imageio", "mapmatch.sensors", "mapmatch.features", "mapmatch.heading",
    "mapmatch.levelling", "mapmatch.fitness", "mapmatch.search", "mapmatch.polish", "mapmatch.uncertainty",
    "mapmatch.matcher", "mapmatch.tracking", "mapmatch.tracking.kalman", "mapmatch.plugins", "mapmatch.params", "mapmatch.cache", "mapmatch.testing",
    "mapmatch.io.frames", "mapmatch.io.stream", "mapmatch.io.records", "mapmatch.io.schema",
    "mapmatch.io.poses", "mapmatch.io.conventions", "mapmatch.io.rosmsg", "mapmatch.io.ros", "mapmatch.io.mavlink", "mapmatch.io.batch",
    "mapmatch.io.batch_output",
    "mapmatch.io.extras",
]


def _doc(obj: object) -> str:
    return inspect.cleandoc(obj.__doc__ or "(no docstring)")


def _signature(obj: object) -> str:
    try:
        return str(inspect.signature(obj))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return ""


def module_section(name: str) -> list[str]:
    mod = importlib.import_module(name)
    out = [f"## `{name}`", "", _doc(mod), ""]
    for attr in getattr(mod, "__all__", []):
        obj = getattr(mod, attr)
        home = getattr(obj, "__module__", name) or name
        if name != "mapmatch" and home != name and not home.startswith(name + "."):
            continue  # documented where it is defined
        if name == "mapmatch":
            out.append(f"- `{attr}` (from `{getattr(obj, '__module__', name)}`)")
            continue
        if inspect.ismodule(obj):  # a submodule exported by name: its own section, if listed
            out += [f"### module `{obj.__name__}`", "", _doc(obj).split("\n\n")[0], ""]
            continue
        kind = "class" if inspect.isclass(obj) else "function" if callable(obj) else "value"
        if kind == "value":  # a constant: its value, not its type's docstring
            out += [f"### value `{attr} = {obj!r}`", ""]
            continue
        out += [f"### {kind} `{attr}{_signature(obj)}`", "", _doc(obj), ""]
        if inspect.isclass(obj):
            for meth, fn in inspect.getmembers(obj, inspect.isfunction):
                if not meth.startswith("_") and fn.__qualname__.startswith(obj.__name__ + "."):
                    out += [f"#### `{attr}.{meth}{_signature(fn)}`", "", _doc(fn), ""]
    return out + [""]


def render() -> str:
    lines = ["# API reference", "", "Generated from the numpydoc docstrings by `docs/gen_api.py`; do not edit.", ""]
    for m in MODULES:
        lines += module_section(m)
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    Path(__file__).with_name("api.md").write_text(render(), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
