"""The peak memory of a command: run in a fresh process whose only child it is, so that
getrusage(RUSAGE_CHILDREN) of that process is the command's own peak resident set (one process
running several commands would keep the maximum over all of them). Shared by the benchmarks
that report peaks (perf-table2, perf-memory).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Mapping

# argv[1]: seconds before the command is killed ("inf": never); argv[2:]: the command. Prints the
# peak RSS (KiB) and the command's exit code, or "killed".
PEAK_WITHIN = "\n".join([
    "import resource, subprocess, sys",
    "run = subprocess.Popen(sys.argv[2:], stdout=subprocess.DEVNULL)",
    "limit = float(sys.argv[1])",
    "try:",
    "    code = run.wait(None if limit == float('inf') else limit)",
    "except subprocess.TimeoutExpired:",
    "    run.kill()",
    "    run.wait()",
    "    code = 'killed'",
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, code)",
])


def measured(argv: list[str], limit: float = float("inf"), env: Mapping[str, str] | None = None
             ) -> tuple[float, float, int | None, str]:
    """Wall seconds, peak RSS in MiB, exit code (None: killed past `limit` seconds, its peak then
    a lower bound) and standard error of `argv` run in a fresh process, with `env` added to this
    process's environment. A command that fails is a result too; one whose measuring process was
    itself ended (by a signal from elsewhere) has no peak (NaN) and that process's exit code."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", PEAK_WITHIN, str(limit), *argv], capture_output=True, text=True,
                          env=None if env is None else {**os.environ, **env})
    seconds, said = time.perf_counter() - start, done.stdout.split()
    if len(said) < 2:
        return seconds, float("nan"), done.returncode, done.stderr
    return seconds, int(said[-2]) / 1024.0, None if said[-1] == "killed" else int(said[-1]), done.stderr
