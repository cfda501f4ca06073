"""The command's name and exit codes, and how a command ends on failed rows or on a signal."""

from __future__ import annotations

import signal
import sys
from collections.abc import Iterable

PROG = "vslam-bench"
OK = 0  # everything ran
FAILED = 1  # some estimator failed (its row says why, the others finished), or the reference did
BAD_INPUT = 2  # bad input or options: one line on stderr, no traceback
BUG = 3  # an exception that is not the project's own: a bug, with its traceback
SIGNALLED = 128  # + the signal's number, as a shell reports it: 130 SIGINT (Ctrl-C), 143 SIGTERM
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)  # the user's decision to stop: one line, no traceback


def interrupted(signum: int, kept: str) -> int:
    """Say on one line that signal `signum` stopped the command and what it kept; its exit code."""
    print(f"{PROG}: interrupted by {signal.Signals(signum).name}" + (f"; {kept}" if kept else ""), file=sys.stderr)
    return SIGNALLED + signum


def failures(failed: Iterable[tuple[str, str]]) -> int:
    """Print each (estimator, reason) on stderr; FAILED if there was one, else OK."""
    code = OK
    for name, reason in failed:
        print(f"{PROG}: {name} failed: {reason}", file=sys.stderr)
        code = FAILED
    return code


def damaged(notes: Iterable[str]) -> None:
    """Print each run-cache entry found damaged or wrong (and so removed and made again) on
    stderr, as the stream cache prints its own."""
    for note in notes:
        print(f"run cache: {note}", file=sys.stderr)
