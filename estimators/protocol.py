"""The contract every SLAM estimator honours, built-in or plug-in.

Small on purpose (like scikit-learn's fit/predict): a runner needs nothing else, and a plug-in
author implements six methods. `estimators.testing.check_estimator` verifies it.

Optional, for the consistency tests (Bar-Shalom's NEES and NIS), read by the benchmark runner:
- `cheap_pose_covariance: bool`: when true the runner calls pose() after every step (the
  Kalman-type filters of `estimators.gaussian` declare it);
- `pose_covariance_every: int`: call pose() every this many steps instead (iSAM2: at each
  hand-over); with neither, the online NEES is "n/a";
- `trajectory_covariances() -> (T + 1, 3, 3)`: the covariance of every pose of trajectory()
  (the smoothers' final marginals), for the NEES of the final estimate;
- `nis() -> (float, int)`: the normalised innovation squared of the last update() and its
  degrees of freedom (the filters).

Optional, for data association (`associators`, issue 14):
- `predicted(ids) -> (z (m, 2), cov (2m, 2m))`: the observations expected of landmarks `ids`
  from the current pose and their joint covariance, cross terms included (the Kalman-type
  filters of `estimators.gaussian`, iSAM2 and batch through their joint marginals, the
  fixed-lag smoother through its window's).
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
