"""What every Gaussian SLAM filter shares: the joint state over pose and landmarks, the
landmark index, the pose history and the outputs of the `Estimator` protocol.

A filter subclasses `GaussianFilter` and supplies only how uncertainty moves: `_init_cov`,
`_predict`, `_correct` (a landmark already in the state), `_augment` (a new one) and
`_cov_block` (a marginal covariance). EKF, CKF and SRCKF thus differ in nothing else.
State layout: x = [x, y, theta, l1x, l1y, l2x, l2y, ...]; landmark ids map to offsets in
order of first sight.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from estimators.messages import Observation, Odometry, _covariance, _vector
from estimators.models import wrap_angle


class GaussianFilter(ABC):
    """A filter whose belief is one Gaussian over [pose, landmarks]."""

    def __init__(self) -> None:
        self.reset(np.zeros(3), np.diag([1e-6, 1e-6, 1e-8]))

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        pose = np.array(_vector("reset pose", pose, 3))
        cov = np.array(_covariance("reset cov", cov, 3))
        pose[2] = wrap_angle(pose[2])
        self.x = pose
        self.index: dict[int, int] = {}
        self._history: list[np.ndarray] = []
        self._init_cov(cov)

    def predict(self, odometry: Odometry) -> None:
        if not isinstance(odometry, Odometry):
            raise TypeError(f"predict expects an Odometry, got {type(odometry).__name__}")
        self._history.append(self.x[:3].copy())
        self._predict(odometry)
        self.x[2] = wrap_angle(self.x[2])

    def update(self, observations: Sequence[Observation]) -> None:
        for obs in observations:
            if not isinstance(obs, Observation):
                raise TypeError(f"update expects Observations, got {type(obs).__name__}")
        for obs in observations:
            offset = self.index.get(obs.landmark)
            if offset is None:
                self.index[obs.landmark] = self._augment(obs)
            else:
                self._correct(offset, obs)
            self.x[2] = wrap_angle(self.x[2])

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x[:3].copy(), self._cov_block(0, 3)

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        return {lid: (self.x[i : i + 2].copy(), self._cov_block(i, i + 2)) for lid, i in self.index.items()}

    def trajectory(self) -> np.ndarray:
        return np.array(self._history + [self.x[:3]], dtype=float).reshape(-1, 3)

    @property
    def n(self) -> int:
        """The state size."""
        return self.x.shape[0]

    # -- what a filter supplies ---------------------------------------------------------------
    @abstractmethod
    def _init_cov(self, cov: np.ndarray) -> None:
        """Set the covariance (or its factor) of a state holding the pose alone."""

    @abstractmethod
    def _predict(self, odometry: Odometry) -> None:
        """Move the pose x[:3] by odometry and propagate the uncertainty."""

    @abstractmethod
    def _correct(self, offset: int, obs: Observation) -> None:
        """Fuse an observation of the landmark stored at x[offset:offset + 2]."""

    @abstractmethod
    def _augment(self, obs: Observation) -> int:
        """Append a newly seen landmark with its full cross-covariance; return its offset."""

    @abstractmethod
    def _cov_block(self, start: int, stop: int) -> np.ndarray:
        """The marginal covariance of x[start:stop] (a copy)."""
