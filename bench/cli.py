"""The `vslam-bench` command (also `python -m bench`).

Subcommands live in SUBCOMMANDS as name -> (help, configure(parser), handler(args) -> exit
code); adding one is adding an entry. Exit codes: 0 success, 1 some estimator failed (its row
says why), 2 bad input or options (the message, without a traceback, on stderr).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import estimators
from bench.datasets import DATASETS, load
from bench.errors import BenchError, ConfigError
from bench.progress import MODES
from bench.report import markdown, write_outputs
from bench.runner import run_estimators
from estimators.registry import BUILTINS, UnknownEstimatorError

PROG = "vslam-bench"
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def configure_list(parser: argparse.ArgumentParser) -> None:
    pass


def cmd_list(args: argparse.Namespace) -> int:
    print("estimators:")
    for name in estimators.available():
        print(f"  {name}" + ("" if name in BUILTINS else "  (plug-in)"))
    print("data sets:")
    width = max(map(len, DATASETS))
    for spec, description in DATASETS.items():
        print(f"  {spec:<{width}}  {description}")
    return EXIT_OK


def configure_run(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", default="victoria-park", help="data set spec (see `list`)")
    parser.add_argument(
        "--estimator", action="append", dest="estimators", metavar="NAME",
        help="an estimator to run (repeatable; default: all available)",
    )
    parser.add_argument("--out", type=Path, help="output directory (default: results/runs/<data set>)")
    parser.add_argument("--progress", choices=MODES, default="auto", help="progress bar on stderr")


def cmd_run(args: argparse.Namespace) -> int:
    known = estimators.available()
    names = list(dict.fromkeys(args.estimators or known))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"unknown estimator {unknown[0]!r}; known: {', '.join(known) or '(none)'}")
    if not names:
        raise ConfigError("no estimator is available")
    dataset = load(args.dataset)
    out = args.out if args.out is not None else Path("results") / "runs" / dataset.name
    benchmark = run_estimators(dataset, names, progress=args.progress)
    written = write_outputs(benchmark, out, args.command)
    print(markdown(benchmark, args.command), end="")
    print(f"wrote {len(written)} files to {out}", file=sys.stderr)
    for r in benchmark.failed:
        print(f"{PROG}: {r.name} failed: {r.error}", file=sys.stderr)
    return EXIT_FAILED if benchmark.failed else EXIT_OK


Handler = Callable[[argparse.Namespace], int]
SUBCOMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Handler]] = {
    "list": ("list estimators (plug-ins included) and data sets", configure_list, cmd_list),
    "run": ("run estimators on one data set and write trajectories, metrics and a table",
            configure_run, cmd_run),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="subcommand", required=True, metavar="COMMAND")
    for name, (help_text, configure, handler) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        configure(p)
        p.set_defaults(handler=handler)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.command = shlex.join([PROG, *argv])
    try:
        return args.handler(args)
    except (BenchError, ValueError, UnknownEstimatorError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
