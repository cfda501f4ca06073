"""`vslam-bench sweep`: the light ablation (RMSE against light, filter on and off), or any grid of
axes kept in a file (`--grid GRID.toml`, `bench.experiments.grid`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.cli.building import light, run_cache_of, scenario_of, simulation_options
from bench.cli.exits import damaged, failures
from bench.cli.options import (association_option, estimator_names, evaluation_of, evaluation_options, out_of,
                               robust_option)
from bench.core.association import GIVEN, fed_through
from bench.core.errors import ConfigError
from bench.experiments.grid import read_grid
from bench.experiments.sweep import DEFAULT_LIGHTS, run_sweep
from bench.reports.sweep import STEM, TITLE, markdown, write_sweep
from estimators.robust import DEFAULT

DEFAULT_SEEDS = 2
AXIS_OPTIONS = {"lights": "--lights", "seeds": "--seeds", "estimators": "--estimator", "plugins": "--plugins"}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lights", type=light, nargs="+", default=None,
                        help=f"light intensities (default {' '.join(f'{v:g}' for v in DEFAULT_LIGHTS)})")
    simulation_options(parser, None, f"Monte Carlo seeds per cell (default {DEFAULT_SEEDS})")
    robust_option(parser, several=True)
    evaluation_options(parser)
    association_option(parser, "each row")
    parser.add_argument("--grid", type=Path, metavar="GRID.toml",
                        help="run every combination of the axes this TOML file names (datasets, estimators and "
                             "their configurations, seeds, lights, filter, robust; README) instead of the axis "
                             "options; writes OUT/<GRID>.md, .json, .png and the tidy table OUT/<GRID>_runs.csv, "
                             ".jsonl")


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    if args.grid is not None:
        given = [flag for attr, flag in AXIS_OPTIONS.items() if getattr(args, attr) not in (None, False)]
        if args.robust != [DEFAULT]:
            given.append("--robust")
        if given:
            raise ConfigError(f"--grid {args.grid} sets the axes; leave out {', '.join(given)} (or put them in the file)")
        grid = read_grid(args.grid)
        names = list(grid.estimators)
        sweep = run_sweep(names, grid.building_lights, grid.seeds, scenario_of(args), args.workers, run_cache_of(args),
                          timeout=args.timeout, policies=grid.policies, filters=grid.filters, datasets=grid.files,
                          evaluation=evaluation_of(args), association=args.association)
        stem, title = args.grid.stem, f"Grid {args.grid.name}"
    else:
        names = estimator_names(args)
        sweep = run_sweep(names, args.lights or DEFAULT_LIGHTS, args.seeds or DEFAULT_SEEDS, scenario_of(args),
                          args.workers, run_cache_of(args), timeout=args.timeout,
                          policies=list(dict.fromkeys(args.robust)), evaluation=evaluation_of(args),
                          association=args.association)
        stem, title = STEM, TITLE
    damaged(sweep.cache_notes)
    if args.association != GIVEN:  # the rows as the stage names them
        names = [spec.name for spec in fed_through(names, args.association, DEFAULT)]
    written = write_sweep(sweep, names, out, args.command, stem, title)
    print(markdown(sweep, names, args.command, title, stem), end="")
    print(f"wrote {len(written)} files under {out}", file=sys.stderr)
    rows = [r for c in sweep.cells for r in c.rows] + [r for _, _, sec in sweep.datasets for r in sec.rows]
    return failures(dict.fromkeys((r.name, "; ".join(r.failures)) for r in rows if not r.ok))
