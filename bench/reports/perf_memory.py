"""results/memory.md: the peak memory of `vslam-bench run` per estimator against the number of
steps, and the target of issue 11 (200,000 steps under 300 MB for the filters; the smoothers'
GTSAM graphs have none). Presentation only: the numbers come from `bench.experiments.perf_memory`."""

from __future__ import annotations

import math

from bench.core.machine import machine_line
from bench.experiments.perf_memory import FLOOR_STEPS, IMPORTS, MemoryRun, PerfMemoryResult, run_command

TARGET_STEPS = 200_000
TARGET_MIB = 300e6 / 2**20  # 300 MB
TARGETED = ("ekf", "ckf", "srckf")  # the filters; a smoother's graph grows with its steps by design


def _peak(run: MemoryRun, limit: float) -> str:
    if run.exit_code is None:
        return f">= {run.peak_mib:.0f} (killed after {limit:.0f} s)"
    peak = "n/a" if math.isnan(run.peak_mib) else f"{run.peak_mib:.0f}"
    return peak + ("" if run.exit_code == 0 else f" (exit {run.exit_code})")


def _target(result: PerfMemoryResult, estimator: str) -> str:
    run = result.run(estimator, TARGET_STEPS)
    if estimator not in TARGETED:
        return "none (a smoother)"
    if run is None or run.exit_code is None:
        return f"not measured ({TARGET_STEPS:,} steps {'not run' if run is None else 'killed'})"
    verdict = "met" if run.peak_mib <= TARGET_MIB else f"missed by {run.peak_mib - TARGET_MIB:.0f} MiB"
    return f"<= {TARGET_MIB:.0f} MiB at {TARGET_STEPS:,} steps: {verdict}"


def markdown(result: PerfMemoryResult, command: str) -> str:
    sizes = (FLOOR_STEPS, *result.sizes)
    shown = " ".join(run_command("FILE", "NAME", "OUT")[1:]).replace(" --out OUT", "")
    lines = [
        "# Memory of a long run", "",
        f"Command: `{command}` (runs `python {shown}` in a fresh process per estimator and file)  ",
        f"Machine: {machine_line()}", "",
        "Data: simulated DLR files with their truth (`bench.experiments.perf_memory.long_run`): laps of a "
        "20 m x 10 m loop in 0.1 m steps among 25 landmarks, up to 3 sightings a step, so the map stays the "
        "same and only the steps grow. Peak memory is the largest resident set of the process "
        "(getrusage(RUSAGE_CHILDREN) of a fresh process per run), in MiB; the estimator runs alone, "
        "against the truth (no batch reference).", "",
        "| estimator | " + " | ".join(f"peak MiB, {n:,} steps" for n in sizes)
        + " | bytes per step | seconds | target |",
        "|---|" + "---|" * len(sizes) + "---|---|---|",
    ]
    for estimator in result.estimators:
        runs = [result.run(estimator, n) for n in sizes]
        peaks = [_peak(r, result.limit) for r in runs]
        per_step = result.bytes_per_step(estimator)
        seconds = " / ".join(f"{r.seconds:.0f}" for r in runs)
        lines.append(f"| {estimator} | {' | '.join(peaks)} | {'n/a' if per_step is None else f'{per_step:.0f}'} | "
                     f"{seconds} | {_target(result, estimator)} |")
    recorded = [r for r in result.runs if r.recording]
    lines += [
        "",
        f"The {FLOOR_STEPS}-step column is the floor: the interpreter, the imports and the estimator's start-up. "
        f"The imports alone (`python -c \"{IMPORTS}\"`, what every command loads first) peak at "
        f"{result.imports_mib:.0f} MiB. Bytes per step: the peak's growth per step between the two longest "
        "files, what a step costs from the file's line to the written results (the data set's arrays, the "
        "estimator's own history, the recorded pose covariances, the trajectory files being formatted). "
        f"A run still going after {result.limit:.0f} s is killed: its peak is the peak so far.",
    ]
    if recorded:
        said = [f"{r.peak_mib:.0f} MiB on {r.steps:,} steps ({r.seconds:.0f} s; "
                f"{_peak(result.run(r.estimator, r.steps), result.limit)} MiB without it)" for r in recorded]
        lines += ["", f"With the Rerun recording (`run` without `--no-rerun`), {recorded[0].estimator} peaks at "
                  f"{' and '.join(said)}: the recording thins a long run's paths and pose ellipses to fixed budgets "
                  "and sends its per-step columns in parts (`bench.recordings.rerun`), so it too grows linearly."]
    return "\n".join(lines) + "\n"
