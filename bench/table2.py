"""The paper's Table 2 under identical conditions: every estimator on ONE observation stream of
the simulated building, over Monte Carlo seeds (run in parallel processes), then on Victoria
Park against the batch optimum, with the paper's own numbers beside ours.

Results are objects (`Table2`, `Row`); `bench.table2_report` turns them into files.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from bench.datasets import load
from bench.frontend import Stream
from bench.metrics import nees_bounds
from bench.runner import Benchmark, Factory, evaluate, run_estimators
from bench.simulation import Scenario

# Table 2 of the paper (m). The CKF and SRCKF values come from another paper (Li et al. 2017,
# an underwater robot), so the paper itself says the conditions differ.
PAPER_RMSE = {"ekf": 0.13, "ckf": 0.19, "srckf": 0.15}
DEFAULT_SEEDS = 5
EstimatorSpec = str | tuple[str, Factory]  # a registry name, or (name, factory)


@dataclass(frozen=True)
class Row:
    """One estimator over the seeds it ran on; failures lists 'seed s: reason'."""

    name: str
    runs: int
    failures: tuple[str, ...]
    rmse_mean: float | None
    rmse_std: float | None
    max_error_x: float | None
    max_error_y: float | None
    landmark_rmse: float | None
    nees: float | None
    nees_bounds: tuple[float, float] | None
    seconds: float | None
    paper_rmse: float | None

    @property
    def ok(self) -> bool:
        return not self.failures


@dataclass(frozen=True)
class Section:
    """One data set's rows: the stream hashes they saw and the reference they were measured on."""

    title: str
    stream_hashes: tuple[str, ...]
    reference: str
    seeds: tuple[int, ...]
    rows: tuple[Row, ...]
    note: str = ""


@dataclass(frozen=True)
class Table2:
    simulated: Section
    victoria_park: Section | None
    observation_stream: str
    stream_totals: dict
    light: float
    use_filter: bool


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def summarise(name: str, benchmarks: list[tuple[int, Benchmark]]) -> Row:
    """Aggregate one estimator's results over seeds."""
    failures, metrics, n_poses = [], [], 0
    for seed, bench in benchmarks:
        result = next((r for r in bench.results if r.name == name), None)
        if result is None:
            continue
        if not result.ok:
            failures.append(f"seed {seed}: {result.error}")
            continue
        metrics.append(evaluate(result, bench.reference))
        n_poses += bench.n_steps + 1
    rmse = [m.rmse for m in metrics if m.rmse is not None]
    nees = [m.nees for m in metrics if m.nees is not None]
    return Row(
        name=name,
        runs=len(metrics),
        failures=tuple(failures),
        rmse_mean=_mean(rmse),
        rmse_std=float(np.std(rmse)) if rmse else None,
        max_error_x=max((m.max_error_x for m in metrics if m.max_error_x is not None), default=None),
        max_error_y=max((m.max_error_y for m in metrics if m.max_error_y is not None), default=None),
        landmark_rmse=_mean([m.landmark_rmse for m in metrics if m.landmark_rmse is not None]),
        nees=_mean(nees),
        nees_bounds=nees_bounds(n_poses) if nees else None,
        seconds=_mean([m.seconds for m in metrics if m.seconds is not None]),
        paper_rmse=PAPER_RMSE.get(name),
    )


def spec_name(spec: EstimatorSpec) -> str:
    return spec if isinstance(spec, str) else spec[0]


def _run_seed(scenario: Scenario, stream: Stream, names: list[EstimatorSpec], seed: int) -> tuple[int, Benchmark | str]:
    """One Monte Carlo seed (in a worker process); an unexpected crash becomes its reason."""
    try:
        return seed, run_estimators(scenario.dataset(seed, stream), names, progress=False)
    except Exception as exc:  # the other seeds must still finish
        return seed, f"{type(exc).__name__}: {exc}"


BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def parallel_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of fresh processes with single-threaded BLAS: with one process per core, BLAS
    threads of their own only contend (measured: a Monte Carlo seed ran several times slower
    with two forked workers each spinning two OpenBLAS threads on this 2-core machine)."""
    saved = {k: os.environ.get(k) for k in BLAS_THREADS}
    os.environ.update({k: "1" for k in BLAS_THREADS})
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            yield pool
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def monte_carlo(scenario: Scenario, stream: Stream, names: list[EstimatorSpec], seeds: list[int],
                workers: int | None = None) -> tuple[list[tuple[int, Benchmark]], list[str]]:
    """Every seed's benchmark on the shared stream, `workers` processes at a time."""
    workers = workers or min(len(seeds), os.cpu_count() or 1)
    done: list[tuple[int, Benchmark]] = []
    crashed: list[str] = []
    jobs = [(scenario, stream, names, s) for s in seeds]
    if workers <= 1:
        outcomes = [_run_seed(*job) for job in jobs]
    else:
        with parallel_pool(workers) as pool:
            outcomes = list(pool.map(_run_seed, *zip(*jobs)))
    for seed, outcome in outcomes:
        if isinstance(outcome, str):
            crashed.append(f"seed {seed}: {outcome}")
        else:
            done.append((seed, outcome))
        print(f"table2: seed {seed} done", file=sys.stderr)
    return sorted(done, key=lambda p: p[0]), crashed


def simulated_section(scenario: Scenario, stream: Stream, names: list[EstimatorSpec], seeds: list[int],
                      workers: int | None = None) -> tuple[Section, list[tuple[int, Benchmark]]]:
    benchmarks, crashed = monte_carlo(scenario, stream, names, seeds, workers)
    rows = tuple(summarise(spec_name(n), benchmarks) for n in names)
    if crashed:
        rows = tuple(replace(r, failures=r.failures + tuple(crashed)) for r in rows)
    return (
        Section(
            title=f"simulated DLR-like building, light {scenario.light:g}, filter "
                  f"{'on' if scenario.use_filter else 'off'}, {len(seeds)} Monte Carlo seeds",
            stream_hashes=tuple(b.stream_hash for _, b in benchmarks),
            reference="ground truth",
            seeds=tuple(seeds),
            rows=rows,
        ),
        benchmarks,
    )


def victoria_section(names: list[EstimatorSpec]) -> tuple[Section, Benchmark]:
    bench = run_estimators(load("victoria-park"), names, progress=False)
    rows = tuple(summarise(spec_name(n), [(0, bench)]) for n in names)
    reference = bench.reference.source if bench.reference is not None else bench.reference_note
    return Section("Victoria Park (gtsam's Data/victoria_park.txt)", (bench.stream_hash,), reference, (0,), rows), bench


def run_table2(names: list[EstimatorSpec], seeds: int = DEFAULT_SEEDS, scenario: Scenario | None = None,
               victoria: bool = True, workers: int | None = None):
    """Table 2 and the benchmarks behind it (seed 0's feeds the figures and the recording)."""
    scenario = scenario or Scenario()
    stream = scenario.stream()
    sim, benchmarks = simulated_section(scenario, stream, names, list(range(seeds)), workers)
    vp, vp_bench = victoria_section(names) if victoria else (None, None)
    table = Table2(sim, vp, stream.config_hash[:16], stream.totals(), scenario.light, scenario.use_filter)
    return table, benchmarks, vp_bench
