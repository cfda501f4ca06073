"""`vslam-bench table2`: the paper's Table 2 under identical conditions (the main job)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.building import light_options, run_cache_of, scenario_of, simulation_options
from bench.cli.exits import FAILED, damaged, failures
from bench.cli.options import (association_option, estimator_names, evaluation_of, evaluation_options, out_of,
                               robust_option, workers_of)
from bench.experiments.table2 import DEFAULT_SEEDS, run_table2
from bench.recordings.table2 import record_table2
from bench.reports.table2 import markdown, write_table2


def configure(parser: argparse.ArgumentParser) -> None:
    simulation_options(parser, DEFAULT_SEEDS, f"Monte Carlo seeds (default {DEFAULT_SEEDS})")
    light_options(parser)
    robust_option(parser)
    evaluation_options(parser)
    parser.add_argument("--no-real", "--no-victoria", dest="no_real", action="store_true",
                        help="skip the real data sets' sections (Victoria Park, city-trees-1k, victoria-park-1k; "
                             "--no-victoria is its older name)")
    parser.add_argument("--no-rerun", action="store_true", help="do not write the Rerun recording")
    association_option(parser, "each row")


def run(args: argparse.Namespace) -> int:
    names = estimator_names(args)
    out = out_of(args)
    result = run_table2(names, args.seeds, scenario_of(args), real=not args.no_real,
                        workers=args.workers, cache=run_cache_of(args), timeout=args.timeout, robust=args.robust,
                        evaluation=evaluation_of(args), association=args.association)
    damaged(result.table.cache_notes)
    written = write_table2(result, out, args.command)
    if result.seeds and not args.no_rerun:
        written.append(record_table2(result, out / "table2.rrd", workers=workers_of(args)))
    print(markdown(result.table, args.command), end="")
    print(f"wrote {len(written)} files under {out}", file=sys.stderr)
    benchmarks = [b for _, b in result.seeds] + list(result.real.values())
    code = failures([*result.failures, *filter(None, (b.reference_failure for b in benchmarks))])
    return code if result.seeds else FAILED
