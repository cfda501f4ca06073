"""Cubature Kalman filter SLAM on the active subspace, at the cost of an EKF.

Cubature points cover only what a model touches (`estimators.cubature`): pose and odometry
noise for a prediction (m = 6, so the noise goes through the motion model), pose and the k
landmarks observed in a frame for an update (m = 3 + 2k, additive measurement noise), pose and
measurement for a new landmark. The statistical linear regression of the propagated points
gives the rest of the state exactly: a prediction rewrites the 3 pose rows (O(n)), an update is
the Kalman update with the regression's H, P_xz = P[:, active] H^T, and one rank-2m downdate of
P for the frame's m observations (O(n^2), or O(n_A^2) on a local area of n_A states: the
storage and the update on it are the EKF's, `estimators.gaussian.CovarianceFilter`).
A naive CKF over the full state would put its points sqrt(n) standard deviations out and pay
O(n^3) per step.
"""

from __future__ import annotations


import numpy as np

from estimators.cubature import Regression, cholesky, measurement, motion, new_landmark
from estimators.gaussian import POSE, CovarianceFilter, Stacked
from estimators.messages import Observation, Odometry


class CKFSLAM(CovarianceFilter):
    """Cubature Kalman filter SLAM storing the covariance P itself.

    Parameters (initial_capacity, robust, local_landmarks): see `GaussianFilter`.
    """

    def _predict(self, odometry: Odometry) -> None:
        p_pp = self._p.block(POSE)
        reg = motion(self.x[:3], cholesky(p_pp, "CKF pose covariance"), odometry.delta,
                     cholesky(odometry.cov, "odometry covariance"))
        self._move_pose(reg.mean, reg.gain, reg.covariance(p_pp))

    def predicted_measurement(self, landmark: int, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cubature moments of a measurement of a known landmark with noise covariance
        `cov`: its mean (2,), covariance W (2, 2, noise included) and Cov(state, z) (n, 2)."""
        if landmark not in self.index:
            raise ValueError(f"landmark {landmark} is not in the state (known: {sorted(self.index)})")
        st = Stacked.of(np.array([self.index[landmark]]), [Observation(landmark, np.zeros(2), cov)])
        reg, z_cov = self._regression(st)
        return reg.mean, z_cov, self._p.full()[:, st.active] @ reg.gain.T

    def _regression(self, st: Stacked) -> tuple[Regression, np.ndarray]:
        """The measurement's regression on the active states and its covariance W."""
        p_aa = self._p.block(st.active)
        reg = measurement(self.x[st.active], cholesky(p_aa, "CKF covariance of the pose and observed landmarks"),
                          st.noise_sqrt(), st.slots)
        return reg, reg.covariance(p_aa)

    def _correct(self, st: Stacked, lin: tuple[np.ndarray, np.ndarray], s: np.ndarray) -> None:
        reg, z_cov = self._regression(st)
        self._kalman(st.active, reg.gain, z_cov, st.z - reg.mean, "CKF innovation covariance")

    def _augment(self, obs: Observation) -> int:
        p_pp = self._p.block(POSE)
        reg = new_landmark(self.x[:3], cholesky(p_pp, "CKF pose covariance"), obs.xy,
                           cholesky(obs.cov, "observation covariance"))
        return self._append(reg.mean, reg.gain, reg.covariance(p_pp))
