"""`vslam-bench export-g2o`: any data set the project can load, the simulated building's run
included, as a g2o file, so that other tools (g2o, GTSAM's readG2o) optimise the same problem."""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.cli.building import light_options, scenario_of, stream_options
from bench.cli.options import out_of
from bench.data import load
from bench.data.g2o import write_g2o
from bench.experiments.sweep import BUILDING


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", default=BUILDING,
                        help=f"the data set: a loader spec (see `list`) or {BUILDING!r}, the simulated building's "
                             "run (the default; --seed and the light and stream options choose it)")
    parser.add_argument("--out", type=Path, help="the g2o file to write (default results/runs/<data set>.g2o)")
    parser.add_argument("--seed", type=int, default=0,
                        help="the building's Monte Carlo seed of the odometry noise (default 0)")
    light_options(parser)
    stream_options(parser)


def run(args: argparse.Namespace) -> int:
    spec = args.dataset
    default = Path("results") / "runs" / f"{spec.replace(':', '-').replace('/', '-')}.g2o"
    out = out_of(args, default if spec != BUILDING else Path("results") / "runs" / "building.g2o")
    dataset = scenario_of(args).dataset(args.seed) if spec == BUILDING else load(spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_g2o(dataset, out)
    print(f"wrote {out} ({len(dataset.steps)} steps, {dataset.n_observations} observations, stream "
          f"{dataset.stream_hash()}); run it with: vslam-bench run --dataset g2o:{out}")
    return 0
