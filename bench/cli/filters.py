"""`vslam-bench filters`: the light filter and detector evaluation (results/filters.md)."""

from __future__ import annotations

import argparse

from bench.reports.filters import main

NAME = "filters"
HELP = "the light filter and detector evaluation (results/filters.md)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options of bench.reports.filters")


def run(args: argparse.Namespace) -> int:
    return main(args.rest)
