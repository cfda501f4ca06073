"""`vslam-bench consistency`: the NEES and NIS of every estimator on the building's stream as
built and on its observations redrawn from their stated covariances (results/consistency.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.building import light_options, run_cache_of, scenario_of, simulation_options
from bench.cli.exits import damaged, failures
from bench.cli.options import estimator_names, out_of, robust_option
from bench.experiments.consistency import DEFAULT_SEEDS, ESTIMATORS, run_consistency
from bench.reports.consistency import write_consistency


def configure(parser: argparse.ArgumentParser) -> None:
    simulation_options(parser, DEFAULT_SEEDS, f"Monte Carlo seeds (default {DEFAULT_SEEDS})")
    light_options(parser)
    robust_option(parser)


def run(args: argparse.Namespace) -> int:
    names = estimator_names(args, ESTIMATORS)
    out = out_of(args)
    result = run_consistency(names, args.seeds, scenario_of(args), workers=args.workers, cache=run_cache_of(args),
                             timeout=args.timeout, robust=args.robust)
    damaged(result.cache_notes)
    written = write_consistency(result, out, args.command)
    print(f"wrote {len(written)} files under {out}", file=sys.stderr)
    return failures(result.failures)
