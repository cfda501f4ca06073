"""`vslam-bench run`: every estimator on one data set; trajectories, metrics, a table and a
Rerun recording."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.cli.building import light_options, scenario_of, stream_options
from bench.cli.exits import failures
from bench.cli.options import (association_option, estimator_names, estimator_option, evaluation_of,
                               evaluation_options, out_of, robust_option, share, timeout_option)
from bench.core.association import GIVEN, fed_through, with_clutter
from bench.core.dataset import SCORE_META
from bench.core.errors import ConfigError
from bench.core.jobs import Built, run_all
from bench.core.progress import MODES
from bench.core.runner import run_estimators
from bench.data import load
from bench.reports.run import markdown, restated_line, set_aside_line, write_outputs
from bench.sim.building import DATASET_NAME

BUILDING = DATASET_NAME  # the front-end is loaded only for it (`scenario_of`)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", default="victoria-park",
                        help=f"data set spec (see `list`), or {BUILDING} for the simulated building's stream "
                             "(its light set by --light and --no-filter; odometry of Monte Carlo seed 0; with an "
                             "associator, the detections the circle score passes, clutter included)")
    estimator_option(parser)
    robust_option(parser)
    evaluation_options(parser)
    parser.add_argument("--out", type=Path, help="output directory (default: results/runs/<data set>)")
    parser.add_argument("--clutter", type=share, default=0.0, metavar="SHARE",
                        help="with --association: add synthetic clutter, SHARE (e.g. 0.3) of the detections, "
                             "uniform over the reach the detections show (seeded: the same every run)")
    light_options(parser)
    stream_options(parser)
    parser.add_argument("--progress", choices=MODES, default="auto", help="progress bar on stderr")
    timeout_option(parser)
    parser.add_argument("--no-rerun", action="store_true", help="do not write the Rerun recording OUT/run.rrd")
    association_option(parser)
    parser.add_argument("--restate", action="store_true",
                        help="state the data set's noise as its own ids say (bench.core.adjustment): each odometry "
                             "covariance times its variance factor against the observations', and ids naming one "
                             "landmark twice joined (about 2 min on Victoria Park)")


def associated(names: list[str], association: str, robust) -> list:
    """The estimators of `names` fed through the association stage (`fed_through`), or
    `names` themselves with the given ids."""
    return names if association == GIVEN else fed_through(names, association, robust)


def dataset_of(args: argparse.Namespace):
    """The data set --dataset names: a loader's spec, or the building's stream (with its
    clutter when the estimators are fed through an associator); with --restate, its noise as
    its own ids say (`restate`); with --clutter, synthetic clutter added (`with_clutter`)."""
    if args.clutter and args.association == GIVEN:
        raise ConfigError("--clutter needs --association: the given ids would hand the clutter to the estimators")
    if args.dataset != BUILDING:
        dataset = load(args.dataset)
    else:
        scenario = scenario_of(args)  # its stream said on stderr (hash, counts, built or cached)
        dataset = scenario.dataset(0, scenario.stream(), clutter=args.association != GIVEN)
        if (aside := dataset.meta.get(SCORE_META)) is not None:
            print(set_aside_line(aside), file=sys.stderr)
    if args.restate:
        from bench.core.adjustment import restate  # scipy's sparse solvers loaded only for it

        dataset, restatement = restate(dataset)
        print(restated_line(restatement), file=sys.stderr)
    return with_clutter(dataset, args.clutter) if args.clutter else dataset


def run(args: argparse.Namespace) -> int:
    names = associated(estimator_names(args), args.association, args.robust)
    dataset = dataset_of(args)
    out = out_of(args, Path("results") / "runs" / dataset.name.split(" [")[0])  # the building's without its hash
    if args.timeout is None:
        benchmark = run_estimators(dataset, names, progress=args.progress, robust=args.robust)
    else:  # one run at a time, each in a worker process that can be killed
        (benchmark,) = run_all([Built(dataset)], names, workers=1, timeout=args.timeout, label="run",
                               names=[dataset.name], progress=args.progress, robust=args.robust).benchmarks
    evaluation = evaluation_of(args)
    written = write_outputs(benchmark, out, args.command, evaluation)
    if not args.no_rerun:
        from bench.recordings.run import record_run  # Rerun loaded only for a recording (its imports weigh 90 MB)

        written.append(record_run(benchmark, dataset, out / "run.rrd"))
    print(markdown(benchmark, args.command, evaluation), end="")
    print(f"wrote {len(written)} files to {out}", file=sys.stderr)
    return failures(benchmark.failures)
