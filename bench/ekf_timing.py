"""One timed full EKF run over a data set, for the tests that need the estimator after it.

The EKF's Victoria Park run time (target <= 2 s) is reported in results/perf.md by
`python -m bench.experiments.perf`, beside the other estimators'; this module only keeps `timed_run`.
"""

from __future__ import annotations

from bench.experiments import perf
from bench.data import Dataset


def timed_run(data: Dataset) -> tuple[float, object]:
    """Seconds for one complete EKF run over `data`, and the estimator after it."""
    return perf.timed_run("ekf", data)
