"""The plugin registry: a pluggy manager built on demand (no import-time global)."""

from __future__ import annotations

import importlib.metadata as md
from dataclasses import dataclass, field
from typing import Any, Iterable

import pluggy

from ..errors import PluginError
from . import builtin
from .hookspec import ENTRY_POINT_GROUP, PROJECT, MapmatchSpecs
from .types import MapPlugin, OptimiserPlugin

__all__ = ["PluginRegistry", "make_registry", "LoadFailure"]


@dataclass(frozen=True)
class LoadFailure:
    """A plugin that could not be loaded: its entry-point name and the reason."""

    name: str
    error: str


@dataclass
class PluginRegistry:
    """Map plugins and optimisers gathered from registered pluggy plugins."""

    manager: pluggy.PluginManager
    failures: list[LoadFailure] = field(default_factory=list)
    distributions: dict[str, str] = field(default_factory=dict)

    def maps(self) -> dict[str, MapPlugin]:
        """Every map plugin by name."""
        return _by_name(self.manager.hook.mapmatch_maps(), "map plugin")

    def optimisers(self) -> dict[str, OptimiserPlugin]:
        """Every optimiser by name."""
        return _by_name(self.manager.hook.mapmatch_optimisers(), "optimiser")

    def map(self, name: str) -> MapPlugin:
        """The named map plugin.

        Raises
        ------
        PluginError
            For an unknown name; the message lists the installed ones (and failed loads).
        """
        return _lookup(self.maps(), name, "plugin", self.failures)

    def optimiser(self, name: str, **options: Any) -> Any:
        """Build the named optimiser with options (raises :class:`PluginError` if unknown)."""
        plug = _lookup(self.optimisers(), name, "optimiser", [])
        try:
            return plug.factory(**options)
        except TypeError as exc:
            raise PluginError(f"optimiser '{name}' rejected its options: {exc}") from None


def make_registry(*, entry_points: bool = True, plugins: Iterable[Any] = ()) -> PluginRegistry:
    """Build a registry: the built-in optimisers, installed entry points and ``plugins``.

    Parameters
    ----------
    entry_points : bool, keyword-only
        Load the distributions registered under the ``mapmatch.plugins`` group. A plugin
        that fails to import is skipped and recorded in ``failures``.
    plugins : iterable, keyword-only
        Extra plugin objects or modules to register (tests, notebooks).
    """
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(MapmatchSpecs)
    pm.register(builtin, name="mapmatch.builtin")
    registry = PluginRegistry(pm)
    if entry_points:
        for ep in md.entry_points(group=ENTRY_POINT_GROUP):
            _load(registry, ep)
    for p in plugins:
        pm.register(p)
    return registry


def _load(registry: PluginRegistry, ep: md.EntryPoint) -> None:
    if registry.manager.has_plugin(ep.name):
        return  # the same distribution seen twice on sys.path
    try:
        obj = ep.load()
        registry.manager.register(obj, name=ep.name)
    except Exception as exc:  # noqa: BLE001 - a broken plugin must not take the tool down
        registry.failures.append(LoadFailure(ep.name, f"{type(exc).__name__}: {exc}"))
        return
    dist = getattr(ep, "dist", None)
    if dist is not None:
        registry.distributions[ep.name] = f"{dist.metadata['Name']} {dist.version}"


def _by_name(groups: Iterable[Iterable[Any]], what: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for group in groups:
        for item in group or ():
            if item.name in out:
                raise PluginError(f"two plugins provide the {what} '{item.name}'")
            out[item.name] = item
    return dict(sorted(out.items()))


def _lookup(items: dict[str, Any], name: str, what: str, failures: list[LoadFailure]) -> Any:
    if name in items:
        return items[name]
    known = ", ".join(items) or "none installed"
    msg = f"unknown {what} '{name}'; valid: {known}"
    broken = [f.name for f in failures if f.name == name]
    if broken:
        msg += f" ('{name}' is installed but failed to load: see 'mapmatch plugins')"
    raise PluginError(msg)
