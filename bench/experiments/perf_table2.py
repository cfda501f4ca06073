"""Benchmark of the main job: `vslam-bench table2` with its defaults, three times into one fresh
cache: cold (nothing cached), warm (the observation stream and the estimator runs cached), and
warm with --recompute (the stream cached, every estimator run again): wall time and peak memory
(the largest resident set of any process it ran).

`python -m bench.experiments.perf_table2` writes results/perf_table2.md. Targets (issue): at most 3 minutes
cold, 1 minute warm, 4 GiB peak, on this 2-core machine; the --recompute run has no target of
its own and is shown so that the warm number cannot hide what the estimators cost.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.core.machine import machine_line
from bench.reports.files import write_report

TARGETS = {"cold": 180.0, "warm": 60.0}
RUNS = (("cold", ()), ("warm", ()), ("warm, --recompute", ("--recompute",)))
MEMORY_TARGET_MIB = 4096.0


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.experiments.perf_table2", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results") / "perf_table2.md")
    parser.add_argument("table2_args", nargs=argparse.REMAINDER, help="extra options for table2")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "bench", "table2", "--out", f"{tmp}/out", "--cache", f"{tmp}/cache",
                   *args.table2_args]
        for label, extra in RUNS:
            seconds, peak, code = timed(command + list(extra))
            rows.append((label, seconds, peak, code))
            print(f"perf_table2: {label} {seconds:.1f} s, peak {peak:.0f} MiB", file=sys.stderr)
    shown = "vslam-bench table2 " + " ".join(args.table2_args)
    lines = [
        "# Speed and memory of the main job", "",
        f"Command: `python -m bench.experiments.perf_table2{' ' + ' '.join(argv or []) if argv else ''}` "
        f"(runs `{shown.strip()}` three times into one fresh cache: cold, warm, warm with `--recompute`)  ",
        f"Machine: {machine_line()}", "",
        "| run | wall seconds | target | peak memory MiB | target | exit |",
        "|---|---|---|---|---|---|",
    ]
    for label, seconds, peak, code in rows:
        target = TARGETS.get(label)
        if target is None:
            ok = "none"
        else:
            ok = f"<= {target:.0f} s: " + ("met" if seconds <= target else f"missed by {seconds - target:.0f} s")
        mem = "met" if peak <= MEMORY_TARGET_MIB else "missed"
        lines.append(f"| {label} | {seconds:.1f} | {ok} | {peak:.0f} | "
                     f"<= {MEMORY_TARGET_MIB:.0f}: {mem} | {code} |")
    lines += ["", "Cold builds the observation stream (in parallel chunks) and runs every estimator; warm "
              "reads both from the cache (`.cache/streams`, `.cache/runs`: the runs are keyed by the stream "
              "hash and a fingerprint of the estimator's code, so they are the runs this code makes on this "
              "stream) and still writes the table, the figures and the Rerun recording; warm with "
              "`--recompute` runs every estimator again on the cached stream.", "",
              "Peak memory is the largest resident set of any one process of the run (the "
              "parent or a Monte Carlo worker), from getrusage(RUSAGE_CHILDREN) of a fresh process per run.", ""]
    write_report(args.out, "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
