"""`vslam-bench calibrate`: the observation stream's stated uncertainty against the truth, and
the fit of the front-end's noise model (results/calibration.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.options import out_of, positive_float, positive_int, report_option, workers_of, workers_option
from bench.experiments.calibration import FIT_TOLERANCE, calibrate
from bench.frontend.pipeline import Optics
from bench.frontend.scenario import Scenario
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
    workers_option(parser, "worker processes of the Dask LocalCluster (default: CPU count)")


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    optics = None if args.psf is None else Optics(psf=args.psf)
    result = calibrate(Scenario(cache_dir=None), every=args.every, workers=workers_of(args), optics=optics)
    written = write_calibration(result, out, args.command)
    print(f"wrote {', '.join(map(str, written))}", file=sys.stderr)
    if optics is None and not result.matches:
        which = [name for name, d in (("noise model", result.largest_difference),
                                      ("circle score", result.score_difference)) if d > FIT_TOLERANCE]
        print(f"vslam-bench: the {' and the '.join(which)} fitted now differ{'s' if len(which) == 1 else ''} from "
              f"the front-end's; see {out}", file=sys.stderr)
    return 0
