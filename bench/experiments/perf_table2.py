"""Benchmark of the main job: `vslam-bench table2` with its defaults, three times into one fresh
cache: cold (nothing cached), warm (the observation stream and the estimator runs cached), and
warm with --recompute (the stream cached, every estimator run again): wall time and peak memory
(the largest resident set of any process it ran).

`run_perf_table2` returns a `PerfTable2Result`; `bench.reports.perf_table2` writes it to
results/perf_table2.md (`vslam-bench perf-table2`), against the targets.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

RUNS = (("cold", ()), ("warm", ()), ("warm, --recompute", ("--recompute",)))


# Runs argv in a fresh process and prints its children's peak RSS, so that each run's peak is
# its own (getrusage(RUSAGE_CHILDREN) of one process keeps the maximum over all its runs).
PEAK_OF = ("import resource, subprocess, sys; done = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL); "
           "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(done.returncode)")


def timed(argv: list[str]) -> tuple[float, float, int]:
    """Wall seconds, peak RSS in MiB of the run's process tree, exit code of one run of `argv`."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", PEAK_OF, *argv], capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(argv)} exited {done.returncode}:\n{done.stderr[-2000:]}")
    return seconds, int(done.stdout.split()[-1]) / 1024.0, done.returncode


@dataclass(frozen=True)
class Table2Run:
    """One run of table2: its label (RUNS), wall seconds, peak RSS (MiB) and exit code (0, or 1:
    some estimator failed)."""

    label: str
    seconds: float
    peak_mib: float
    exit_code: int


@dataclass(frozen=True)
class PerfTable2Result:
    table2_args: tuple[str, ...]  # the options every run was given beyond --out and --cache
    runs: tuple[Table2Run, ...]


def run_perf_table2(table2_args: Sequence[str] = (), on_run: Callable[[Table2Run], None] | None = None
                    ) -> PerfTable2Result:
    """The three runs of RUNS of `python -m bench table2 *table2_args` into one fresh temporary
    cache and output folder (`on_run` is told each)."""
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "bench", "table2", "--out", f"{tmp}/out", "--cache", f"{tmp}/cache",
                   *table2_args]
        for label, extra in RUNS:
            runs.append(Table2Run(label, *timed(command + list(extra))))
            if on_run is not None:
                on_run(runs[-1])
    return PerfTable2Result(tuple(table2_args), tuple(runs))
