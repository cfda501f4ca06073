"""Discovery: the built-ins whose modules exist, a clear error for an unknown name, and a real
plug-in package found through its entry point and passing the conformance suite."""

from __future__ import annotations

import importlib.util
import json
from importlib.metadata import EntryPoint

import pytest
from plugin_support import PLUGIN_NAME, run_with_plugin

import estimators
from estimators import registry
from estimators.ekf import EKFSLAM


def test_available_lists_the_builtins_whose_modules_exist_in_their_fixed_order():
    present = [n for n, t in registry.BUILTINS.items() if importlib.util.find_spec(t.split(":")[0])]
    assert "ekf" in present
    listed = estimators.available()
    assert listed[: len(present)] == present
    assert not set(registry.BUILTINS).difference(present) & set(listed)


def test_create_builds_a_fresh_instance_with_params():
    a, b = estimators.create("ekf"), estimators.create("ekf", initial_capacity=2)
    assert isinstance(a, EKFSLAM) and isinstance(b, EKFSLAM) and a is not b
    assert isinstance(a, estimators.Estimator)
    with pytest.raises(ValueError, match="initial_capacity"):  # the params reach the class
        estimators.create("ekf", initial_capacity=0)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(estimators.UnknownEstimatorError) as info:
        estimators.create("nope")
    message = str(info.value)
    assert "'nope'" in message
    for name in estimators.available():
        assert name in message
    assert isinstance(info.value, KeyError)


def test_a_plugin_that_fails_to_load_names_itself(monkeypatch):
    broken = EntryPoint(name="broken-demo", value="no_such_module_xyz:Thing", group=registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points", lambda group: [broken] if group == registry.ENTRY_POINT_GROUP else [])
    assert estimators.available()[-1] == "broken-demo"
    with pytest.raises(ImportError, match=r"plug-in 'broken-demo' \(no_such_module_xyz:Thing\) failed to load"):
        estimators.create("broken-demo")


PROBE = f"""
import json
import estimators
from estimators.testing import check_estimator
est = estimators.create({PLUGIN_NAME!r})
check_estimator({PLUGIN_NAME!r})
print(json.dumps({{"available": estimators.available(), "class": type(est).__name__}}))
"""


def test_an_installed_plugin_is_listed_and_passes_check_estimator(plugin_site):
    done = run_with_plugin(plugin_site, "-c", PROBE)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["class"] == "DeadReckoning"
    builtins = [n for n in result["available"] if n in registry.BUILTINS]
    assert result["available"] == builtins + [PLUGIN_NAME]


def test_without_the_plugin_installed_it_is_not_listed():
    assert PLUGIN_NAME not in estimators.available()
