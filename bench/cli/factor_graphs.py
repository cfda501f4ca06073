"""`vslam-bench factor-graphs`: RMSE against seconds per run of iSAM2's relinearisation settings,
the batch solvers and the fixed-lag smoother's lags, with the filters, on the building and
Victoria Park, the Pareto fronts drawn (results/factor_graphs.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.cli.building import light_options, run_cache_of, run_options, scenario_of
from bench.cli.exits import damaged, failures
from bench.cli.options import evaluation_of, evaluation_options, out_of, positive_int, robust_option
from bench.experiments.factor_graphs import DEFAULT_SEEDS, run_factor_graphs
from bench.reports.factor_graphs import write_factor_graphs


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=positive_int, default=DEFAULT_SEEDS,
                        help=f"Monte Carlo seeds of the building (default {DEFAULT_SEEDS}: the whole study within 15 "
                             "minutes on 2 cores, 6-9 measured)")
    parser.add_argument("--no-victoria", action="store_true", help="skip Victoria Park (the building only)")
    parser.add_argument("--out", type=Path, default=Path("results"),
                        help="output directory: factor_graphs.md and .json, figures/factor_graphs.png (default results)")
    run_options(parser, "configuration")
    light_options(parser)
    robust_option(parser)
    evaluation_options(parser)


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    result = run_factor_graphs(args.seeds, scenario_of(args), victoria=not args.no_victoria, workers=args.workers,
                               cache=run_cache_of(args), timeout=args.timeout, robust=args.robust,
                               evaluation=evaluation_of(args))
    damaged(result.cache_notes)
    written = write_factor_graphs(result, out, args.command)
    print(f"wrote {len(written)} files under {out}", file=sys.stderr)
    return failures(result.failures)
