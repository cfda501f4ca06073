"""The light ablation: every estimator's RMSE against light intensity, with the paper's light
filter on and off. The paper only speculates that its filter lowers the RMSE; this measures
whether and by how much.

Each (light, filter) pair is its own observation stream (cached by hash); each stream is run
over the same Monte Carlo odometry seeds. `run_sweep` returns a `Sweep`; `bench.reports.sweep`
writes it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from bench.frontend.scenario import Scenario
from bench.core.jobs import EstimatorSpec, run_all
from bench.core.run_cache import RunCache
from bench.experiments.table2 import Row, section, simulated_title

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
              workers: int | None = None, cache: RunCache | None = None, timeout: float | None = None) -> Sweep:
    """Every (light, filter) cell's rows; all cells' runs share one pool (and the run cache), each
    run limited to `timeout` seconds (None: no limit)."""
    base = base or Scenario()
    scenarios = [replace(base, light=light, use_filter=f) for light in lights for f in (True, False)]
    streams = [sc.stream() for sc in scenarios]
    seed_list = list(range(seeds))
    sources = [src for sc, st in zip(scenarios, streams) for src in sc.sources(st, seed_list)]
    labels = [f"light {sc.light:g} filter {'on' if sc.use_filter else 'off'} seed {s}"
              for sc in scenarios for s in seed_list]
    outcome = run_all(sources, names, cache=cache, workers=workers, timeout=timeout, label="sweep", names=labels)
    cells = []
    for k, (sc, stream) in enumerate(zip(scenarios, streams)):
        benchmarks = outcome.benchmarks[k * seeds : (k + 1) * seeds]
        rows = section(simulated_title(sc, seeds), "ground truth", seed_list, names, benchmarks).rows
        cells.append(Cell(sc.light, sc.use_filter, stream.config_hash[:16], stream.totals(), rows))
    return Sweep(tuple(cells), seeds, outcome.computed, outcome.cached, outcome.cache_notes)
