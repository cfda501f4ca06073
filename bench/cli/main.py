"""The `vslam-bench` command (also `python -m bench`).

Subcommands live in SUBCOMMANDS as name -> (help, configure(parser), handler(args) -> exit
code); adding one is adding an entry. Exit codes: 0 success, 1 some estimator failed (its row
says why), 2 bad input or options (the message, without a traceback, on stderr).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import estimators
from bench.data import DATASETS, load
from bench.core.errors import BenchError, ConfigError
from bench.experiments.navigation import HELP as NAVIGATE_HELP, cmd_navigate, configure_navigate
from bench.core.progress import MODES
from bench.reports.run import markdown, write_outputs
from bench.core.runner import run_estimators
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


def _estimator_option(parser: argparse.ArgumentParser, default: str) -> None:
    """--estimator NAME, repeatable, into args.estimators; `default` says what runs without it."""
    parser.add_argument(
        "--estimator", action="append", dest="estimators", metavar="NAME",
        help=f"an estimator to run (repeatable; default: {default})",
    )


def configure_run(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", default="victoria-park", help="data set spec (see `list`)")
    _estimator_option(parser, "all available")
    parser.add_argument("--out", type=Path, help="output directory (default: results/runs/<data set>)")
    parser.add_argument("--progress", choices=MODES, default="auto", help="progress bar on stderr")
    parser.add_argument("--no-rerun", action="store_true", help="do not write the Rerun recording OUT/run.rrd")


def estimator_names(requested: list[str] | None) -> list[str]:
    """The requested estimators (default: every available one), checked against the registry."""
    known = estimators.available()
    names = list(dict.fromkeys(requested or known))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"unknown estimator {unknown[0]!r}; known: {', '.join(known) or '(none)'}")
    if not names:
        raise ConfigError("no estimator is available")
    return names


def cmd_run(args: argparse.Namespace) -> int:
    names = estimator_names(args.estimators)
    dataset = load(args.dataset)
    out = args.out if args.out is not None else Path("results") / "runs" / dataset.name
    benchmark = run_estimators(dataset, names, progress=args.progress)
    written = write_outputs(benchmark, out, args.command)
    if not args.no_rerun:
        from bench.recordings.rerun import tracks_of, write_recording

        written.append(write_recording(out / "run.rrd", name=f"vslam-bench run {benchmark.stream_hash}",
                                       truth=dataset.truth, landmarks_truth=dataset.landmarks_truth,
                                       walls=None, tracks=tracks_of(benchmark)))
    print(markdown(benchmark, args.command), end="")
    print(f"wrote {len(written)} files to {out}", file=sys.stderr)
    for r in benchmark.failed:
        print(f"{PROG}: {r.name} failed: {r.error}", file=sys.stderr)
    return EXIT_FAILED if benchmark.failed else EXIT_OK


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _light(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"light must be >= 0, got {text}")
    return value


def light_options(parser: argparse.ArgumentParser) -> None:
    """--light and --no-filter: the camera's lighting and whether the light filter runs."""
    parser.add_argument("--light", type=_light, default=1.0,
                        help="specular strength: 0 none, 1 strong office lighting (default), 2 glare")
    parser.add_argument("--no-filter", action="store_true", help="skip the light filter (ablation)")


def _stream_options(parser: argparse.ArgumentParser) -> None:
    """--cache and --steps: where observation streams are cached, how much of the route to drive."""
    parser.add_argument("--cache", type=Path, default=Path(".cache"),
                        help="cache directory: observation streams in CACHE/streams, estimator runs in "
                             "CACHE/runs (default .cache)")
    parser.add_argument("--steps", type=_positive_int,
                        help="drive only the first STEPS steps of the route (a quick look; default all)")


def _scenario(args: argparse.Namespace):
    """The simulated scenario the options describe (light options where the command has them)."""
    from bench.frontend.scenario import DEFAULT_LIGHT, Scenario

    return Scenario(light=getattr(args, "light", DEFAULT_LIGHT), use_filter=not getattr(args, "no_filter", False),
                    cache_dir=args.cache / "streams", max_steps=args.steps)


def _run_cache(args: argparse.Namespace):
    """The run cache the options describe (with --recompute it is written, never read)."""
    from bench.core.run_cache import RunCache

    return RunCache(args.cache / "runs", read=not args.recompute)


def _simulation_options(parser: argparse.ArgumentParser, seeds: int, seeds_help: str, estimators: str) -> None:
    """The options table2 and sweep share: seeds (default `seeds`), estimators (default: `estimators`),
    output directory, workers, stream cache and steps."""
    parser.add_argument("--seeds", type=_positive_int, default=seeds, help=seeds_help)
    _estimator_option(parser, estimators)
    parser.add_argument("--out", type=Path, default=Path("results"), help="output directory (default results)")
    parser.add_argument("--workers", type=_positive_int, help="parallel processes (default: CPU count)")
    parser.add_argument("--recompute", action="store_true",
                        help="run every estimator again instead of reading runs made earlier by the same "
                             "code on the same stream from CACHE/runs (the new runs replace them)")
    _stream_options(parser)


def configure_table2(parser: argparse.ArgumentParser) -> None:
    _simulation_options(parser, 5, "Monte Carlo seeds (default 5)", "all available, plug-ins included")
    light_options(parser)
    parser.add_argument("--no-victoria", action="store_true", help="skip the Victoria Park section")
    parser.add_argument("--no-rerun", action="store_true", help="do not write the Rerun recording")


def cmd_table2(args: argparse.Namespace) -> int:
    from bench.experiments.table2 import run_table2
    from bench.reports.table2 import figures, markdown as table_markdown, write_table2

    names = estimator_names(args.estimators)
    scenario = _scenario(args)
    table, benchmarks, _ = run_table2(names, args.seeds, scenario, victoria=not args.no_victoria,
                                      workers=args.workers, cache=_run_cache(args))
    written = write_table2(table, args.out, args.command)
    if benchmarks:
        seed0 = benchmarks[0][1]
        b = scenario.building
        written += figures(seed0, scenario.route.truth, b.landmarks, b.walls, args.out / "figures")
        written += write_outputs(seed0, args.out / "runs" / "table2-seed0", args.command)
        if not args.no_rerun:
            from bench.recordings.table2 import record_table2

            workers = args.workers or os.cpu_count() or 1
            written.append(record_table2(scenario, seed0, args.out / "table2.rrd", workers=workers))
    print(table_markdown(table, args.command), end="")
    print(f"wrote {len(written)} files under {args.out}", file=sys.stderr)
    sections = [table.simulated] + ([table.victoria_park] if table.victoria_park else [])
    failed = [r for sec in sections for r in sec.rows if not r.ok]
    for r in failed:
        print(f"{PROG}: {r.name} failed: {'; '.join(r.failures)}", file=sys.stderr)
    return EXIT_FAILED if failed or not benchmarks else EXIT_OK


def configure_sweep(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lights", type=_light, nargs="+", default=[0.0, 0.5, 1.0, 2.0],
                        help="light intensities (default 0 0.5 1 2)")
    _simulation_options(parser, 2, "Monte Carlo seeds per cell (default 2)", "all available")


def cmd_sweep(args: argparse.Namespace) -> int:
    from bench.experiments.sweep import markdown as sweep_markdown, run_sweep, write_sweep

    names = estimator_names(args.estimators)
    sweep = run_sweep(names, args.lights, args.seeds, _scenario(args), args.workers, _run_cache(args))
    written = write_sweep(sweep, names, args.out, args.command)
    print(sweep_markdown(sweep, names, args.command), end="")
    print(f"wrote {len(written)} files under {args.out}", file=sys.stderr)
    return EXIT_FAILED if any(not r.ok for c in sweep.cells for r in c.rows) else EXIT_OK


def configure_export(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("results") / "runs" / "dlr-sim.txt",
                        help="the DLR file to write (its truth goes to OUT.truth; default results/runs/dlr-sim.txt)")
    parser.add_argument("--seed", type=int, default=0, help="Monte Carlo seed of the odometry noise (default 0)")
    light_options(parser)
    _stream_options(parser)


def cmd_export(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from bench.data.dlr import write_dlr
    from bench.frontend.scenario import DATASET_NAME

    dataset = _scenario(args).dataset(args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_dlr(replace(dataset, name=DATASET_NAME), args.out)
    print(f"wrote {args.out} ({len(dataset.steps)} steps, {dataset.n_observations} observations, stream "
          f"{dataset.stream_hash()}) and its truth; run it with: {PROG} run --dataset dlr:{args.out}")
    return EXIT_OK


def _delegate(module: str) -> tuple[Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]:
    """A subcommand that hands its arguments to `module.main(argv)` (a benchmark script)."""

    def configure(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("rest", nargs=argparse.REMAINDER, help=f"options of python -m {module}")

    def handler(args: argparse.Namespace) -> int:
        import importlib

        return importlib.import_module(module).main(args.rest)

    return configure, handler


Handler = Callable[[argparse.Namespace], int]
SUBCOMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Handler]] = {
    "list": ("list estimators (plug-ins included) and data sets", configure_list, cmd_list),
    "run": ("run estimators on one data set and write trajectories, metrics and a table",
            configure_run, cmd_run),
    "table2": ("the paper's Table 2 on the simulated building (Monte Carlo) and Victoria Park, with "
               "figures and a Rerun recording", configure_table2, cmd_table2),
    "sweep": ("the light ablation: RMSE against light intensity with the filter on and off",
              configure_sweep, cmd_sweep),
    "export-dlr": ("write the simulated building's run as a DLR Spatial Cognition file (with its truth)",
                   configure_export, cmd_export),
    "navigate": (NAVIGATE_HELP, configure_navigate, cmd_navigate),
    "filters": ("the light filter and detector evaluation (results/filters.md)", *_delegate("bench.reports.filters")),
    "perf": ("speed and memory benchmark (results/perf.md)", *_delegate("bench.experiments.perf")),
    "planning": ("A* against Dijkstra, BFS and DFS (results/planning.md)", *_delegate("bench.experiments.planning")),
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
