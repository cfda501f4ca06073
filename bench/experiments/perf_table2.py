"""Benchmark of the main job: `vslam-bench table2` with its defaults, three times into one fresh
cache: cold (nothing cached), warm (the observation stream and the estimator runs cached), and
warm with --recompute (the stream cached, every estimator run again): wall time and peak memory
(the largest resident set of any process it ran), and what the engine cost each run (its
`bench.core.engine.Ledger`, which it writes where LEDGER_VARIABLE says).

`run_perf_table2` returns a `PerfTable2Result`; `bench.reports.perf_table2` writes it to
results/perf_table2.md (`vslam-bench perf-table2`), against the targets.
"""

from __future__ import annotations

import json
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from bench.core.engine import LEDGER_VARIABLE
from bench.experiments.peak import measured

RUNS = (("cold", ()), ("warm", ()), ("warm, --recompute", ("--recompute",)))


def timed(argv: list[str], ledger: Path) -> tuple[float, float, int, float]:
    """Wall seconds, peak RSS in MiB, exit code (0, or 1: some estimator failed) and the
    engine's cost in seconds (0 if it ran nothing) of one run of `argv`; any other exit is the
    benchmark's failure."""
    ledger.unlink(missing_ok=True)
    seconds, peak, code, err = measured(argv, env={LEDGER_VARIABLE: str(ledger)})
    if code not in (0, 1):
        raise RuntimeError(f"{' '.join(argv)} exited {code}:\n{err[-2000:]}")
    lines = ledger.read_text().splitlines() if ledger.exists() else []
    return seconds, peak, code, sum(json.loads(line)["cost"] for line in lines)


@dataclass(frozen=True)
class Table2Run:
    """One run of table2: its label (RUNS), wall seconds, peak RSS (MiB), exit code (0, or 1:
    some estimator failed) and the engine's cost (seconds: `bench.core.engine.Ledger.cost`)."""

    label: str
    seconds: float
    peak_mib: float
    exit_code: int
    engine_seconds: float = 0.0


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
            runs.append(Table2Run(label, *timed(command + list(extra), Path(tmp) / "ledger.jsonl")))
            if on_run is not None:
                on_run(runs[-1])
    return PerfTable2Result(tuple(table2_args), tuple(runs))
