"""`vslam-bench sweep`: the light ablation (RMSE against light, filter on and off)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.building import light, run_cache_of, scenario_of, simulation_options
from bench.cli.exits import damaged, failures
from bench.cli.options import estimator_names, out_of, robust_option
from bench.experiments.sweep import DEFAULT_LIGHTS, run_sweep
from bench.reports.sweep import markdown, write_sweep


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lights", type=light, nargs="+", default=list(DEFAULT_LIGHTS),
                        help=f"light intensities (default {' '.join(f'{v:g}' for v in DEFAULT_LIGHTS)})")
    simulation_options(parser, 2, "Monte Carlo seeds per cell (default 2)")
    robust_option(parser, several=True)


def run(args: argparse.Namespace) -> int:
    names = estimator_names(args)
    out = out_of(args)
    sweep = run_sweep(names, args.lights, args.seeds, scenario_of(args), args.workers, run_cache_of(args),
                      timeout=args.timeout, policies=list(dict.fromkeys(args.robust)))
    damaged(sweep.cache_notes)
    written = write_sweep(sweep, names, out, args.command)
    print(markdown(sweep, names, args.command), end="")
    print(f"wrote {len(written)} files under {out}", file=sys.stderr)
    return failures(dict.fromkeys((r.name, "; ".join(r.failures)) for c in sweep.cells for r in c.rows if not r.ok))
