"""mapmatch's plugin system (pluggy): hook specifications, plugin records and the manager.

A plugin is a module or object with ``@hookimpl`` functions, published by a
distribution through the entry-point group ``mapmatch.plugins``.
"""

from .hookspec import PROJECT, hookimpl, hookspec
from .manager import PluginRegistry, make_registry
from .types import ImagePrior, MapPlugin, OptimiserPlugin, SampleFrame

__all__ = [
    "PROJECT", "hookimpl", "hookspec", "PluginRegistry", "make_registry",
    "ImagePrior", "MapPlugin", "OptimiserPlugin", "SampleFrame",
]
