"""results/engine.md: the demonstration sweep on the LocalCluster, its runs per minute with one
and two workers, the scaling efficiency against the target (>= 90 % at two workers, issue 13)
and the engine's account of its own cost. Presentation only: the numbers come from
`bench.experiments.perf_engine`."""

from __future__ import annotations

from bench.core.machine import machine_line
from bench.experiments.perf_engine import PerfEngineResult

EFFICIENCY_TARGET = 0.90


def markdown(result: PerfEngineResult, command: str) -> str:
    runs = result.timings[0].runs
    lines = [
        "# The engine: a demonstration sweep on the LocalCluster", "",
        f"Command: `{command}`  ",
        f"Machine: {machine_line()}", "",
        f"The sweep (`run_sweep`, every run made again): the first {result.steps} steps of the simulated "
        f"building at light {', '.join(f'{x:g}' for x in result.lights)}, the light filter on and off, "
        f"{result.seeds} Monte Carlo seeds, estimators {', '.join(result.estimators)}: {runs} runs, the same "
        "runs for every worker count; the observation streams were built before the clock started, and "
        "so was the cluster.", "",
        "| workers | runs | failed | wall s | runs per minute | scaling efficiency | engine's cost in the wall s | "
        "of the wall |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t in result.timings:
        efficiency = "1 (the reference)" if t.workers == 1 else f"{result.efficiency(t.workers):.0%}"
        lines.append(f"| {t.workers} | {t.runs} | {t.failed} | {t.seconds:.1f} | {t.per_minute:.0f} | {efficiency} | "
                     f"{t.ledger.cost - t.ledger.starting:.1f} | {(t.ledger.cost - t.ledger.starting) / t.seconds:.1%} |")
    two = [t for t in result.timings if t.workers == 2]
    if two:
        e = result.efficiency(2)
        verdict = "met" if e >= EFFICIENCY_TARGET else f"missed by {EFFICIENCY_TARGET - e:.0%}"
        lines += ["", f"Target: scaling efficiency >= {EFFICIENCY_TARGET:.0%} at 2 workers: **{verdict}** ({e:.1%})."]
    lines += ["", "The engine's cost (`bench.core.engine.Ledger`), in seconds:", "",
              "| workers | starting the cluster | handing over (pickling, submitting) | workers unpickling | "
              "workers idle between runs | the runs' own work |",
              "|---|---|---|---|---|---|"]
    for t in result.timings:
        g = t.ledger
        lines.append(f"| {t.workers} | {g.starting:.2f} | {g.handing_over:.2f} | {g.unpickling:.2f} | {g.idle:.2f} | "
                     f"{g.working:.1f} |")
    lines += ["", "The engine's cost is the wall time it adds: starting the cluster and handing the tasks "
              "over (this process), plus the workers' unpickling of the data sets and their idle time "
              "between two runs while runs were waiting, divided among the workers; starting the cluster is "
              "outside the timed wall here, and left out of it. The rest of the wall that the runs' work divided among the workers "
              "does not explain is this process's own serial work (building each seed's data set, the "
              "statistics of every cell) and the last runs' imbalance.", ""]
    return "\n".join(lines)
