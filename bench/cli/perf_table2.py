"""`vslam-bench perf-table2`: wall time and peak memory of the main job, cold, warm and with --recompute (results/perf_table2.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.exits import FAILED, OK
from bench.cli.options import out_of, report_option
from bench.experiments.perf_table2 import Table2Run, run_perf_table2
from bench.reports.files import write_report
from bench.reports.perf_table2 import markdown


def configure(parser: argparse.ArgumentParser) -> None:
    report_option(parser, "perf_table2.md")
    parser.add_argument("table2_args", nargs="*", metavar="TABLE2_OPTION",
                        help="options passed on to each `vslam-bench table2` run, after -- "
                             "(e.g. `-- --seeds 2 --no-victoria`)")


def _said(run: Table2Run) -> None:
    print(f"perf-table2: {run.label} {run.seconds:.1f} s, peak {run.peak_mib:.0f} MiB", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    result = run_perf_table2(args.table2_args, on_run=_said)
    write_report(out, markdown(result, args.command))
    failed = [r for r in result.runs if r.exit_code != 0]
    for r in failed:
        print(f"perf-table2: the {r.label} run exited {r.exit_code} (some estimator failed)", file=sys.stderr)
    return FAILED if failed else OK
