"""Cubature Kalman filter SLAM on the active subspace, at the cost of an EKF.

Cubature points cover only what a model touches (`estimators.cubature`): pose and odometry
noise for a prediction (m = 6, so the noise goes through the motion model), pose and the k
landmarks observed in a frame for an update (m = 3 + 2k, additive measurement noise), pose and
measurement for a new landmark. The statistical linear regression of the propagated points
gives the rest of the state exactly: a prediction rewrites the 3 pose rows (O(n)), an update is
the Kalman update with the regression's H, P_xz = P[:, active] H^T, and one rank-2m downdate of
P for the frame's m observations (O(n^2)).
A naive CKF over the full state would put its points sqrt(n) standard deviations out and pay
O(n^3) per step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimators.cubature import cholesky, measurement, motion, new_landmark
from estimators.gaussian import GaussianFilter, Stacked, kalman_update
from estimators.messages import Observation, Odometry
from estimators.square_buffer import SquareBuffer


class CKFSLAM(GaussianFilter):
    """Cubature Kalman filter SLAM storing the covariance P itself.

    Parameters (initial_capacity, robust): see `GaussianFilter`.
    """

    def covariance(self) -> np.ndarray:
        """The full covariance of [pose, landmarks] (a copy)."""
        return self._p.matrix.copy()

    def _init_cov(self, cov: np.ndarray) -> None:
        self._p = SquareBuffer(cov, self._capacity)

    def _marginal(self, indices: np.ndarray) -> np.ndarray:
        return self._p.matrix[np.ix_(indices, indices)]

    def _predict(self, odometry: Odometry) -> None:
        p = self._p.matrix
        reg = motion(
            self.x[:3], cholesky(p[:3, :3], "CKF pose covariance"), odometry.delta,
            cholesky(odometry.cov, "odometry covariance"),
        )
        self.x[:3] = reg.mean
        p[:3, :3] = reg.covariance(p[:3, :3])
        p[:3, 3:] = reg.gain @ p[:3, 3:]
        p[3:, :3] = p[:3, 3:].T

    def predicted_measurement(self, landmark: int, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cubature moments of a measurement of a known landmark with noise covariance
        `cov`: its mean (2,), covariance W (2, 2, noise included) and Cov(state, z) (n, 2)."""
        if landmark not in self.index:
            raise ValueError(f"landmark {landmark} is not in the state (known: {sorted(self.index)})")
        return self._moments(Stacked.of(np.array([self.index[landmark]]), [Observation(landmark, np.zeros(2), cov)]))

    def _moments(self, st: Stacked) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self._p.matrix
        p_aa = p[np.ix_(st.active, st.active)]
        reg = measurement(self.x[st.active], cholesky(p_aa, "CKF covariance of the pose and observed landmarks"),
                          st.noise_sqrt(), st.slots)
        return reg.mean, reg.covariance(p_aa), p[:, st.active] @ reg.gain.T

    def _correct(self, offsets: np.ndarray, observations: Sequence[Observation]) -> None:
        st = Stacked.of(offsets, observations)
        z_mean, z_cov, p_xz = self._moments(st)
        kalman_update(self._p.matrix, self.x, p_xz, z_cov, st.z - z_mean, "CKF innovation covariance")

    def _augment(self, obs: Observation) -> int:
        n = self.n
        p_pp = self._p.matrix[:3, :3]
        reg = new_landmark(self.x[:3], cholesky(p_pp, "CKF pose covariance"), obs.xy,
                           cholesky(obs.cov, "observation covariance"))
        p_ll = reg.covariance(p_pp)
        p = self._p.grow(2)
        p[n:, :n] = reg.gain @ p[:3, :n]
        p[:n, n:] = p[n:, :n].T
        p[n:, n:] = p_ll
        self.x = np.concatenate([self.x, reg.mean])
        return n
