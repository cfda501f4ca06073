"""The `vslam-bench` command (also `python -m bench`): the parser of every command and the one
error boundary.

Each command is a module of `bench.cli` with `configure(parser)` and `run(args) -> exit code`;
adding one is adding it to COMMANDS, with its help. The boundary, as evo's launcher has it: the
project's own errors (`bench.core.errors.BenchError` and its children, an unknown estimator or a
configuration of one that cannot be built, a file that cannot be opened) are the user's to mend
and become one line on stderr with exit 2;
any other exception is a bug and keeps its traceback, with exit 3. Exit 1: some estimator
failed (its row says why, the others finished), or the reference the metrics need did. SIGINT
(Ctrl-C) and SIGTERM are the user's decision: they raise `Interrupted` where the command is,
which ends its worker processes on its way out (the runs that finished are already in the run
cache), and the command ends with one line and exit 128 + the signal (130, 143); a second
signal meanwhile is ignored. `--version` prints the installed package's version.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import signal
import sys
import threading
import traceback
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from types import FrameType

from bench.cli.exits import BAD_INPUT, BUG, PROG, STOP_SIGNALS, interrupted
from bench.cli.options import version_option
from bench.core import engine
from bench.core.errors import BenchError, Interrupted
from estimators.configuration import ConfigurationError
from estimators.registry import UnknownEstimatorError

DESCRIPTION = ("the claims of \"Vision based SLAM in a light intensity static environment\" measured: "
               "EKF, CKF, SRCKF, iSAM2 and a batch optimum on one observation stream")

# Each command: the module that configures and runs it, and its one-line help. A module is
# imported only when its command is run (or every one, for a parser of them all), so that a
# command loads what it uses and no more: `run` on an EKF never loads GTSAM, Rerun or OpenCV.
COMMANDS: dict[str, tuple[str, str]] = {
    "list": ("bench.cli.listing", "list estimators (plug-ins included) and data sets"),
    "run": ("bench.cli.run", "run estimators on one data set and write trajectories, metrics and a table"),
    "table2": ("bench.cli.table2", "the paper's Table 2 on the simulated building (Monte Carlo) and the real "
               "data sets (Victoria Park, GTSAM's two g2o graphs), with figures and a Rerun recording"),
    "consistency": ("bench.cli.consistency", "the NEES and NIS of every estimator on the building's stream as built "
                    "and on its observations redrawn from their stated covariances (results/consistency.md)"),
    "factor-graphs": ("bench.cli.factor_graphs", "RMSE against seconds per run of iSAM2's relinearisation settings, "
                      "the batch solvers and the fixed-lag smoother's lags, with the filters, on the building and "
                      "Victoria Park, the Pareto fronts drawn (results/factor_graphs.md)"),
    "association": ("bench.cli.association", "every estimator through nearest neighbour and JCBB instead of the given "
                    "ids on the building at three lights, with synthetic clutter, and on Victoria Park "
                    "(results/association.md)"),
    "sweep": ("bench.cli.sweep", "the light ablation: RMSE against light intensity with the filter on and off"),
    "export-dlr": ("bench.cli.export",
                   "write the simulated building's run as a DLR Spatial Cognition file (with its truth)"),
    "export-g2o": ("bench.cli.export_g2o", "write any data set (a loader spec, or the simulated building's run) as "
                   "a g2o file of 2-D poses and landmarks, for other tools to optimise the same problem"),
    "navigate": ("bench.cli.navigate", "closed-loop navigation: A* plans between goals driven on each estimator's "
                 "pose, camera and front-end in the loop; goal-reach error, collisions, driven against optimal "
                 "length"),
    "calibrate": ("bench.cli.calibrate", "score every detection on the building's frames against the truth, fit "
                  "the front-end's noise model on some frames and check it on others (results/calibration.md)"),
    "filters": ("bench.cli.filters", "the light filter and detector evaluation (results/filters.md)"),
    "planning": ("bench.cli.planning", "A* against Dijkstra, BFS and DFS (results/planning.md)"),
    "perf": ("bench.cli.perf",
             "speed and memory of each estimator on Victoria Park, the Kalman filters on the "
             "building, per-update scaling (results/perf.md)"),
    "perf-table2": ("bench.cli.perf_table2", "wall time and peak memory of the main job, cold, warm and with "
                    "--recompute (results/perf_table2.md)"),
    "perf-engine": ("bench.cli.perf_engine", "a demonstration sweep of 510 runs on the Dask LocalCluster with 1 "
                    "and 2 workers: runs per minute, scaling efficiency, the engine's cost (results/engine.md)"),
    "perf-recording": ("bench.cli.perf_recording",
                       "size and write time of a full-length Rerun recording (results/recording_size.md)"),
    "perf-memory": ("bench.cli.perf_memory", "peak memory of `run` per estimator, each in a fresh process, on "
                    "simulated DLR files of 20,000 and 200,000 steps (results/memory.md)"),
    "reliability": ("bench.cli.reliability", "every bad input of the corpus and the faults of issue 11 (damaged "
                    "caches, a hung estimator, SIGINT and SIGTERM, concurrent writers, sys.exit), each against its "
                    "promise (results/reliability.md)"),
}


def build_parser(configured: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command; the options of those in `configured` (default all of them:
    each module imported), the others with their help only."""
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    version_option(parser)
    sub = parser.add_subparsers(dest="subcommand", required=True, metavar="COMMAND")
    configured = COMMANDS if configured is None else set(configured)
    for name, (module, said) in COMMANDS.items():
        p = sub.add_parser(name, help=said, description=said)
        if name in configured:
            command = importlib.import_module(module)
            command.configure(p)
            p.set_defaults(handler=command.run)
    return parser


def chosen(argv: Sequence[str]) -> list[str]:
    """The command `argv` names: its first word that is not an option (the top level's options,
    --help and --version, take no value), if any."""
    return [word for word in argv if not word.startswith("-")][:1]


def user_error(exc: BaseException) -> str | None:
    """The one-line message of an error the user can mend, or None for a bug."""
    if isinstance(exc, (BenchError, UnknownEstimatorError, ConfigurationError)):
        return str(exc)
    if isinstance(exc, OSError) and exc.filename is not None:  # the file system said no
        return f"{exc.filename}: {exc.strerror or exc}"
    return None


@contextmanager
def signals_interrupt() -> Iterator[None]:
    """Inside, SIGINT and SIGTERM raise `Interrupted` (the first; later ones are ignored while
    the command stops); the handlers before are restored after. Only in the main thread, the
    one Python runs signal handlers in."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame: FrameType | None) -> None:
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise Interrupted(signum)

    previous = {s: signal.signal(s, stop) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(chosen(argv)).parse_args(argv)
    args.command = shlex.join([PROG, *argv])
    try:
        with signals_interrupt():
            return handle(args)
    except Interrupted as stop:
        return interrupted(stop.signum, stop.kept)


def handle(args: argparse.Namespace) -> int:
    """Run the command, its parallel steps on one Dask cluster (`bench.core.engine.session`);
    the project's own errors as one line (exit 2), any other exception with its traceback
    (exit 3)."""
    try:
        with engine.session(getattr(args, "scheduler", None)):
            return args.handler(args)
    except Exception as exc:
        message = user_error(exc)
        if message is None:
            traceback.print_exc()
            print(f"{PROG}: internal error (a bug, not your input): {type(exc).__name__}; the traceback "
                  "above says where", file=sys.stderr)
            return BUG
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return BAD_INPUT
