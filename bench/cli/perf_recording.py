"""`vslam-bench perf-recording`: size and write time of a full-length Rerun recording (results/recording_size.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.exits import OK
from bench.cli.options import out_of, positive_int, report_option
from bench.recordings.size_benchmark import DEFAULT_REPEATS, DEFAULT_STEPS, markdown, measure_recording
from bench.reports.files import write_report


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=positive_int, default=DEFAULT_STEPS,
                        help=f"poses along the building's route (default {DEFAULT_STEPS})")
    parser.add_argument("--repeats", type=positive_int, default=DEFAULT_REPEATS,
                        help=f"recordings written, the median time reported (default {DEFAULT_REPEATS})")
    report_option(parser, "recording_size.md")


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    text = markdown(measure_recording(args.steps, args.repeats), args.command)
    write_report(out, text)
    sys.stdout.write(text)
    return OK
