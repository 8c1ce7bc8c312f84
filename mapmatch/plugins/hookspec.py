"""Hook specifications: what a mapmatch plugin may provide."""

from __future__ import annotations

from collections.abc import Iterable

import pluggy

from .types import MapPlugin, OptimiserPlugin

PROJECT = "mapmatch"
ENTRY_POINT_GROUP = "mapmatch.plugins"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


class MapmatchSpecs:
    """The hooks a plugin implements (any subset)."""

    @hookspec
    def mapmatch_maps(self) -> Iterable[MapPlugin]:
        """Map plugins (e.g. ``soccer_field``, ``aerial``) this plugin provides.

        Example::

            @mapmatch.plugins.hookimpl
            def mapmatch_maps():
                yield MapPlugin(name="floorplan", summary="...", matcher=build_matcher)
        """

    @hookspec
    def mapmatch_optimisers(self) -> Iterable[OptimiserPlugin]:
        """Optimisers (e.g. ``pso``, ``exhaustive``) this plugin provides."""
