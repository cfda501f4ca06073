"""Plug-in associators (issue 14): found through the `vslam_bench.associators` entry points,
listed after the built-ins, usable by name in the association stage; `check_associator` passes
the built-ins and names the check a broken associator fails."""

from __future__ import annotations

from importlib.metadata import EntryPoint

import numpy as np
import pytest

import associators.registry as registry
from associators import Association, jcbb, nearest_neighbour
from associators.problem import NONE
from associators.testing import ConformanceError, check_associator
from bench.core.association import Associating


def reversed_nn(predicted, detected):
    """A plug-in: nearest neighbour, found through an entry point."""
    return nearest_neighbour(predicted, detected)


@pytest.fixture
def installed(monkeypatch):
    """A plug-in 'reversed-nn', and one named like a built-in ('jcbb'), as entry points."""
    points = [EntryPoint("reversed-nn", "test_association_plugins:reversed_nn", registry.ENTRY_POINT_GROUP),
              EntryPoint("jcbb", "test_association_plugins:reversed_nn", registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: [p for p in points if p.group == group])


def test_a_plugin_is_listed_after_the_built_ins_and_found_by_name(installed):
    assert registry.available() == ["nn", "jcbb", "reversed-nn"]
    assert registry.get("reversed-nn") is reversed_nn
    assert registry.get("jcbb") is jcbb  # a plug-in named like a built-in does not replace it
    stage = Associating(object(), "reversed-nn")
    assert stage.associate is reversed_nn
    check_associator("reversed-nn")


def test_an_unknown_name_lists_the_known(installed):
    with pytest.raises(registry.UnknownAssociatorError, match="unknown associator 'x'; known: nn, jcbb, reversed-nn"):
        registry.get("x")


@pytest.mark.parametrize("name", ["nn", "jcbb"])
def test_the_built_ins_conform(name):
    check_associator(name)


def _twice(predicted, detected):
    """Pairs every detection with the first landmark."""
    return Association(tuple(int(predicted.ids[0]) if len(predicted.ids) else NONE for _ in detected.z), 0.0, 0)


def _by_position(predicted, detected):
    """Pairs detection k with landmark k: right only by luck, and dependent on the order."""
    return Association(tuple(int(predicted.ids[k]) if k < len(predicted.ids) else NONE
                             for k in range(len(detected.z))), 0.0, 0)


def _short(predicted, detected):
    return Association((), 0.0, 0)


def _raises(predicted, detected):
    raise RuntimeError("no idea")


@pytest.mark.parametrize("broken, failed", [
    (_twice, "check_output: a landmark paired twice"),
    (_by_position, "check_separated: well-separated landmarks (seed 0)"),
    (_short, "check_output: 0 ids for 5 detections"),
    (_raises, "check_empty: raised RuntimeError: no idea"),
])
def test_a_broken_associator_fails_naming_the_check(broken, failed):
    with pytest.raises(ConformanceError, match=f"associator {broken.__name__} failed") as caught:
        check_associator(broken)
    assert failed in str(caught.value)


def test_an_order_dependent_associator_is_caught():
    def first_come(predicted, detected):
        """Nearest neighbour taking the detections one at a time in their order: greedy per
        detection, not globally, so the order matters when two compete for one landmark."""
        taken, ids = set(), []
        for z in detected.z:
            d = np.hypot(*(predicted.z - z).T)
            free = [j for j in np.argsort(d) if j not in taken and d[j] < 2.0]
            ids.append(int(predicted.ids[free[0]]) if free else NONE)
            taken |= {free[0]} if free else set()
        return Association(tuple(ids), 0.0, 0)

    with pytest.raises(ConformanceError) as caught:
        check_associator(first_come)
    assert "check_order: the answer depends on the detections' order" in str(caught.value)
