"""`vslam-bench export-dlr`: the simulated building's run as a DLR Spatial Cognition file."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from bench.cli.building import light_options, scenario_of, stream_options
from bench.cli.options import out_of
from bench.data.dlr import write_dlr
from bench.frontend.scenario import DATASET_NAME


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("results") / "runs" / "dlr-sim.txt",
                        help="the DLR file to write (its truth goes to OUT.truth; default results/runs/dlr-sim.txt)")
    parser.add_argument("--seed", type=int, default=0, help="Monte Carlo seed of the odometry noise (default 0)")
    light_options(parser)
    stream_options(parser)


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    dataset = scenario_of(args).dataset(args.seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_dlr(replace(dataset, name=DATASET_NAME), out)
    print(f"wrote {out} ({len(dataset.steps)} steps, {dataset.n_observations} observations, stream "
          f"{dataset.stream_hash()}) and its truth; run it with: vslam-bench run --dataset dlr:{out}")
    return 0
