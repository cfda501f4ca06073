"""The command's name and exit codes, and how a command ends on failed rows."""

from __future__ import annotations

import sys
from collections.abc import Iterable

PROG = "vslam-bench"
OK = 0  # everything ran
FAILED = 1  # some estimator failed: its row says why, the others finished
BAD_INPUT = 2  # bad input or options: one line on stderr, no traceback
BUG = 3  # an exception that is not the project's own: a bug, with its traceback


def failures(failed: Iterable[tuple[str, str]]) -> int:
    """Print each (estimator, reason) on stderr; FAILED if there was one, else OK."""
    code = OK
    for name, reason in failed:
        print(f"{PROG}: {name} failed: {reason}", file=sys.stderr)
        code = FAILED
    return code
