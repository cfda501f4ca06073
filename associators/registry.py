"""Names -> associators: the built-ins plus plug-ins found through entry points.

A third-party package declares, in its pyproject.toml,

    [project.entry-points."vslam_bench.associators"]
    my-associator = "my_package.module:associate"

where `associate(predicted, detected) -> Association` (`associators.problem`); `available()`
lists it after the built-ins and `get("my-associator")` returns it. `associators.testing.
check_associator` is the conformance suite it runs in its own tests.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points

from associators.problem import Association, Detected, Predicted

ENTRY_POINT_GROUP = "vslam_bench.associators"
BUILTINS: dict[str, str] = {"nn": "associators.nearest:nearest_neighbour", "jcbb": "associators.jcbb:jcbb"}
Associator = Callable[[Predicted, Detected], Association]


class UnknownAssociatorError(KeyError):
    """Raised for a name that is neither built in nor installed as a plug-in."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


def _plugins() -> dict[str, object]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name not in BUILTINS}


def available() -> list[str]:
    """Built-in names first, then installed plug-ins sorted by name (a plug-in named like a
    built-in is not one: the built-in wins)."""
    return list(BUILTINS) + sorted(_plugins())


def _unknown(name: str) -> UnknownAssociatorError:
    return UnknownAssociatorError(f"unknown associator {name!r}; known: {', '.join(available())}")


def target(name: str) -> str:
    """Where `name` is defined, as "module:attribute" (a built-in's or a plug-in's entry point)."""
    if name in BUILTINS:
        return BUILTINS[name]
    plugin = _plugins().get(name)
    if plugin is None:
        raise _unknown(name)
    return plugin.value


def get(name: str) -> Associator:
    """The associator registered under `name`."""
    if name in BUILTINS:
        module, _, attr = BUILTINS[name].partition(":")
        return getattr(importlib.import_module(module), attr)
    plugin = _plugins().get(name)
    if plugin is None:
        raise _unknown(name)
    return plugin.load()
