"""`vslam-bench list`: the estimators (plug-ins marked) and the data sets."""

from __future__ import annotations

import argparse

import estimators
from bench.data import DATASETS
from estimators.registry import BUILTINS

NAME = "list"
HELP = "list estimators (plug-ins included) and data sets"


def configure(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    print("estimators:")
    for name in estimators.available():
        print(f"  {name}" + ("" if name in BUILTINS else "  (plug-in)"))
    print("data sets:")
    width = max(map(len, DATASETS))
    for spec, description in DATASETS.items():
        print(f"  {spec:<{width}}  {description}")
    return 0
