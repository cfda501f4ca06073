"""The paper's EKF-SLAM with known data association, at O(n^2) per frame of observations, or
O(n_A^2) on a local area of n_A states (`estimators.local_area`, exact).

Only the pose rows move in a prediction (O(n)); m observations of k landmarks touch the pose and
those landmarks only, so H is nonzero in 3 + 2k columns and the covariance update is one rank-2m
downdate P <- P - M M^T with M = P[:, active] H^T L^-T, S = L L^T (`estimators.gaussian.whiten`).
For the optimal gain this equals the Joseph form (I - KH) P (I - KH)^T + K R K^T exactly; the
two differ only by E S^-1 E^T, where E = K S - P H^T is the rounding error of the gain, a
second-order term. M M^T is taken off exactly symmetrically and every other block write mirrors
its transpose, so P stays exactly symmetric; positive semi-definiteness is tested on long runs
(tests/test_ekf.py). Models and Jacobians come from `estimators.models` alone; the storage and
the update on it are the CKF's too (`estimators.gaussian.CovarianceFilter`).
"""

from __future__ import annotations

import numpy as np

from estimators.gaussian import POSE, CovarianceFilter, Stacked
from estimators.messages import Observation, Odometry
from estimators.models import compose, compose_jacobians, inverse_observe, inverse_observe_jacobians


class EKFSLAM(CovarianceFilter):
    """Extended Kalman filter SLAM over [pose, landmarks] (the paper's estimator).

    Parameters (initial_capacity, robust, local_landmarks): see `GaussianFilter`.
    """

    def _predict(self, odometry: Odometry) -> None:
        pose = self.x[:3].copy()
        predicted = compose(pose, odometry.delta)
        f, g = compose_jacobians(pose, odometry.delta)
        f = self._propagation_jacobian(f, predicted)
        p_pp = f @ self._p.block(POSE) @ f.T + g @ odometry.cov @ g.T
        self._move_pose(predicted, f, p_pp)

    def _propagation_jacobian(self, f: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """The pose Jacobian the prediction to `predicted` propagates with: the model's `f` at
        the latest estimate (a first-estimates filter evaluates it elsewhere)."""
        return f

    def _correct(self, st: Stacked, lin: tuple[np.ndarray, np.ndarray], s: np.ndarray) -> None:
        self._kalman(st.active, lin[0], s, lin[1], "EKF innovation covariance")

    def _augment(self, obs: Observation) -> int:
        pose = self.x[:3]
        g_pose, g_z = inverse_observe_jacobians(pose, obs.xy)
        p_ll = g_pose @ self._p.block(POSE) @ g_pose.T + g_z @ obs.cov @ g_z.T
        return self._append(inverse_observe(pose, obs.xy), g_pose, p_ll)
