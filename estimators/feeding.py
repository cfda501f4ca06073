"""The one loop that feeds a recorded run to an estimator: reset at the prior, the observations
made there, then `predict(odometry)` and `update(observations)` step by step.

Every runner, benchmark, conformance check and test feeds a data set through `feed`, so no two
of them can feed it differently. It is a generator: the caller times, records or inspects the
estimator between steps, and an exception of the estimator leaves it at the step that raised.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from estimators.messages import Observation, Odometry
from estimators.protocol import Estimator

Steps = Iterable[tuple[Odometry, Sequence[Observation]]]


def feed(estimator: Estimator, prior_pose: np.ndarray, prior_cov: np.ndarray,
         initial_observations: Sequence[Observation], steps: Steps) -> Iterator[int]:
    """Yield 0 once the estimator is reset and has the initial observations, then k once step
    k (1-based: odometry k, then the observations at the pose it reaches) is fused."""
    estimator.reset(prior_pose, prior_cov)
    estimator.update(initial_observations)
    yield 0
    for k, (odometry, observations) in enumerate(steps, start=1):
        estimator.predict(odometry)
        estimator.update(observations)
        yield k


def drive(estimator: Estimator, prior_pose: np.ndarray, prior_cov: np.ndarray,
          initial_observations: Sequence[Observation], steps: Steps) -> Estimator:
    """`feed` to the end; the estimator, for chaining."""
    for _ in feed(estimator, prior_pose, prior_cov, initial_observations, steps):
        pass
    return estimator
