"""The `vslam-bench` command (also `python -m bench`): the parser of every command and the one
error boundary.

Each command is a module of `bench.cli` with NAME, HELP, `configure(parser)` and `run(args) ->
exit code`; adding one is adding it to COMMANDS. The boundary, as evo's launcher has it: the
project's own errors (`bench.core.errors.BenchError` and its children, an unknown estimator, a
file that cannot be opened) are the user's to mend and become one line on stderr with exit 2;
any other exception is a bug and keeps its traceback, with exit 3. Exit 1: some estimator
failed (its row says why, the others finished), or the reference the metrics need did. SIGINT
(Ctrl-C) and SIGTERM are the user's decision: they raise `Interrupted` where the command is,
which ends its worker processes on its way out (the runs that finished are already in the run
cache), and the command ends with one line and exit 128 + the signal (130, 143); a second
signal meanwhile is ignored. `--version` prints the installed package's version.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import threading
import traceback
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType

from bench.cli import (calibrate, export, filters, listing, navigate, perf, perf_memory, perf_recording, perf_table2,
                       planning, reliability, run, sweep, table2)
from bench.cli.exits import BAD_INPUT, BUG, PROG, STOP_SIGNALS, interrupted
from bench.cli.options import version_option
from bench.core.errors import BenchError, Interrupted
from estimators.registry import UnknownEstimatorError

DESCRIPTION = ("the claims of \"Vision based SLAM in a light intensity static environment\" measured: "
               "EKF, CKF, SRCKF, iSAM2 and a batch optimum on one observation stream")
COMMANDS = (listing, run, table2, sweep, export, navigate, calibrate, filters, planning, perf, perf_table2,
            perf_recording, perf_memory, reliability)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION)
    version_option(parser)
    sub = parser.add_subparsers(dest="subcommand", required=True, metavar="COMMAND")
    for command in COMMANDS:
        p = sub.add_parser(command.NAME, help=command.HELP, description=command.HELP)
        command.configure(p)
        p.set_defaults(handler=command.run)
    return parser


def user_error(exc: BaseException) -> str | None:
    """The one-line message of an error the user can mend, or None for a bug."""
    if isinstance(exc, (BenchError, UnknownEstimatorError)):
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
    args = build_parser().parse_args(argv)
    args.command = shlex.join([PROG, *argv])
    try:
        with signals_interrupt():
            return handle(args)
    except Interrupted as stop:
        return interrupted(stop.signum, stop.kept)


def handle(args: argparse.Namespace) -> int:
    """Run the command; the project's own errors as one line (exit 2), any other exception with
    its traceback (exit 3)."""
    try:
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
