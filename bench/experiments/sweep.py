"""The light ablation: every estimator's RMSE against light intensity, with the paper's light
filter on and off, under one or several outlier policies. The paper only speculates that its
filter lowers the RMSE; this measures whether and by how much, and what each policy makes of it.

Each (light, filter) pair is its own observation stream (cached by hash); each stream is run
over the same Monte Carlo odometry seeds under each policy. `run_sweep` returns a `Sweep`; `bench.reports.sweep`
writes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

from bench.core.association import GIVEN, fed_through
from bench.core.jobs import EstimatorSpec, run_all
from bench.core.metrics import Evaluation
from bench.core.relative_error import RelativeError
from bench.core.run_cache import RunCache
from bench.core.runner import Benchmark, evaluate
from bench.data import SpecSource
from bench.experiments.seed_statistics import Paired
from bench.experiments.table2 import Row, Section, section, simulated_title
from bench.frontend.scenario import Scenario
from estimators.robust import DEFAULT, Robust

DEFAULT_LIGHTS = (0.0, 0.5, 1.0, 2.0)
BUILDING = "building"  # the simulated building's name as a data set of a grid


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
class RunRecord:
    """One run as a row of the tidy long-format table (every axis a column, then its metrics):
    the data set ("building" for the simulated one), its light, filter and seed (None for a data
    set read from a file), the estimator, the outlier policy of the run (`robust`: what the row
    ran under, e.g. "ignored") and of its cell (`policy`), and what `bench.core.runner.evaluate`
    measured (None where it does not apply, every metric None after a failure) after `alignment`,
    with one `RelativeError` per RPE distance asked for (`flat` spreads them into columns)."""

    dataset: str
    light: float | None
    filter: bool | None
    seed: int | None
    estimator: str
    policy: str
    robust: str
    ok: bool
    error: str
    stream_hash: str
    reference: str
    rmse: float | None
    max_error_x: float | None
    max_error_y: float | None
    landmark_rmse: float | None
    nees: float | None
    online_nees: float | None
    nis: float | None
    seconds: float | None
    alignment: str = "none"
    rpe: tuple[RelativeError, ...] = ()

    def flat(self) -> dict:
        """The record as one flat row of the tidy table: each RPE distance d its columns
        rpe_<d>m_translation, rpe_<d>m_rotation_deg and rpe_<d>m_pairs in place of `rpe`."""
        row = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "rpe"}
        for e in self.rpe:
            row |= {f"rpe_{e.distance:g}m_translation": e.translation, f"rpe_{e.distance:g}m_rotation_deg": e.rotation,
                    f"rpe_{e.distance:g}m_pairs": e.pairs}
        return row


def records_of(bench: Benchmark, dataset: str, policy: str, light: float | None = None, use_filter: bool | None = None,
               seed: int | None = None, evaluation: Evaluation = Evaluation()) -> list[RunRecord]:
    """Every run of one benchmark as `RunRecord`s, measured under `evaluation`."""
    out = []
    for r in bench.results:
        m = evaluate(r, bench.reference, evaluation)
        out.append(RunRecord(dataset, light, use_filter, seed, r.name, policy, r.robust, r.ok, r.error or "",
                             bench.stream_hash, bench.reference_text, m.rmse, m.max_error_x, m.max_error_y,
                             m.landmark_rmse, m.nees, m.online_nees, m.nis, m.seconds, m.alignment, m.rpe))
    return out


@dataclass(frozen=True)
class Sweep:
    """Every cell, the seeds per cell, every run as a `RunRecord`, and where the runs came from
    (see `bench.core.jobs.Outcome`); `datasets`: the rows of each data set read from a file, by
    (data set, policy)."""

    cells: tuple[Cell, ...]
    seeds: int
    computed_runs: int
    cached_runs: int
    cache_notes: tuple[str, ...]
    records: tuple[RunRecord, ...] = ()
    datasets: tuple[tuple[str, str, Section], ...] = ()
    evaluation: Evaluation = Evaluation()  # the alignment and RPE distances every row is measured under
    association: str = GIVEN  # the associator every row was fed through, or the given ids


def run_sweep(names: list[EstimatorSpec], lights=DEFAULT_LIGHTS, seeds: int = 2, base: Scenario | None = None,
              workers: int | None = None, cache: RunCache | None = None, timeout: float | None = None,
              policies: Sequence[Robust] = (DEFAULT,), filters: Sequence[bool] = (True, False),
              datasets: Sequence[str] = (), evaluation: Evaluation = Evaluation(), association: str = GIVEN) -> Sweep:
    """Every (light, filter, policy) cell's rows, and each data set of `datasets` (loader specs,
    `bench.data.load`) under each policy, measured under `evaluation`; each policy's runs share
    one pool (and all the run cache), each run limited to `timeout` seconds (None: no limit).
    With no light, only the data sets run. With an `association` other than GIVEN every row is
    fed through that associator (`bench.core.association.fed_through`; the building's clutter
    included)."""
    base = base or Scenario()
    scenarios = [replace(base, light=light, use_filter=f) for light in lights for f in filters]
    streams = [sc.stream() for sc in scenarios]
    seed_list = list(range(seeds))
    sources = [src for sc, st in zip(scenarios, streams) for src in sc.sources(st, seed_list, association != GIVEN)]
    sources += [SpecSource(d) for d in datasets]
    labels = [f"light {sc.light:g} filter {'on' if sc.use_filter else 'off'} seed {s}"
              for sc in scenarios for s in seed_list] + list(datasets)
    cells, computed, cached, notes, records, files = [], 0, 0, [], [], []
    for robust in policies:
        specs = names if association == GIVEN else fed_through(names, association, robust)
        outcome = run_all(sources, specs, cache=cache, workers=workers, timeout=timeout, label=f"sweep {robust}",
                          names=labels, robust=robust)
        computed, cached = computed + outcome.computed, cached + outcome.cached
        notes = list(outcome.cache_notes)  # the cache's list, over every policy so far
        for k, (sc, stream) in enumerate(zip(scenarios, streams)):
            benchmarks = outcome.benchmarks[k * seeds : (k + 1) * seeds]
            sec = section(simulated_title(sc, seeds), "ground truth", seed_list, specs, benchmarks, evaluation)
            cells.append(Cell(sc.light, sc.use_filter, str(robust), stream.config_hash[:16], stream.totals(), sec.rows,
                              sec.against_paper))
            for seed, bench in zip(seed_list, benchmarks):
                records += records_of(bench, BUILDING, str(robust), sc.light, sc.use_filter, seed, evaluation)
        for d, bench in zip(datasets, outcome.benchmarks[len(scenarios) * seeds:]):
            files.append((d, str(robust), section(d, bench.reference_text, [0], specs, [bench], evaluation)))
            records += records_of(bench, d, str(robust), evaluation=evaluation)
    return Sweep(tuple(cells), seeds, computed, cached, tuple(notes), tuple(records), tuple(files), evaluation,
                 association)
