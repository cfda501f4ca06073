"""`vslam-bench perf-engine`: the demonstration sweep of at least 500 runs on the Dask
LocalCluster with 1 and 2 workers: runs per minute and the scaling efficiency (results/engine.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.exits import OK
from bench.cli.options import out_of, positive_int, report_option
from bench.experiments.perf_engine import REPEATS, SEEDS, STEPS, Plain, SweepTiming, run_perf_engine
from bench.reports.files import write_report
from bench.reports.perf_engine import markdown


def configure(parser: argparse.ArgumentParser) -> None:
    report_option(parser, "engine.md")
    parser.add_argument("--seeds", type=positive_int, default=SEEDS,
                        help=f"Monte Carlo seeds per cell (default {SEEDS}: 510 runs)")
    parser.add_argument("--steps", type=positive_int, default=STEPS,
                        help=f"steps of the building's route per run (default {STEPS})")
    parser.add_argument("--repeats", type=positive_int, default=REPEATS,
                        help=f"sweeps per worker count, the counts taking turns; the rates are their medians "
                             f"(default {REPEATS})")


def _said(timing: SweepTiming) -> None:
    print(f"perf-engine: sweep {timing.repeat + 1}, {timing.workers} worker(s): {timing.runs} runs in {timing.seconds:.1f} s, "
          f"{timing.per_minute:.0f} per minute", file=sys.stderr, flush=True)


def _said_plain(plain: Plain) -> None:
    print(f"perf-engine: repeat {plain.repeat + 1}, {plain.workers} plain process(es) without the engine: "
          f"{plain.runs} runs in {plain.seconds:.1f} s, {plain.per_minute:.0f} per minute", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    result = run_perf_engine(seeds=args.seeds, steps=args.steps, repeats=args.repeats, on_timing=_said,
                             on_plain=_said_plain)
    write_report(out, markdown(result, args.command))
    return OK
