"""Memory of a long run: the peak resident set of `vslam-bench run --dataset dlr:FILE --estimator
NAME --no-rerun`, each run in a fresh process, on simulated DLR files of a few lengths made here
(`long_run`: laps of one corridor loop, so the map stays the same size and only the number of
steps grows). A file of FLOOR_STEPS steps gives each estimator's floor (the imports, the
interpreter, the estimator's start-up); the bytes a step costs are the slope between the two
longest files. The first estimator runs once more on each file with the Rerun recording (`run`
without --no-rerun), to show what it adds. A run still going after LIMIT seconds is killed, its peak so far reported.

`run_perf_memory` returns a `PerfMemoryResult`; `bench.reports.perf_memory` writes it to
results/memory.md (`vslam-bench perf-memory`), against the issue's target.
"""

from __future__ import annotations

import math
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.core.dataset import Dataset, StepArrays
from bench.data.dlr import write_dlr
from bench.experiments.peak import measured
from estimators import Observation
from estimators.models import compose, observe_many

SIZES = (20_000, 200_000)
FLOOR_STEPS = 100
LIMIT = 300.0  # seconds a run may take before it is killed (iSAM2 on 200,000 steps takes longer)
ESTIMATORS = ("ekf", "ckf", "srckf", "isam2", "batch")
IMPORTS = "import bench.cli.main"  # what every command imports before it starts

# The simulated run: laps of a 20 m x 10 m loop in 0.1 m steps among 25 landmarks (two walls and
# a middle row), each pose seeing the nearest SIGHTINGS within RANGE m.
LAP = [(0.1, 0.0, 0.0)] * 199 + [(0.1, 0.0, np.pi / 2)] + [(0.1, 0.0, 0.0)] * 99 + [(0.1, 0.0, np.pi / 2)]
LANDMARKS = np.array([(x, y) for y in (-2.0, 12.0) for x in np.arange(-2.0, 23.0, 2.5)]
                     + [(x, 5.0) for x in np.arange(2.0, 19.0, 4.0)])
ODOMETRY_SIGMA = np.array([0.005, 0.005, 0.002])
SIGHTING_SIGMA = 0.03
SIGHTINGS = 3
RANGE = 8.0


def long_run(n_steps: int, seed: int = 0) -> Dataset:
    """`n_steps` steps of laps of the loop (LAP), with the truth: odometry and sightings noisy
    by their stated covariances; the steps as `StepArrays`."""
    rng = np.random.default_rng(seed)
    moves = np.array(LAP * (n_steps // len(LAP) + 1))[:n_steps]
    truth = np.empty((n_steps + 1, 3))
    truth[0] = 0.0
    for k, move in enumerate(moves, start=1):
        truth[k] = compose(truth[k - 1], move)
    distance = np.hypot(*(LANDMARKS[None, :, :] - truth[:, None, :2]).transpose(2, 0, 1))  # (T + 1, L)
    nearest = np.argsort(distance, axis=1)[:, :SIGHTINGS]
    seen = np.take_along_axis(distance, nearest, axis=1) < RANGE
    pose_of, rank = np.nonzero(seen)  # sightings in pose order
    ids = nearest[pose_of, rank]
    xy = observe_many(truth[pose_of], LANDMARKS[ids]) + SIGHTING_SIGMA * rng.standard_normal((len(ids), 2))
    cov = np.eye(2) * SIGHTING_SIGMA**2
    first = int(np.searchsorted(pose_of, 1))  # sightings at pose 0 are the initial ones
    starts = np.searchsorted(pose_of, np.arange(1, n_steps + 2)) - first
    steps = StepArrays(moves + ODOMETRY_SIGMA * rng.standard_normal((n_steps, 3)),
                       np.broadcast_to(np.diag(ODOMETRY_SIGMA**2), (n_steps, 3, 3)), starts, ids[first:],
                       xy[first:], np.broadcast_to(cov, (len(ids) - first, 2, 2)))
    return Dataset(f"long-run-{n_steps}", steps, truth=truth,
                   landmarks_truth={i: p for i, p in enumerate(LANDMARKS)},
                   initial_observations=tuple(Observation(int(i), z, cov) for i, z in zip(ids[:first], xy[:first])))


@dataclass(frozen=True)
class MemoryRun:
    """One `vslam-bench run` of one estimator on the file of `steps` steps: peak RSS (MiB) of
    its process, wall seconds, exit code (0; 1: the estimator failed; None: killed past the time
    limit, its peak so far; else the process died, e.g. out of memory); `recording`: with the
    Rerun recording."""

    estimator: str
    steps: int
    recording: bool
    peak_mib: float
    seconds: float
    exit_code: int | None


@dataclass(frozen=True)
class PerfMemoryResult:
    """Every run (FLOOR_STEPS and each of `sizes` per estimator, then the recording run), each
    killed past `limit` seconds, and the peak of the imports alone."""

    sizes: tuple[int, ...]
    estimators: tuple[str, ...]
    limit: float
    imports_mib: float
    runs: tuple[MemoryRun, ...]

    def run(self, estimator: str, steps: int, recording: bool = False) -> MemoryRun | None:
        wanted = (estimator, steps, recording)
        return next((r for r in self.runs if (r.estimator, r.steps, r.recording) == wanted), None)

    def bytes_per_step(self, estimator: str) -> float | None:
        """The peak's growth per step between the two longest files (None with fewer than two, or
        where one was killed or has no peak)."""
        if len(self.sizes) < 2:
            return None
        short, long = (self.run(estimator, n) for n in self.sizes[-2:])
        if any(r.exit_code is None or math.isnan(r.peak_mib) for r in (short, long)):
            return None
        return (long.peak_mib - short.peak_mib) * 2**20 / (long.steps - short.steps)


def run_command(path: Path, estimator: str, out: Path, recording: bool = False) -> list[str]:
    """The `vslam-bench run` command line measured (python -m bench: this interpreter)."""
    return [sys.executable, "-m", "bench", "run", "--dataset", f"dlr:{path}", "--estimator", estimator,
            "--progress", "never", "--out", str(out), *(() if recording else ("--no-rerun",))]


def run_perf_memory(sizes: Sequence[int] = SIZES, estimators: Sequence[str] = ESTIMATORS, limit: float = LIMIT,
                    on_run: Callable[[MemoryRun], None] | None = None) -> PerfMemoryResult:
    """Every estimator on long runs of FLOOR_STEPS and each of `sizes` steps, written as DLR
    files (with their truth, so no batch reference is run) into a temporary folder, then the
    first estimator with the recording on each of `sizes`; each run killed past `limit`
    seconds (`on_run` is told each)."""
    sizes = tuple(sorted(set(sizes)))
    runs: list[MemoryRun] = []
    imports_mib = measured([sys.executable, "-c", IMPORTS], limit)[1]
    with tempfile.TemporaryDirectory() as tmp:

        def measure(estimator: str, n: int, path: Path, recording: bool = False) -> None:
            seconds, peak, code, _ = measured(run_command(path, estimator, Path(tmp) / "out", recording), limit)
            runs.append(MemoryRun(estimator, n, recording, peak, seconds, code))
            if on_run is not None:
                on_run(runs[-1])

        paths = {}
        for n in (FLOOR_STEPS, *sizes):
            paths[n] = Path(tmp) / f"long-run-{n}.txt"
            write_dlr(long_run(n), paths[n])
            for estimator in estimators:
                measure(estimator, n, paths[n])
        for n in sizes:
            measure(estimators[0], n, paths[n], recording=True)
    return PerfMemoryResult(sizes, tuple(estimators), limit, imports_mib, tuple(runs))
