"""The pluggy registry: entry points, broken plugins, unknown names, third-party optimisers."""

from __future__ import annotations

import importlib.metadata as md
import json

import numpy as np
import pytest

from mapmatch import Locator
from mapmatch.cli import main
from mapmatch.errors import PluginError
from mapmatch.search import OptimiseResult
from mapmatch.plugins import OptimiserPlugin, hookimpl, make_registry
from mapmatch.plugins import manager as manager_mod


def test_installed_plugins_are_found():
    reg = make_registry()
    assert "soccer_field" in reg.maps()
    assert {"pso", "exhaustive"} <= set(reg.optimisers())
    assert reg.failures == []


def test_registry_without_entry_points_has_only_builtins():
    reg = make_registry(entry_points=False)
    assert reg.maps() == {}
    assert set(reg.optimisers()) == {"pso", "exhaustive"}


def test_broken_plugin_is_skipped_and_reported(monkeypatch, capsys):
    real = md.entry_points(group="mapmatch.plugins")
    broken = md.EntryPoint(name="broken", value="mapmatch_no_such_module_xyz", group="mapmatch.plugins")
    monkeypatch.setattr(manager_mod.md, "entry_points", lambda group: [*real, broken])
    reg = make_registry()
    assert "soccer_field" in reg.maps()
    assert [f.name for f in reg.failures] == ["broken"]
    assert "ModuleNotFoundError" in reg.failures[0].error
    with pytest.raises(PluginError, match="failed to load"):
        reg.map("broken")
    assert main(["plugins", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "broken" in out["failed"] and "soccer_field" in out["maps"]


def test_unknown_plugin_lists_valid_ones():
    with pytest.raises(PluginError, match=r"unknown plugin 'nope'; valid: .*soccer_field"):
        make_registry().map("nope")


def test_unknown_optimiser_lists_valid_ones():
    with pytest.raises(PluginError, match=r"unknown optimiser 'annealing'; valid: exhaustive, pso"):
        Locator("soccer_field", optimiser="annealing")


def test_unknown_preset_and_option():
    with pytest.raises(PluginError, match="unknown preset 'fast'"):
        Locator("soccer_field", preset="fast")
    with pytest.raises(PluginError, match="has no option"):
        Locator("soccer_field", colour="blue")


class _RandomSearch:
    """A third-party optimiser: uniform random sampling."""

    name = "random"

    def __init__(self, samples: int = 500):
        self.samples = samples

    def maximise(self, f, bounds, *, rng=None, steps=None, record=False):
        gen = np.random.default_rng(rng)
        X = bounds[:, 0] + gen.random((self.samples, len(bounds))) * (bounds[:, 1] - bounds[:, 0])
        v = f(X)
        k = int(np.argmax(v))
        return OptimiseResult(X[k], float(v[k]), len(X))


class _Plugin:
    @hookimpl
    def mapmatch_optimisers(self):
        yield OptimiserPlugin("random", "uniform random search", _RandomSearch)


def test_third_party_optimiser_plugs_in():
    reg = make_registry(plugins=[_Plugin()])
    assert "random" in reg.optimisers()
    loc = Locator("soccer_field", optimiser="random", registry=reg)
    assert loc.matcher.optimiser.name == "random"


def test_duplicate_names_are_an_error():
    class Dup:
        @hookimpl
        def mapmatch_optimisers(self):
            yield OptimiserPlugin("pso", "another pso", _RandomSearch)

    with pytest.raises(PluginError, match="two plugins provide the optimiser 'pso'"):
        make_registry(plugins=[Dup()]).optimisers()


def test_registries_are_independent():
    a = make_registry(plugins=[_Plugin()])
    b = make_registry()
    assert "random" in a.optimisers() and "random" not in b.optimisers()
