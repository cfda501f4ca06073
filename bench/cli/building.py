"""The options of the commands that drive the simulated building (table2, sweep, navigate,
export-dlr, and run on the building): its light, its filter, the stream and run caches, the Monte
Carlo seeds; apart from `bench.cli.options`, and the front-end loaded only when a scenario is made
(`scenario_of`), because the other commands need not load it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.cli.options import estimator_option, number, positive_int, timeout_option, workers_option, writable
from bench.core.run_cache import RunCache
from bench.sim.building import DEFAULT_LIGHT


def light(text: str) -> float:
    return number(text, lambda v: v >= 0, "light must be a number >= 0", "light must be >= 0")


def light_options(parser: argparse.ArgumentParser) -> None:
    """--light and --no-filter: the camera's lighting and whether the light filter runs."""
    parser.add_argument("--light", type=light, default=DEFAULT_LIGHT,
                        help="specular strength: 0 none, 1 strong office lighting (default), 2 glare")
    parser.add_argument("--no-filter", action="store_true", help="skip the light filter (ablation)")


def stream_options(parser: argparse.ArgumentParser) -> None:
    """--cache and --steps: where observation streams are cached, how much of the route to drive."""
    parser.add_argument("--cache", type=Path, default=Path(".cache"),
                        help="cache directory: observation streams in CACHE/streams, estimator runs in "
                             "CACHE/runs (default .cache)")
    parser.add_argument("--steps", type=positive_int,
                        help="drive only the first STEPS steps of the route (a quick look; default all)")


def run_options(parser: argparse.ArgumentParser, what: str = "estimator") -> None:
    """How a command's runs are made and kept: workers, time limit, --recompute (of every
    `what`), stream cache and steps."""
    workers_option(parser, "worker processes of the Dask LocalCluster (default: CPU count)")
    timeout_option(parser)
    parser.add_argument("--recompute", action="store_true",
                        help=f"run every {what} again instead of reading runs made earlier by the same "
                             "code on the same stream from CACHE/runs (the new runs replace them)")
    stream_options(parser)


def simulation_options(parser: argparse.ArgumentParser, seeds: int, seeds_help: str) -> None:
    """The options table2 and sweep share: seeds (default `seeds`), estimators, output
    directory, and `run_options`."""
    parser.add_argument("--seeds", type=positive_int, default=seeds, help=seeds_help)
    estimator_option(parser)
    parser.add_argument("--out", type=Path, default=Path("results"), help="output directory (default results)")
    run_options(parser)


def scenario_of(args: argparse.Namespace):
    """The simulated scenario (`bench.frontend.scenario.Scenario`) the options describe (light
    options where the command has them); the front-end loaded only here, when it is needed."""
    from bench.frontend.scenario import Scenario

    return Scenario(light=getattr(args, "light", DEFAULT_LIGHT), use_filter=not getattr(args, "no_filter", False),
                    cache_dir=writable(args.cache / "streams", "--cache"), max_steps=args.steps)


def run_cache_of(args: argparse.Namespace) -> RunCache:
    """The run cache the options describe (with --recompute it is written, never read)."""
    return RunCache(writable(args.cache / "runs", "--cache"), read=not args.recompute)
