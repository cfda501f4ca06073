"""Seconds and peak memory of each built-in estimator's full Victoria Park run, each in a fresh
subprocess (its own ru_maxrss is the honest peak), the Kalman filters' runs on the simulated
building timed the same way (`run_building`), the measured alternatives for the exact xy
factor, and the per-update scaling of `bench.experiments.perf_scaling`: `run_perf` returns a
`PerfResult`, which `bench.reports.perf` writes to results/perf.md (`vslam-bench perf`).

A run is timed from reset through every step to the final trajectory(), pose() and
landmarks() (a batch solver optimises there); loading the data set is not timed. An estimator
that fails gets a row saying why; the others still run. The fresh process is
`python -m bench.experiments.perf NAME [DATASET]` (it prints one JSON line); DATASET is a
`bench.data.load` spec or BUILDING.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import gtsam
import numpy as np

from bench.core.errors import ConfigError
from bench.core.engine import BLAS_THREADS
from bench.core.timing import median_seconds
from bench.data import Dataset, load
from estimators import available, create
from estimators.factors import (
    GraphBuilder,
    landmark_key,
    noise,
    odometry_factor,
    pose_key,
    prior_factor,
    time_series,
    xy_factor,
)

if TYPE_CHECKING:
    from bench.experiments.perf_scaling import ScalingResult

BUILTIN = ("ekf", "ckf", "srckf", "isam2", "batch")
DATASET = "victoria-park"
# The simulated building of Table 2, Monte Carlo seed 0 (`bench.frontend.scenario`), as a
# DATASET of the fresh process, and the filters timed on it.
BUILDING = "building"
BUILDING_FILTERS = ("ekf", "ekf-fej", "ckf", "srckf")


def dataset_of(spec: str) -> Dataset:
    """The data set `spec`: BUILDING, or a `bench.data.load` spec."""
    if spec == BUILDING:
        from bench.frontend.scenario import Scenario

        return Scenario().dataset(0)
    return load(spec)


def estimators_to_time(requested: Sequence[str] | None) -> list[str]:
    """The available built-ins among `requested` (all of them if none), in the order of `available()`."""
    unknown = [n for n in requested or () if n not in BUILTIN]
    if unknown:
        raise ConfigError(f"{unknown[0]!r} is not a built-in estimator; perf times {', '.join(BUILTIN)}")
    return [n for n in available() if n in BUILTIN and (not requested or n in requested)]


# -- one estimator run (inside the child process) --------------------------------------------
def feed(name: str, dataset: Dataset):
    """Reset, every step, then the final queries: the full run as a runner makes it."""
    est = create(name)
    dataset.drive(est)
    est.trajectory(), est.pose(), est.landmarks()
    return est


def timed_run(name: str, dataset: Dataset) -> tuple[float, object]:
    """Seconds for one full run of estimator `name` over `dataset` (see `feed`), and the estimator."""
    start = time.perf_counter()
    est = feed(name, dataset)
    return time.perf_counter() - start, est


def peak_kib() -> float:
    """This process's peak resident set (KiB) since it was exec'd: /proc's VmHWM belongs to the
    address space the exec made, while ru_maxrss also counts the parent it was forked from (a
    large parent, like the whole command line, would set every child's peak)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1])
    except OSError:
        pass
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # KiB on Linux


def child(name: str, spec: str = DATASET) -> None:
    """The fresh process's work: one timed run, printed as a JSON line."""
    dataset = dataset_of(spec)
    seconds, _ = timed_run(name, dataset)
    print(json.dumps({"seconds": seconds, "peak_mib": peak_kib() / 1024, "hash": dataset.stream_hash()}))


@dataclass(frozen=True)
class ChildRun:
    """One fresh-process run: its seconds, peak memory and the stream hash it saw, or why it failed."""

    seconds: float | None = None
    peak_mib: float | None = None
    stream_hash: str | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class EstimatorRuns:
    name: str
    runs: tuple[ChildRun, ...]


def run_child(name: str, timeout: float, spec: str = DATASET, single_blas: bool = False) -> ChildRun:
    """One fresh-process run of estimator `name` over the data set `spec` (with one BLAS thread
    if `single_blas`)."""
    cmd = [sys.executable, "-m", "bench.experiments.perf", name, spec]
    env = {**os.environ, **dict.fromkeys(BLAS_THREADS, "1")} if single_blas else None
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return ChildRun(error=f"timed out after {timeout:.0f} s")
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines() or [f"exit status {proc.returncode}"]
        return ChildRun(error=lines[-1][:300])
    done = json.loads(proc.stdout.strip().splitlines()[-1])
    return ChildRun(done["seconds"], done["peak_mib"], done["hash"])


# -- the exact xy factor: measured alternatives ---------------------------------------------
def _custom_xy_factor(step: int, obs) -> gtsam.CustomFactor:
    """The exact xy factor as a Python callback (the slow alternative, measured only here)."""
    z = obs.xy.copy()

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians) -> np.ndarray:
        pose = values.atPose2(this.keys()[0])
        h = pose.transformTo(values.atPoint2(this.keys()[1]))
        if jacobians is not None:
            c, s = np.cos(pose.theta()), np.sin(pose.theta())
            jacobians[0] = np.array([[-1.0, 0.0, h[1]], [0.0, -1.0, -h[0]]])
            jacobians[1] = np.array([[c, s], [-s, c]])
        return h - z

    return gtsam.CustomFactor(noise(obs.cov), [pose_key(step), landmark_key(obs.landmark)], error)


def _bearing_range_factor(step: int, obs) -> gtsam.BearingRangeFactor2D:
    """The shortcut: bearing and range with the covariance transformed to polar (first order)."""
    x, y = obs.xy
    r2 = x * x + y * y
    r = np.sqrt(r2)
    jac = np.array([[-y / r2, x / r2], [x / r, y / r]])
    return gtsam.BearingRangeFactor2D(
        pose_key(step), landmark_key(obs.landmark), gtsam.Rot2(np.arctan2(y, x)), r, noise(jac @ obs.cov @ jac.T)
    )


def _graph(dataset: Dataset, xy_factor) -> gtsam.NonlinearFactorGraph:
    """The whole data set's graph with `xy_factor(step, observation)` for the observations."""
    graph = gtsam.NonlinearFactorGraph()
    graph.add(prior_factor(dataset.prior_pose, dataset.prior_cov))
    for k, step in enumerate(dataset.steps, start=1):
        graph.add(odometry_factor(k, step.odometry))
    for k, obs in _observations(dataset):
        graph.add(xy_factor(k, obs))
    return graph


def _dead_reckoning(dataset: Dataset) -> gtsam.Values:
    """Poses by composing odometry, landmarks from their first sight (GraphBuilder's guesses)."""
    builder = GraphBuilder()
    builder.reset(dataset.prior_pose, dataset.prior_cov)
    builder.add_observations(dataset.initial_observations)
    for step in dataset.steps:
        builder.add_odometry(step.odometry)
        builder.add_observations(step.observations)
    return builder.take()[1]


def _observations(dataset: Dataset):
    yield from ((0, o) for o in dataset.initial_observations)
    for k, step in enumerate(dataset.steps, start=1):
        yield from ((k, o) for o in step.observations)


@dataclass(frozen=True)
class FactorTiming:
    """Median seconds of graph.linearize and of one Gauss-Newton iteration with one xy factor."""

    label: str
    linearize: float
    iteration: float


@dataclass(frozen=True)
class FactorResult:
    """How the exact factor is made fast: DeltaFactor vs CustomFactor timed on the whole graph
    (`factors` factors, `observations` observations) at dead reckoning, and how far the
    bearing-range shortcut's optimum lies from the exact one (RMSE of the poses, m)."""

    factors: int
    observations: int
    timings: tuple[FactorTiming, ...]
    polar_rmse: float


def measure_factors(dataset: Dataset, optimum: gtsam.Values) -> FactorResult:
    """DeltaFactor vs CustomFactor vs bearing-range on the whole graph of `dataset`."""
    exact, custom, polar = (_graph(dataset, f) for f in (xy_factor, _custom_xy_factor, _bearing_range_factor))
    start = _dead_reckoning(dataset)

    def gn_iteration(graph: gtsam.NonlinearFactorGraph) -> None:
        gtsam.GaussNewtonOptimizer(graph, start).iterate()

    timings = []
    for label, graph, repeats in (("DeltaFactor (C++)", exact, 5), ("CustomFactor (Python)", custom, 1)):
        lin = median_seconds(lambda: graph.linearize(start), repeats)
        it = median_seconds(lambda: gn_iteration(graph), repeats)
        timings.append(FactorTiming(label, lin, it))
    keys = [pose_key(k) for k in range(len(dataset.steps) + 1)]
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-10)
    polar_opt = gtsam.LevenbergMarquardtOptimizer(polar, optimum, params).optimize()
    shift = time_series(keys, polar_opt)[:, :2] - time_series(keys, optimum)[:, :2]
    rmse = float(np.sqrt(np.mean(np.sum(shift**2, axis=1))))
    return FactorResult(exact.size(), dataset.n_observations, tuple(timings), rmse)


# -- the whole benchmark --------------------------------------------------------------------
@dataclass(frozen=True)
class DataSummary:
    """The data set the runs saw."""

    name: str
    steps: int
    observations: int
    landmarks: int
    stream_hash: str

    @classmethod
    def of(cls, data: Dataset) -> DataSummary:
        """The summary of `data`."""
        return cls(data.name, len(data.steps), data.n_observations, len(data.landmark_ids()), data.stream_hash())


def failures_of(estimators: Sequence[EstimatorRuns]) -> list[tuple[str, str]]:
    """(estimator, reason) of each estimator none of whose runs succeeded."""
    return [(e.name, e.runs[0].error) for e in estimators if not any(r.ok for r in e.runs)]


def time_estimators(names: Sequence[str], repeats: int, timeout: float, spec: str,
                    on_runs: Callable[[EstimatorRuns], None] | None = None,
                    single_blas: bool = False) -> tuple[EstimatorRuns, ...]:
    """`repeats` fresh-process runs of each of `names` over the data set `spec` (each at most
    `timeout` seconds, with one BLAS thread if `single_blas`; `on_runs` is told each
    estimator's)."""
    estimators = []
    for name in names:
        runs = tuple(run_child(name, timeout, spec, single_blas) for _ in range(repeats))
        estimators.append(EstimatorRuns(name, runs))
        if on_runs is not None:
            on_runs(estimators[-1])
    return tuple(estimators)


@dataclass(frozen=True)
class BuildingResult:
    """The Kalman filters' fresh-process runs on the simulated building (issue 12's SRCKF target
    is a ratio to the EKF's time there), each with one BLAS thread (the building's matrices are
    small: a second thread only contends, measured ekf 13-14 s instead of 2-3 s with two while
    another process ran on this 2-core machine), and the largest distance between the SRCKF's
    and the CKF's positions along the run (m; one run each in this process)."""

    data: DataSummary
    repeats: int
    estimators: tuple[EstimatorRuns, ...]
    srckf_from_ckf: float


def run_building(repeats: int, timeout: float, spec: str = BUILDING, names: Sequence[str] = BUILDING_FILTERS,
                 on_runs: Callable[[EstimatorRuns], None] | None = None) -> BuildingResult:
    """`repeats` fresh-process runs of each of `names` (which hold ckf and srckf) over the
    building (or the data set `spec`), each with one BLAS thread, and how far the SRCKF's
    trajectory lies from the CKF's."""
    data = dataset_of(spec)
    estimators = time_estimators(names, repeats, timeout, spec, on_runs, single_blas=True)
    ckf, srckf = (feed(name, data).trajectory()[:, :2] for name in ("ckf", "srckf"))
    return BuildingResult(DataSummary.of(data), repeats, estimators,
                          float(np.linalg.norm(ckf - srckf, axis=1).max()))


@dataclass(frozen=True)
class PerfResult:
    """Every estimator's fresh-process runs, the xy-factor measurements, the building section and
    the scaling section (either None, with `building_error` or `scaling_error` saying why, if it
    failed: its failure does not lose the rest)."""

    data: DataSummary
    repeats: int
    estimators: tuple[EstimatorRuns, ...]
    factors: FactorResult
    scaling: ScalingResult | None
    scaling_error: str | None = None
    building: BuildingResult | None = None
    building_error: str | None = None

    @property
    def failures(self) -> list[tuple[str, str]]:
        """(estimator, reason) of each estimator none of whose runs succeeded (on the building too)."""
        return failures_of(self.estimators + (self.building.estimators if self.building else ()))


def _attempt(section: Callable[[], object] | None) -> tuple[object | None, str | None]:
    """A section's result, or None and why it failed (its failure must not lose the table)."""
    if section is None:
        return None, None
    try:
        return section(), None
    except Exception as exc:
        return None, f"{type(exc).__name__}: {exc}"


def run_perf(names: Sequence[str], repeats: int, timeout: float, scaling: Callable[[], ScalingResult],
             dataset: str = DATASET, on_runs: Callable[[EstimatorRuns], None] | None = None,
             building: Callable[[], BuildingResult] | None = None) -> PerfResult:
    """`repeats` fresh-process runs of each of `names` over the data set `dataset` (a
    `bench.data.load` spec; each run at most `timeout` seconds; `on_runs` is told each
    estimator's), the xy-factor measurements on it, `building()` (e.g. `run_building`; none if
    None) and `scaling()` (e.g. `perf_scaling.run_scaling`; handed in, so that the fresh
    processes never load it)."""
    data = load(dataset)
    estimators = time_estimators(names, repeats, timeout, dataset, on_runs)
    optimum = feed("batch", data).optimum().values
    factors = measure_factors(data, optimum)
    built, building_error = _attempt(building)
    scaled, error = _attempt(scaling)
    return PerfResult(DataSummary.of(data), repeats, estimators, factors, scaled, error, built, building_error)


if __name__ == "__main__":  # the fresh process of run_child
    child(*sys.argv[1:3])
