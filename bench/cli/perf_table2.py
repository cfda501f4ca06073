"""`vslam-bench perf-table2`: wall time and peak memory of the main job, cold, warm and with --recompute (results/perf_table2.md)."""

from __future__ import annotations

import argparse

from bench.experiments.perf_table2 import main

NAME = "perf-table2"
HELP = "wall time and peak memory of the main job, cold, warm and with --recompute (results/perf_table2.md)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options of bench.experiments.perf_table2")


def run(args: argparse.Namespace) -> int:
    return main(args.rest)
