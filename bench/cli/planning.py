"""`vslam-bench planning`: A* against Dijkstra, BFS and DFS (results/planning.md)."""

from __future__ import annotations

import argparse

from bench.experiments.planning import main

NAME = "planning"
HELP = "A* against Dijkstra, BFS and DFS (results/planning.md)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options of bench.experiments.planning")


def run(args: argparse.Namespace) -> int:
    return main(args.rest)
