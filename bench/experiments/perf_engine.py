"""Benchmark of the engine (issue 13): a demonstration sweep of at least 500 estimator runs on
a LocalCluster of one worker, then of two, the same runs each time: runs per minute, the scaling
efficiency (the rate with two workers over twice the rate with one; the target is >= 90 %) and
the engine's own account of its cost (`bench.core.engine.Ledger`).

The sweep is `bench.experiments.sweep.run_sweep` itself, on the first `steps` steps of the
simulated building: every light of `lights` with the light filter on and off, `seeds` Monte
Carlo seeds and the estimators of `estimators`, every run made again (no run cache). The
observation streams are built first, apart from the timing. Even one worker's runs go to the
cluster (`engine.session(in_process=False)`), so both rates are the cluster's. The sweeps are
repeated, the worker counts taking turns, and the efficiency is that of the median rates: on a
shared machine two pairs of sweeps in a row gave 106 % and 100 %. Each repeat also runs the same
runs without the engine (`Plain`): each of n plain processes, started and warmed before the
clock, runs its share of the data sets in one go, so its efficiency is what the machine itself
allows n processes at once, the ceiling of the engine's.

`run_perf_engine` returns a `PerfEngineResult`; `bench.reports.perf_engine` writes it to
results/engine.md (`vslam-bench perf-engine`).
"""

from __future__ import annotations

import concurrent.futures
import itertools
import multiprocessing
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from bench.core import engine
from bench.core.engine import Ledger
from bench.core.run_cache import RunCache
from bench.core.jobs import run_job
from bench.experiments.sweep import run_sweep
from bench.frontend.scenario import Scenario, SeedSource
from estimators.robust import DEFAULT

ESTIMATORS = ("ekf", "ckf", "ekf-fej", "srckf", "isam2")
LIGHTS = (0.0, 1.0, 2.0)
SEEDS = 17  # 3 lights x 2 filter settings x 17 seeds x 5 estimators = 510 runs
STEPS = 200
WORKERS = (1, 2)
REPEATS = 3


class _Rate:
    """The runs per minute of a timing with `runs` runs in `seconds` (its own fields)."""

    @property
    def per_minute(self) -> float:
        return 60.0 * self.runs / self.seconds


@dataclass(frozen=True)
class SweepTiming(_Rate):
    """One timed sweep: its repeat (0-based), workers, runs, failed runs, wall seconds and the
    engine's ledger."""

    repeat: int
    workers: int
    runs: int
    failed: int
    seconds: float
    ledger: Ledger


@dataclass(frozen=True)
class Plain(_Rate):
    """The same runs in `workers` plain processes, no engine: the repeat, the wall seconds."""

    repeat: int
    workers: int
    runs: int
    seconds: float


def _warm() -> None:
    """Loads what a run needs (a plain process's imports are outside its timing)."""
    import estimators.registry  # noqa: F401
    import gtsam  # noqa: F401


def _run_share(sources: Sequence[SeedSource], estimators: Sequence[str]) -> int:
    """Every estimator on each data set of `sources`, one after the other, in this process, as
    the sweep runs each (`run_job`, the default outlier policy)."""
    for source in sources:
        data = source.dataset()
        for spec in estimators:
            run_job(data, spec, DEFAULT, "never")
    return len(sources) * len(estimators)


def run_plain(sources: Sequence[SeedSource], estimators: Sequence[str], workers: int, repeat: int = 0) -> Plain:
    """The runs of every estimator on every source in `workers` plain processes (spawned and
    warmed first), each taking every workers-th data set, timed from the hand-over to the last end."""
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=engine.single_threaded) as pool:
        for done in [pool.submit(_warm) for _ in range(workers)]:
            done.result()
        start = time.perf_counter()
        runs = sum(f.result() for f in [pool.submit(_run_share, sources[k::workers], estimators)
                                        for k in range(workers)])
        return Plain(repeat, workers, runs, time.perf_counter() - start)


def _median_rate(timings: Sequence[SweepTiming | Plain], workers: int) -> float:
    return statistics.median(t.per_minute for t in timings if t.workers == workers)


@dataclass(frozen=True)
class PerfEngineResult:
    estimators: tuple[str, ...]
    lights: tuple[float, ...]
    seeds: int
    steps: int
    timings: tuple[SweepTiming, ...]  # every repeat's, in the order they ran
    plain: tuple[Plain, ...] = ()  # the same runs without the engine, every repeat's

    def plain_rate(self, workers: int) -> float:
        """The median runs per minute of `workers` plain processes."""
        return _median_rate(self.plain, workers)

    def plain_efficiency(self, workers: int) -> float:
        """What the machine allows: `plain_rate(workers)` over `workers` times `plain_rate(1)`."""
        return self.plain_rate(workers) / (workers * self.plain_rate(1))

    @property
    def workers(self) -> tuple[int, ...]:
        return tuple(dict.fromkeys(t.workers for t in self.timings))

    def of(self, workers: int) -> list[SweepTiming]:
        return [t for t in self.timings if t.workers == workers]

    def rate(self, workers: int) -> float:
        """The median runs per minute with `workers` workers."""
        return _median_rate(self.timings, workers)

    def efficiency(self, workers: int) -> float:
        """The median rate with `workers` workers over `workers` times the median rate with one."""
        return self.rate(workers) / (workers * self.rate(1))


def run_perf_engine(estimators: Sequence[str] = ESTIMATORS, lights: Sequence[float] = LIGHTS, seeds: int = SEEDS,
                    steps: int = STEPS, workers: Sequence[int] = WORKERS, repeats: int = REPEATS,
                    on_timing: Callable[[SweepTiming], None] | None = None,
                    on_plain: Callable[[Plain], None] | None = None) -> PerfEngineResult:
    """The sweep once per worker count of `workers` (the first must be 1), `repeats` times over,
    timed."""
    if not workers or workers[0] != 1:
        raise ValueError(f"the worker counts must start with 1 (the rate efficiency is measured against), got {workers}")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    timings, plain = [], []
    with tempfile.TemporaryDirectory() as tmp:
        base = Scenario(cache_dir=Path(tmp) / "streams", max_steps=steps)
        sources = []
        for light in lights:  # the streams first, apart from the timing
            for use_filter in (True, False):
                scenario = replace(base, light=light, use_filter=use_filter)
                sources += scenario.sources(scenario.stream(quiet=True), range(seeds))
        for repeat, n in itertools.product(range(repeats), workers):
            with engine.session(in_process=False) as cluster:
                cluster.grow(n)
                cluster.client  # started before the clock: its start-up is in the ledger, not the rate
                start = time.perf_counter()
                sweep = run_sweep(list(estimators), lights, seeds, base, workers=n, cache=RunCache(None))
                seconds = time.perf_counter() - start
                ledger = replace(cluster.ledger)
            records = sweep.records
            timing = SweepTiming(repeat, n, len(records), sum(1 for r in records if not r.ok), seconds, ledger)
            timings.append(timing)
            if on_timing is not None:
                on_timing(timing)
            if n == workers[-1]:  # the repeat's sweeps done: the same runs without the engine
                for m in workers:
                    plain.append(run_plain(sources, estimators, m, repeat))
                    if on_plain is not None:
                        on_plain(plain[-1])
    return PerfEngineResult(tuple(estimators), tuple(lights), seeds, steps, tuple(timings), tuple(plain))
