"""The first-estimates-Jacobian EKF (Huang, Mourikis and Roumeliotis, "Observability-based rules
for designing consistent EKF SLAM estimators", IJRR 2010): the paper's EKF with its Jacobians
evaluated where the linearised system keeps the unobservable directions of SLAM (a global
translation and rotation: three), instead of at the latest estimates, which make the rotation
look observable and the filter overconfident.

The propagation Jacobian of step k uses the pose's first estimate at k, the one predicted
before any update (Φ's translation column is J (p_{k+1|k} - p_{k|k-1}) instead of
J (p_{k+1|k} - p_{k|k})); a measurement's Jacobian uses that predicted pose and the landmark's
first estimate, the one it was initialised at. The innovation, the gain's use and everything else
are the EKF's (`estimators.ekf`); only where the Jacobians are evaluated differs.
"""

from __future__ import annotations

import numpy as np

from estimators.ekf import EKFSLAM
from estimators.gaussian import Stacked, linearised
from estimators.messages import Observation, Odometry


def fej_propagation_jacobian(first_pose: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """d compose / d pose (3 x 3) of a step that predicted the pose `predicted` from a pose whose
    first estimate is `first_pose`: the translation column J (p_predicted - p_first)."""
    return np.array([[1.0, 0.0, -(predicted[1] - first_pose[1])],
                     [0.0, 1.0, predicted[0] - first_pose[0]],
                     [0.0, 0.0, 1.0]])


class FEJEKFSLAM(EKFSLAM):
    """EKF-SLAM with first-estimates Jacobians (the registry's "ekf-fej").

    Parameters (initial_capacity, robust, local_landmarks): see `GaussianFilter`.
    """

    def reset(self, pose, cov) -> None:
        super().reset(pose, cov)
        self._first = self.x.copy()  # the first estimate of each state: the pose's is this step's prediction

    def _predict(self, odometry: Odometry) -> None:
        super()._predict(odometry)
        self._first[:3] = self.x[:3]  # the pose's first estimate at this step: its prediction

    def _propagation_jacobian(self, f: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        return fej_propagation_jacobian(self._first[:3], predicted)

    def _linearise(self, st: Stacked) -> tuple[np.ndarray, np.ndarray]:
        return linearised(self.x, st, at=self._first)

    def _augment(self, obs: Observation) -> int:
        offset = super()._augment(obs)
        self._first = np.concatenate([self._first, self.x[offset:offset + 2]])
        return offset
