"""The contract every SLAM estimator honours, built-in or plug-in.

Small on purpose (like scikit-learn's fit/predict): a runner needs nothing else, and a plug-in
author implements six methods. `estimators.testing.check_estimator` verifies it.

One optional attribute: `cheap_pose_covariance: bool`. When true the benchmark runner calls
pose() after every step to compute the NEES; without it (smoothers, whose marginals cost an
optimisation) the NEES is "n/a". The Kalman-type filters (`estimators.gaussian`) declare it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from estimators.messages import Observation, Odometry


@runtime_checkable
class Estimator(Protocol):
    def reset(self, pose: np.ndarray, cov: np.ndarray) -> None:
        """Forget everything; start at `pose` (3,) with covariance `cov` (3, 3)."""

    def predict(self, odometry: Odometry) -> None:
        """Move the robot by one odometry step."""

    def update(self, observations: Sequence[Observation]) -> None:
        """Fuse the observations made at the current pose (possibly none); new ids are added."""

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The current pose estimate: mean (3,), covariance (3, 3)."""

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Every landmark seen so far: id -> (mean (2,), covariance (2, 2))."""

    def trajectory(self) -> np.ndarray:
        """(T + 1, 3) poses since reset, T = predicts since reset: filtered for filters,
        smoothed for smoothers."""
