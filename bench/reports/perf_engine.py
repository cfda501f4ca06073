"""results/engine.md: the demonstration sweep on the LocalCluster, its runs per minute with one
and two workers, the scaling efficiency against the target (>= 90 % at two workers, issue 13)
and the engine's account of its own cost. Presentation only: the numbers come from
`bench.experiments.perf_engine`."""

from __future__ import annotations

import statistics

from bench.core.machine import machine_line
from bench.experiments.perf_engine import PerfEngineResult, SweepTiming

EFFICIENCY_TARGET = 0.90


def _cost(t: SweepTiming) -> float:
    """The engine's cost inside the timed wall (the cluster started before the clock)."""
    return t.ledger.cost - t.ledger.starting


def markdown(result: PerfEngineResult, command: str) -> str:
    runs = result.timings[0].runs
    repeats = len(result.of(1))
    lines = [
        "# The engine: a demonstration sweep on the LocalCluster", "",
        f"Command: `{command}`  ",
        f"Machine: {machine_line()}", "",
        f"The sweep (`run_sweep`, every run made again): the first {result.steps} steps of the simulated "
        f"building at light {', '.join(f'{x:g}' for x in result.lights)}, the light filter on and off, "
        f"{result.seeds} Monte Carlo seeds, estimators {', '.join(result.estimators)}: {runs} runs, the same "
        "runs for every worker count; the observation streams were built before the clock started, and "
        f"so was the cluster. Each worker count swept {repeats} time{'s' if repeats > 1 else ''}, the counts "
        "taking turns; the rates are the medians, the efficiency that of the medians.", "",
        "| workers | runs per sweep | sweeps | median wall s | median runs per minute | scaling efficiency | "
        "median engine's cost in the wall s | of the wall |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n in result.workers:
        done = result.of(n)
        wall, cost = statistics.median(t.seconds for t in done), statistics.median(_cost(t) for t in done)
        efficiency = "1 (the reference)" if n == 1 else f"{result.efficiency(n):.0%}"
        lines.append(f"| {n} | {runs} | {len(done)} | {wall:.1f} | {result.rate(n):.0f} | {efficiency} | "
                     f"{cost:.1f} | {cost / wall:.1%} |")
    if 2 in result.workers:
        e = result.efficiency(2)
        verdict = "met" if e >= EFFICIENCY_TARGET else f"missed by {EFFICIENCY_TARGET - e:.0%}"
        lines += ["", f"Target: scaling efficiency >= {EFFICIENCY_TARGET:.0%} at 2 workers: **{verdict}** ({e:.1%})."]
    if result.plain and 2 in result.workers:
        ceiling = result.plain_efficiency(2)
        lines += ["", "The same runs without the engine (`run_plain`: each of n plain processes, started before the clock, "
                  "runs its share of the data sets in one go), medians: "
                  + ", ".join(f"{n} process{'es' if n > 1 else ''} {result.plain_rate(n):.0f} runs per minute"
                              for n in result.workers)
                  + f"; what this machine itself allows two processes at once is **{ceiling:.1%}**, and the engine's "
                  f"efficiency is {result.efficiency(2) / ceiling:.1%} of that.", "",
                  "| repeat | processes | runs | wall s | runs per minute |", "|---|---|---|---|---|"]
        lines += [f"| {p.repeat + 1} | {p.workers} | {p.runs} | {p.seconds:.1f} | {p.per_minute:.0f} |" for p in result.plain]
    lines += ["", "Every sweep, in the order they ran, with the engine's cost (`bench.core.engine.Ledger`) in "
              "seconds:", "",
              "| sweep | workers | runs | failed | wall s | runs per minute | starting the cluster | "
              "handing over (pickling, submitting) | workers unpickling | workers idle between runs | "
              "the runs' own work |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, t in enumerate(result.timings, start=1):
        g = t.ledger
        lines.append(f"| {k} | {t.workers} | {t.runs} | {t.failed} | {t.seconds:.1f} | {t.per_minute:.0f} | "
                     f"{g.starting:.2f} | {g.handing_over:.2f} | {g.unpickling:.2f} | {g.idle:.2f} | {g.working:.1f} |")
    lines += ["", "The engine's cost is the wall time it adds: starting the cluster and handing the tasks "
              "over (this process), plus the workers' unpickling of the data sets and their idle time "
              "between two runs while runs were waiting, divided among the workers; starting the cluster is "
              "outside the timed wall here, and left out of it. The rest of the wall that the runs' work divided among the workers "
              "does not explain is this process's own serial work (building each seed's data set, the "
              "statistics of every cell) and the last runs' imbalance.", ""]
    return "\n".join(lines)
