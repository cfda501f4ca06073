"""`vslam-bench perf-recording`: size and write time of a full-length Rerun recording (results/recording_size.md)."""

from __future__ import annotations

import argparse

from bench.recordings.size_benchmark import main

NAME = "perf-recording"
HELP = "size and write time of a full-length Rerun recording (results/recording_size.md)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options of bench.recordings.size_benchmark")


def run(args: argparse.Namespace) -> int:
    return main(args.rest)
