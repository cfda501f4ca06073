"""`vslam-bench list`: the estimators (plug-ins marked, with how to run them) and the data sets."""

from __future__ import annotations

import argparse

from bench.cli.options import PLUGINS_WHEN
from bench.data import DATASETS
from estimators import registry


def configure(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    plugins = registry.plugins()
    print("estimators:")
    for name in registry.available():
        print(f"  {name}" + ("  (plug-in)" if name in plugins else ""))
    if plugins:
        print(f"  {PLUGINS_WHEN}")
    print("data sets:")
    width = max(map(len, DATASETS))
    for spec, description in DATASETS.items():
        print(f"  {spec:<{width}}  {description}")
    return 0
