"""Many estimators on many data sets at once: every (data set, estimator) run is one task of the
engine (`bench.core.engine`, Dask), so every worker stays busy until the last run (a pool of
whole Monte Carlo seeds left one core idle while the odd seed ran alone), and runs already made by
the same code on the same stream come from the run cache (`bench.core.run_cache`) instead of
being repeated.

A data set is named by a `Source`, any picklable object with a `dataset()` method (a Monte
Carlo seed of the simulated scenario, `bench.frontend.scenario.SeedSource`; a loader spec,
`bench.data.SpecSource`). Every data set is built here, once (for the stream hashes the cache
keys on; a data set that cannot be built is bad input, raised before any run), and sent to the
cluster once: the workers read no file and need no disk shared with this process, which keeps
the run cache. A run's failure, a worker's crash (Dask retries the run on another worker first),
or a run past the time limit (`timeout`: its worker is killed) becomes that run's failed result:
the other runs still finish. With one worker, no time limit and no cluster named the runs are
made here, in this process.

Every finished run is in the run cache as soon as it arrives, so a command stopped by a signal
(`Interrupted`) keeps them, and the same command run again resumes where it stopped: `run_all`
ends its workers and lets the `Interrupted` go on, saying how many it kept.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

from bench.core.dataset import Dataset
from bench.core import engine
from bench.core.association import Fed
from bench.core.run_cache import RunCache
from bench.core.errors import Interrupted
from bench.core.runner import (REFERENCE_ESTIMATOR, Benchmark, Factory, RunResult, benchmark_of, fed_to,
                               named_spec, needs_batch, run_one)
from estimators.robust import DEFAULT, Robust

EstimatorSpec = str | tuple[str, Factory] | tuple[str, Factory, str] | Fed  # a registry name, (name, factory),
# (name, factory, policy) or one fed through the association stage: see `named_spec`


def spec_name(spec: EstimatorSpec) -> str:
    return spec if isinstance(spec, str) else spec[0]


class Source(Protocol):
    """Where one data set comes from (built here, once)."""

    def dataset(self) -> Dataset: ...


@dataclass(frozen=True, eq=False)
class Built:
    """A data set already built, as a `Source`."""

    data: Dataset

    def dataset(self) -> Dataset:
        return self.data


@dataclass(frozen=True)
class Outcome:
    """What `run_all` did: one benchmark per source (in order), and how many runs it computed
    now or read from the run cache."""

    benchmarks: tuple[Benchmark, ...]
    computed: int
    cached: int
    cache_notes: tuple[str, ...] = ()


# -- the worker side -------------------------------------------------------------------------
def run_job(data: Dataset, spec: EstimatorSpec, robust: Robust, progress: str) -> RunResult:
    """Run `spec` under the outlier policy `robust` on `data` (in a worker, or inline); the batch
    reference on its identified observations (`Dataset.identified`: the truth has no clutter)."""
    name, factory, policy = named_spec(spec, robust)
    return run_one(name, factory, fed_to(name, data), progress=progress, robust=policy)


# -- the parent side -------------------------------------------------------------------------
def _crashed(spec: EstimatorSpec, robust: Robust, reason: str) -> RunResult:
    name, _, policy = named_spec(spec, robust)
    return RunResult(name, reason, None, None, None, None, 0.0, 0, policy)


def _cache_key(cache: RunCache, spec: EstimatorSpec, stream: str, robust: Robust) -> str | None:
    """The run cache's key of `spec`'s run on the stream hashed `stream`: a registry name, or
    one fed through the association stage (`Fed`); None for a factory handed in."""
    policy = named_spec(spec, robust)[2]
    if isinstance(spec, str):
        return cache.key(spec, stream, policy)
    if isinstance(spec, Fed) and spec.estimator is not None:
        return cache.key(spec.name, stream, policy, spec.estimator, spec.associator)
    return None


def run_all(sources: Sequence[Source], specs: Sequence[EstimatorSpec], *, cache: RunCache | None = None,
            workers: int | None = None, timeout: float | None = None, label: str = "runs",
            names: Sequence[str] | None = None, progress: str = "never", robust: Robust = DEFAULT) -> Outcome:
    """Every estimator of `specs` on every source, the registry's under the outlier policy
    `robust`; a source without truth also gets the batch optimum it is measured against.
    `timeout`: seconds a run may take (None: no limit).
    `label` prefixes the progress lines on stderr; `names` labels the sources there (default
    "source i"); `progress`: each run's progress bar (`bench.core.progress.MODES`)."""
    cache = cache or RunCache(None)
    names = list(names) if names is not None else [f"source {i}" for i in range(len(sources))]
    spec_names = [spec_name(s) for s in specs]
    if len(set(spec_names)) != len(spec_names):
        raise ValueError(f"estimator names must be unique, got {spec_names}")
    datasets: list[Dataset] = []
    results: dict[tuple[int, str], RunResult] = {}
    keys: dict[tuple[int, str], str | None] = {}
    jobs: list[tuple[int, EstimatorSpec]] = []
    hits = 0

    def missing() -> Iterator[tuple[int, EstimatorSpec]]:
        """The runs the cache does not hold, each as soon as its data set is built (so that the
        workers start on the first while the others are built)."""
        nonlocal hits
        for i, source in enumerate(sources):
            datasets.append(data := source.dataset())
            stream = data.stream_hash()  # once per data set: it reads every number of it
            for spec in [*specs, *([REFERENCE_ESTIMATOR] if needs_batch(data, spec_names) else [])]:
                name = spec_name(spec)
                key = _cache_key(cache, spec, stream, robust)
                hit = cache.get(key, name)
                if hit is not None:
                    results[(i, name)] = hit
                    hits += 1
                else:
                    keys[(i, name)] = key
                    jobs.append((i, spec))
                    yield i, spec
        if hits:
            print(f"{label}: {hits} of {hits + len(jobs)} runs read from the run cache {cache.directory} "
                  "(same stream, same code; --recompute runs them again)", file=sys.stderr)

    def finish(i: int, spec: EstimatorSpec, result: RunResult) -> None:
        name = spec_name(spec)
        results[(i, name)] = result
        cache.put(keys[(i, name)], result)
        state = f"{result.seconds:.1f} s" if result.ok else "FAILED"
        print(f"{label}: {len(results) - hits}/{len(jobs)} {name} on {names[i]} done ({state})", file=sys.stderr)

    def kept() -> str:
        """What an interruption leaves: the finished runs stored in the cache."""
        if cache.directory is None:
            return ""
        n = sum(1 for k, r in results.items() if keys.get(k) is not None and r.ok)  # as cache.put stores
        return f"{n} finished run{'' if n == 1 else 's'} kept in the run cache {cache.directory}"

    workers = min(workers or os.cpu_count() or 1, len(sources) * (len(specs) + 1))
    try:
        if engine.inline(workers, timeout):
            for i, spec in list(missing()):  # every data set built before any run
                finish(i, spec, run_job(datasets[i], spec, robust, progress))
        else:  # the cluster starts with the first run the cache does not hold, if any
            with engine.lease(workers) as runner:
                shared: dict[int, engine.Shared] = {}

                def data_of(i: int) -> engine.Shared:  # pickled once, with its first run
                    if i not in shared:
                        shared[i] = runner.share(datasets[i])
                    return shared[i]

                tasks = (((i, spec), (data_of(i), spec, robust, progress)) for i, spec in missing())
                try:
                    for (i, spec), end in runner.run(run_job, tasks, timeout):
                        finish(i, spec, end.value if end.failure is None else _crashed(spec, robust, end.failure))
                finally:
                    runner.release(shared.values())
    except Interrupted as stop:
        raise Interrupted(stop.signum, kept()) from None
    benchmarks = tuple(
        benchmark_of(d, tuple(results[(i, n)] for n in spec_names), robust, results.get((i, REFERENCE_ESTIMATOR)))
        for i, d in enumerate(datasets)
    )
    return Outcome(benchmarks, len(jobs), hits, tuple(cache.unreadable))
