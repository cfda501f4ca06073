"""`vslam-bench association`: every estimator through each associator on the building at three
lights, with synthetic clutter, and on Victoria Park, beside the given ids (results/association.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import associators

from bench.cli.building import light, run_cache_of, run_options, scenario_of
from bench.cli.exits import damaged, failures
from bench.cli.options import estimator_names, estimator_option, out_of, robust_option, share
from bench.experiments.association import ASSOCIATORS, CLUTTER_SHARES, ESTIMATORS, LIGHTS, run_association
from bench.reports.association import write_association


def configure(parser: argparse.ArgumentParser) -> None:
    estimator_option(parser, ", ".join(ESTIMATORS))
    parser.add_argument("--associator", action="append", dest="associators", choices=associators.available(),
                        help=f"an associator (repeatable; default: {', '.join(ASSOCIATORS)})")
    parser.add_argument("--lights", type=light, nargs="+", default=list(LIGHTS),
                        help=f"the building's lights (default {' '.join(f'{v:g}' for v in LIGHTS)})")
    parser.add_argument("--shares", type=share, nargs="*", default=list(CLUTTER_SHARES),
                        help="shares of synthetic clutter added at light 1 (default "
                             f"{' '.join(f'{v:g}' for v in CLUTTER_SHARES)}; none: no such section)")
    parser.add_argument("--no-victoria", action="store_true", help="leave Victoria Park out")
    parser.add_argument("--no-filter", action="store_true", help="skip the light filter (ablation)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output directory (default results)")
    run_options(parser)
    robust_option(parser)


def run(args: argparse.Namespace) -> int:
    names = estimator_names(args, ESTIMATORS)
    out = out_of(args)
    result = run_association(names, args.associators or ASSOCIATORS, args.lights, args.shares, not args.no_victoria,
                             scenario_of(args), workers=args.workers, timeout=args.timeout, robust=args.robust,
                             cache=run_cache_of(args))
    damaged(result.cache_notes)
    written = write_association(result, out, args.command)
    print(f"wrote {len(written)} files under {out}", file=sys.stderr)
    return failures(result.failures)
