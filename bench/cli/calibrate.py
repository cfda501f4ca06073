"""`vslam-bench calibrate`: the observation stream's stated uncertainty against the truth, and
the fit of the front-end's noise model (results/calibration.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.building import run_cache_of, run_options, scenario_of
from bench.cli.exits import damaged, failures
from bench.cli.options import (count, estimator_names, estimator_option, out_of, positive_float, positive_int,
                               report_option, workers_of)
from bench.experiments.calibration import ESTIMATORS, ESTIMATOR_SEEDS, FIT_TOLERANCE, calibrate
from bench.frontend.pipeline import Optics
from bench.reports.calibration import write_calibration


def configure(parser: argparse.ArgumentParser) -> None:
    report_option(parser, "calibration.md", "; its QQ plot goes to figures/ beside it")
    parser.add_argument("--every", type=positive_int, default=1,
                        help="score every EVERY-th frame of the route (default 1: all; the stream's own "
                             "calibration is only complete with 1)")
    parser.add_argument("--psf", type=positive_float, metavar="SIGMA",
                        help="render through a lens whose point-spread function is a Gaussian of sd SIGMA px "
                             "and run the front-end made for it (`bench.frontend.pipeline.Optics`; 0.9 is "
                             "measured in results/calibration_optics.md); the stream then states the model "
                             "fitted now (default: the default camera's sharp pixels)")
    parser.add_argument("--seeds", type=count, default=ESTIMATOR_SEEDS,
                        help=f"Monte Carlo seeds of the main job's stream (with these optics) the estimators run on, "
                             f"as built and redrawn from its stated covariances (default {ESTIMATOR_SEEDS}; 0: none)")
    estimator_option(parser, ", ".join(ESTIMATORS))
    run_options(parser)


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    optics = None if args.psf is None else Optics(psf=args.psf)
    names = estimator_names(args, ESTIMATORS)
    result = calibrate(scenario_of(args), every=args.every, workers=workers_of(args), optics=optics,
                       estimators=names, seeds=args.seeds, cache=run_cache_of(args), timeout=args.timeout)
    checked = result.estimators
    if checked is not None:
        damaged(checked.cache_notes)
    written = write_calibration(result, out, args.command)
    print(f"wrote {', '.join(map(str, written))}", file=sys.stderr)
    if optics is None and not result.matches:
        which = [name for name, d in (("noise model", result.largest_difference),
                                      ("circle score", result.score_difference)) if d > FIT_TOLERANCE]
        print(f"vslam-bench: the {' and the '.join(which)} fitted now differ{'s' if len(which) == 1 else ''} from "
              f"the front-end's; see {out}", file=sys.stderr)
    return 0 if checked is None else failures(checked.failures)
