"""`vslam-bench perf`: speed and memory of each estimator on Victoria Park, the Kalman filters on the
simulated building, per-update scaling (results/perf.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.cli.exits import OK, failures
from bench.cli.options import out_of, positive_int
from bench.experiments.perf import BUILTIN, EstimatorRuns, estimators_to_time, run_building, run_perf
from bench.experiments.perf_scaling import run_scaling
from bench.reports.perf import scaling_markdown, write_perf, write_scaling


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=positive_int, default=3,
                        help="fresh-process runs per estimator, the median reported (default 3)")
    parser.add_argument("--out", type=Path,
                        help="the markdown file, its plot in OUT's folder/figures (default results/perf.md; "
                             "with --scaling-only results/perf_scaling.md)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds allowed per run (default 900)")
    parser.add_argument("--estimators", nargs="*", metavar="NAME",
                        help=f"a subset of the built-ins (default all of {', '.join(BUILTIN)})")
    parser.add_argument("--scaling-only", action="store_true",
                        help="only the per-update scaling section, written alone")


def _said(runs: EstimatorRuns, where: str = "") -> None:
    times = ", ".join(f"{r.seconds:.2f} s" if r.ok else f"failed: {r.error}" for r in runs.runs)
    print(f"perf: {runs.name}{where} {times}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    out = out_of(args, Path("results") / ("perf_scaling.md" if args.scaling_only else "perf.md"))
    if args.scaling_only:
        scaling = run_scaling()
        write_scaling(scaling, out)
        sys.stdout.write(scaling_markdown(scaling))
        return OK
    names = estimators_to_time(args.estimators)
    result = run_perf(names, args.repeats, args.timeout, run_scaling, on_runs=_said,
                      building=lambda: run_building(args.repeats, args.timeout,
                                                    on_runs=lambda runs: _said(runs, " (building)")))
    write_perf(result, out, args.command)
    for section, error in (("building", result.building_error), ("scaling", result.scaling_error)):
        if error is not None:
            print(f"perf: the {section} section failed: {error}", file=sys.stderr)
    return failures(result.failures)
