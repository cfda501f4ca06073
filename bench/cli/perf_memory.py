"""`vslam-bench perf-memory`: peak memory of `run` per estimator on simulated DLR files of 20,000 and 200,000 steps (results/memory.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.exits import FAILED, OK
from bench.cli.options import estimator_names, estimator_option, out_of, positive_int, report_option, seconds
from bench.core.errors import ConfigError
from bench.experiments.perf_memory import ESTIMATORS, FLOOR_STEPS, LIMIT, SIZES, MemoryRun, run_perf_memory
from bench.reports.files import write_report
from bench.reports.perf_memory import markdown


def configure(parser: argparse.ArgumentParser) -> None:
    report_option(parser, "memory.md")
    parser.add_argument("--steps", type=positive_int, action="append", metavar="N",
                        help=f"a file length to measure (repeatable; default {' and '.join(map(str, SIZES))})")
    estimator_option(parser, " ".join(ESTIMATORS))
    parser.add_argument("--limit", type=seconds, default=LIMIT, metavar="SECONDS",
                        help=f"seconds a run may take before it is killed, its peak so far reported (default {LIMIT:g})")


def _said(run: MemoryRun) -> None:
    what = " with the recording" if run.recording else ""
    ended = "" if run.exit_code == 0 else ", killed" if run.exit_code is None else f", exit {run.exit_code}"
    print(f"perf-memory: {run.estimator} on {run.steps} steps{what}: {run.seconds:.0f} s, peak {run.peak_mib:.0f} MiB"
          + ended, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    if any(n <= FLOOR_STEPS for n in args.steps or ()):
        raise ConfigError(f"--steps must be more than {FLOOR_STEPS}, the length of the floor's file")
    names = estimator_names(args) if args.estimators or args.plugins else list(ESTIMATORS)
    result = run_perf_memory(args.steps or SIZES, names, args.limit, on_run=_said)
    write_report(out, markdown(result, args.command))
    return FAILED if any(r.exit_code not in (0, None) for r in result.runs) else OK  # None: past --limit, by design
