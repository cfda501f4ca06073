"""What the benchmark scripts time: a full run over a data set, and the median of repeated calls."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from bench.data import Dataset


def drive(estimator, dataset: Dataset) -> None:
    """Reset at the prior, the initial observations, then every step's predict and update."""
    estimator.reset(dataset.prior_pose, dataset.prior_cov)
    estimator.update(dataset.initial_observations)
    for step in dataset.steps:
        estimator.predict(step.odometry)
        estimator.update(step.observations)


def median_seconds(call: Callable[[], object], repeats: int) -> float:
    """Median wall-clock seconds of `repeats` calls of `call`."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(statistics.median(times))
