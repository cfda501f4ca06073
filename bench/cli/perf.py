"""`vslam-bench perf`: speed and memory of each estimator on Victoria Park, per-update scaling (results/perf.md)."""

from __future__ import annotations

import argparse

from bench.experiments.perf import main

NAME = "perf"
HELP = "speed and memory of each estimator on Victoria Park, per-update scaling (results/perf.md)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options of bench.experiments.perf")


def run(args: argparse.Namespace) -> int:
    return main(args.rest)
