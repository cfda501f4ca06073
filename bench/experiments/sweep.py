"""The light ablation: every estimator's RMSE against light intensity, with the paper's light
filter on and off, under one or several outlier policies. The paper only speculates that its
filter lowers the RMSE; this measures whether and by how much, and what each policy makes of it.

Each (light, filter) pair is its own observation stream (cached by hash); each stream is run
over the same Monte Carlo odometry seeds under each policy. `run_sweep` returns a `Sweep`; `bench.reports.sweep`
writes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from bench.frontend.scenario import Scenario
from bench.core.jobs import EstimatorSpec, run_all
from bench.core.run_cache import RunCache
from bench.experiments.seed_statistics import Paired
from bench.experiments.table2 import Row, section, simulated_title
from estimators.robust import DEFAULT, Robust

DEFAULT_LIGHTS = (0.0, 0.5, 1.0, 2.0)


@dataclass(frozen=True)
class Cell:
    """One (light, filter, outlier policy) configuration's rows and the stream it ran on."""

    light: float
    use_filter: bool
    robust: str
    stream: str
    totals: dict
    rows: tuple[Row, ...]
    against_paper: tuple[Paired, ...] = ()  # each row against the paper's EKF (`bench.experiments.table2.against`)


@dataclass(frozen=True)
class Sweep:
    """Every cell, the seeds per cell, and where the runs came from (see `bench.core.jobs.Outcome`)."""

    cells: tuple[Cell, ...]
    seeds: int
    computed_runs: int
    cached_runs: int
    cache_notes: tuple[str, ...]


def run_sweep(names: list[EstimatorSpec], lights=DEFAULT_LIGHTS, seeds: int = 2, base: Scenario | None = None,
              workers: int | None = None, cache: RunCache | None = None, timeout: float | None = None,
              policies: Sequence[Robust] = (DEFAULT,)) -> Sweep:
    """Every (light, filter, policy) cell's rows; each policy's runs share one pool (and all the
    run cache), each run limited to `timeout` seconds (None: no limit)."""
    base = base or Scenario()
    scenarios = [replace(base, light=light, use_filter=f) for light in lights for f in (True, False)]
    streams = [sc.stream() for sc in scenarios]
    seed_list = list(range(seeds))
    sources = [src for sc, st in zip(scenarios, streams) for src in sc.sources(st, seed_list)]
    labels = [f"light {sc.light:g} filter {'on' if sc.use_filter else 'off'} seed {s}"
              for sc in scenarios for s in seed_list]
    cells, computed, cached, notes = [], 0, 0, []
    for robust in policies:
        outcome = run_all(sources, names, cache=cache, workers=workers, timeout=timeout, label=f"sweep {robust}",
                          names=labels, robust=robust)
        computed, cached = computed + outcome.computed, cached + outcome.cached
        notes = list(outcome.cache_notes)  # the cache's list, over every policy so far
        for k, (sc, stream) in enumerate(zip(scenarios, streams)):
            benchmarks = outcome.benchmarks[k * seeds : (k + 1) * seeds]
            sec = section(simulated_title(sc, seeds), "ground truth", seed_list, names, benchmarks)
            cells.append(Cell(sc.light, sc.use_filter, str(robust), stream.config_hash[:16], stream.totals(), sec.rows,
                              sec.against_paper))
    return Sweep(tuple(cells), seeds, computed, cached, tuple(notes))
