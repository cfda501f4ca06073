"""The light ablation: every estimator's RMSE against light intensity, with the paper's light
filter on and off. The paper only speculates that its filter lowers the RMSE; this measures
whether and by how much.

Each (light, filter) pair is its own observation stream (cached by hash); each stream is run
over the same Monte Carlo odometry seeds.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from bench.core.machine import machine_line
from bench.reports.files import save_figure
from bench.frontend.scenario import Scenario
from bench.core.jobs import EstimatorSpec, run_all, spec_name
from bench.core.run_cache import RunCache
from bench.experiments.table2 import Row, section, simulated_sources, simulated_title
from bench.reports.table2 import runs_text

DEFAULT_LIGHTS = (0.0, 0.5, 1.0, 2.0)


@dataclass(frozen=True)
class Cell:
    """One (light, filter) configuration's rows and the stream it ran on."""

    light: float
    use_filter: bool
    stream: str
    totals: dict
    rows: tuple[Row, ...]


@dataclass(frozen=True)
class Sweep:
    """Every cell, the seeds per cell, and where the runs came from (see `bench.core.jobs.Outcome`)."""

    cells: tuple[Cell, ...]
    seeds: int
    computed_runs: int
    cached_runs: int
    cache_notes: tuple[str, ...]


def run_sweep(names: list[EstimatorSpec], lights=DEFAULT_LIGHTS, seeds: int = 2, base: Scenario | None = None,
              workers: int | None = None, cache: RunCache | None = None) -> Sweep:
    """Every (light, filter) cell's rows; all cells' runs share one pool (and the run cache)."""
    base = base or Scenario()
    scenarios = [replace(base, light=light, use_filter=f) for light in lights for f in (True, False)]
    streams = [sc.stream() for sc in scenarios]
    seed_list = list(range(seeds))
    sources = [src for sc, st in zip(scenarios, streams) for src in simulated_sources(sc, st, seed_list)]
    labels = [f"light {sc.light:g} filter {'on' if sc.use_filter else 'off'} seed {s}"
              for sc in scenarios for s in seed_list]
    outcome = run_all(sources, names, cache=cache, workers=workers, label="sweep", names=labels)
    cells = []
    for k, (sc, stream) in enumerate(zip(scenarios, streams)):
        benchmarks = outcome.benchmarks[k * seeds : (k + 1) * seeds]
        rows = section(simulated_title(sc, seeds), "ground truth", seed_list, names, benchmarks).rows
        cells.append(Cell(sc.light, sc.use_filter, stream.config_hash[:16], stream.totals(), rows))
    return Sweep(tuple(cells), seeds, outcome.computed, outcome.cached, outcome.cache_notes)


def markdown(sweep: Sweep, specs: list[EstimatorSpec], command: str) -> str:
    names = [spec_name(s) for s in specs]
    cells, seeds = sweep.cells, sweep.seeds
    lines = ["# Light ablation: RMSE against light intensity, filter on and off", "",
             f"Command: `{command}`  ", f"Machine: {machine_line()}", "",
             f"Simulated building, {seeds} Monte Carlo seeds per cell (odometry noise), RMSE mean ± std "
             "against ground truth (m). Each cell names its observation stream.", "",
             runs_text(sweep.computed_runs, sweep.cached_runs, sweep.cache_notes), ""]
    lines.append("| light | filter | stream | observations | clutter | " + " | ".join(names) + " |")
    lines.append("|" + "---|" * (5 + len(names)))
    for c in cells:
        by = {r.name: r for r in c.rows}
        vals = []
        for n in names:
            r = by.get(n)
            if r is None or r.rmse_mean is None:
                vals.append("failed" if r is not None and r.failures else "n/a")
            else:
                vals.append(f"{r.rmse_mean:.3f} ± {r.rmse_std:.3f}")
        lines.append(f"| {c.light:g} | {'on' if c.use_filter else 'off'} | `{c.stream}` | "
                     f"{c.totals.get('matched', 0)} | {c.totals.get('clutter', 0)} | " + " | ".join(vals) + " |")
    lines.append("")
    lines.append("Effect of the filter (RMSE off minus on, m; positive means the filter helped):")
    lines.append("")
    lines.append("| light | " + " | ".join(names) + " |")
    lines.append("|" + "---|" * (1 + len(names)))
    for light in sorted({c.light for c in cells}):
        on = {r.name: r for c in cells if c.light == light and c.use_filter for r in c.rows}
        off = {r.name: r for c in cells if c.light == light and not c.use_filter for r in c.rows}
        diffs = []
        for n in names:
            a, b = on.get(n), off.get(n)
            ok = a is not None and b is not None and a.rmse_mean is not None and b.rmse_mean is not None
            diffs.append(f"{b.rmse_mean - a.rmse_mean:+.3f}" if ok else "n/a")
        lines.append(f"| {light:g} | " + " | ".join(diffs) + " |")
    return "\n".join(lines) + "\n"


def plot(cells: Sequence[Cell], specs: list[EstimatorSpec], path: Path) -> Path:
    names = [spec_name(s) for s in specs]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, n in enumerate(names):
        colour = f"C{i}"
        for use_filter, style in ((True, "-"), (False, "--")):
            pts = sorted((c.light, r.rmse_mean) for c in cells if c.use_filter == use_filter
                         for r in c.rows if r.name == n and r.rmse_mean is not None)
            if pts:
                ax.plot(*zip(*pts), style, marker="o", color=colour,
                        label=f"{n} ({'filter' if use_filter else 'no filter'})")
    ax.set_xlabel("light intensity (0 none, 1 strong office lighting, 2 glare)")
    ax.set_ylabel("RMSE (m)")
    ax.set_title("RMSE against light intensity")
    ax.legend(fontsize=7, ncol=2)
    return save_figure(fig, path)


def write_sweep(sweep: Sweep, names: list[str], out: Path, command: str) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    md = out / "light_ablation.md"
    md.write_text(markdown(sweep, names, command))
    js = out / "light_ablation.json"
    js.write_text(json.dumps({"command": command, "machine": machine_line(), **asdict(sweep)},
                             indent=2, default=float) + "\n")
    return [md, js, plot(sweep.cells, names, out / "light_ablation.png")]
