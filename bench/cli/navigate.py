"""`vslam-bench navigate`: the paper's fifth phase, closed loop (see `bench.experiments.navigation`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from bench.cli.building import light_options
from bench.cli.exits import failures
from bench.cli.options import estimator_names, estimator_option, out_of, positive_int, robust_option, workers_of, workers_option
from bench.core.errors import ConfigError
from bench.experiments.navigation import EXCLUDED_BY_DEFAULT, navigate_all
from bench.frontend.scenario import Scenario
from bench.recordings.navigation import drive_path, drive_recording
from bench.reports.navigation import markdown, write_navigation


def goal(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a goal is x,y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"a goal must be finite, got {text!r}")
    return x, y


def configure(parser: argparse.ArgumentParser) -> None:
    estimator_option(parser, f"every built-in except {' and '.join(repr(n) for n in EXCLUDED_BY_DEFAULT)}, whose "
                             "pose() re-optimises the whole problem every step; ask for them explicitly")
    parser.add_argument("--goals", nargs="+", type=goal, metavar="X,Y",
                        help="goals in metres, visited in order (default: the east loop, ~140 m)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    light_options(parser)
    robust_option(parser)
    parser.add_argument("--max-steps", type=positive_int,
                        help="steps per estimator (default: three times the optimal length)")
    parser.add_argument("--out", type=Path, default=Path("results"),
                        help="output directory (default results)")
    parser.add_argument("--no-rerun", action="store_true",
                        help="do not write the Rerun recordings (OUT/navigate-<estimator>.rrd)")
    workers_option(parser, "drives in parallel processes (default: CPU count)")


def run(args: argparse.Namespace) -> int:
    names = estimator_names(args)
    if not args.estimators:
        names = [n for n in names if n not in EXCLUDED_BY_DEFAULT]
    if not names:
        raise ConfigError("no estimator to navigate with ('batch' runs only when asked for)")
    out = out_of(args)
    scenario = Scenario(light=args.light, use_filter=not args.no_filter, cache_dir=None)
    tour, results = navigate_all(names, scenario, args.goals, args.seed, args.max_steps, quiet=False,
                                 on_drive=None if args.no_rerun else drive_recording, workers=workers_of(args),
                                 robust=args.robust)
    written = write_navigation(results, tour, scenario, out, args.command, args.seed)
    for r in results:
        if r.recorded is not None:
            path = drive_path(out, r.name)
            path.write_bytes(r.recorded)
            written.append(path)
    print(markdown(results, tour, scenario, args.command, args.seed), end="")
    print(f"wrote {len(written)} files under {out}", file=sys.stderr)
    return failures((r.name, r.error) for r in results if not r.ok)
