"""`vslam-bench planning`: A* against Dijkstra, BFS and DFS (results/planning.md)."""

from __future__ import annotations

import argparse

from bench.cli.options import out_of, positive_int, report_option
from bench.experiments.planning import run_planning
from bench.reports.files import write_report
from bench.reports.planning import markdown


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--pairs", type=positive_int, default=20,
                        help="start/goal pairs per grid (default 20)")
    parser.add_argument("--random-grids", type=positive_int, default=10,
                        help="random 100 x 100 grids, 30 %% occupied (default 10)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the pairs, the office floor plan and the random grids (default 0)")
    report_option(parser, "planning.md")


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    result = run_planning(args.pairs, args.random_grids, args.seed)
    text = markdown(result, args.command)
    write_report(out, text)
    print(text)
    return 0
