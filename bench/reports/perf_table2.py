"""results/perf_table2.md: the main job's three runs against the targets (issue): at most 3
minutes cold, 1 minute warm, 4 GiB peak, on this 2-core machine; the --recompute run has no
target of its own and is shown so that the warm number cannot hide what the estimators cost.
Presentation only: the numbers come from `bench.experiments.perf_table2`."""

from __future__ import annotations

from bench.core.machine import machine_line
from bench.experiments.perf_table2 import PerfTable2Result

TARGETS = {"cold": 180.0, "warm": 60.0}
MEMORY_TARGET_MIB = 4096.0
ENGINE_TARGET = 0.05  # the engine's cost, at most this share of the cold run (issue 13)


def markdown(result: PerfTable2Result, command: str) -> str:
    shown = "vslam-bench table2 " + " ".join(result.table2_args)
    lines = [
        "# Speed and memory of the main job", "",
        f"Command: `{command}` "
        f"(runs `{shown.strip()}` three times into one fresh cache: cold, warm, warm with `--recompute`)  ",
        f"Machine: {machine_line()}", "",
        "| run | wall seconds | target | peak memory MiB | target | engine's cost s | of the wall | exit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run in result.runs:
        target = TARGETS.get(run.label)
        if target is None:
            ok = "none"
        else:
            ok = f"<= {target:.0f} s: " + ("met" if run.seconds <= target else f"missed by {run.seconds - target:.0f} s")
        mem = "met" if run.peak_mib <= MEMORY_TARGET_MIB else "missed"
        lines.append(f"| {run.label} | {run.seconds:.1f} | {ok} | {run.peak_mib:.0f} | "
                     f"<= {MEMORY_TARGET_MIB:.0f}: {mem} | {run.engine_seconds:.1f} | "
                     f"{run.engine_seconds / run.seconds:.1%} | {run.exit_code} |")
    cold = next((r for r in result.runs if r.label == "cold"), None)
    if cold is not None:
        share = cold.engine_seconds / cold.seconds
        verdict = "met" if share <= ENGINE_TARGET else f"missed by {share - ENGINE_TARGET:.1%}"
        lines += ["", f"Target: the engine costs at most {ENGINE_TARGET:.0%} of the cold run: **{verdict}** "
                  f"({cold.engine_seconds:.1f} s of {cold.seconds:.1f} s, {share:.1%})."]
    lines += ["", "Cold builds the observation stream (in parallel chunks) and runs every estimator; warm "
              "reads both from the cache (`.cache/streams`, `.cache/runs`: the runs are keyed by the stream "
              "hash and a fingerprint of the estimator's code, so they are the runs this code makes on this "
              "stream) and still writes the table, the figures and the Rerun recording; warm with "
              "`--recompute` runs every estimator again on the cached stream.", "",
              "The engine's cost (`bench.core.engine.Ledger`, which each run writes where "
              "VSLAM_BENCH_ENGINE_LEDGER says) is the wall time Dask adds: starting the LocalCluster, "
              "pickling the data sets and handing the tasks over in the command's process, plus the "
              "workers' unpickling and their idle time between two tasks while tasks were waiting, "
              "divided among the workers.", "",
              "Peak memory is the largest resident set of any one process of the run (the "
              "parent or a Monte Carlo worker), from getrusage(RUSAGE_CHILDREN) of a fresh process per run.", ""]
    return "\n".join(lines)
