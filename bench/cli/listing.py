"""`vslam-bench list`: the estimators (plug-ins marked, with how to run them, each with the keys a
configuration of it may set) and the data sets."""

from __future__ import annotations

import argparse

from bench.cli.options import PLUGINS_WHEN
from bench.data import DATASETS
from estimators import registry
from estimators.configuration import keywords


def configure(parser: argparse.ArgumentParser) -> None:
    pass


def _keys(name: str) -> str:
    """The constructor keywords a configuration of `name` may set, or why they cannot be read."""
    try:
        return ", ".join(keywords(registry.factory(name))) or "(none)"
    except ImportError as exc:  # a broken plug-in is listed with its reason
        return f"(cannot load: {exc})"


def run(args: argparse.Namespace) -> int:
    plugins = registry.plugins()
    print("estimators:")
    for name in registry.available():
        marks = "  (plug-in)" if name in plugins else "  (runs when named)" if name in registry.WHEN_NAMED else ""
        print(f"  {name}{marks}  keys: {_keys(name)}")
    if plugins:
        print(f"  {PLUGINS_WHEN}")
    print("  a configuration runs one with some keys set: NAME[KEY=VALUE,...], e.g. 'isam2[relinearize_skip=1]'")
    print("data sets:")
    width = max(map(len, DATASETS))
    for spec, description in DATASETS.items():
        print(f"  {spec:<{width}}  {description}")
    return 0
