"""Cubature Kalman filter SLAM on the active subspace, at the cost of an EKF.

Cubature points cover only what a model touches (`estimators.cubature`): pose and odometry
noise for a prediction (m = 6, so the noise goes through the motion model), pose and the
observed landmark for an update (m = 5, additive measurement noise), pose and measurement for a
new landmark. The statistical linear regression of the propagated points gives the rest of the
state exactly: a prediction rewrites the 3 pose rows (O(n)), an update is the Kalman update with
the regression's H, P_xz = P[:, active] H^T, and a rank-2 downdate of P (O(n^2)).
A naive CKF over the full state would put its points sqrt(n) standard deviations out and pay
O(n^3) per step.
"""

from __future__ import annotations

import numpy as np

from estimators.cubature import cholesky, measurement, motion, new_landmark
from estimators.gaussian import GaussianFilter
from estimators.messages import Observation, Odometry
from estimators.square_buffer import SquareBuffer, state_capacity, subtract_gram


def active(offset: int) -> np.ndarray:
    """State indices an observation of the landmark at `offset` touches: pose, landmark."""
    return np.array([0, 1, 2, offset, offset + 1])


class CKFSLAM(GaussianFilter):
    """Cubature Kalman filter SLAM storing the covariance P itself.

    initial_capacity: landmarks the covariance buffer holds before it first grows.
    """

    def __init__(self, *, initial_capacity: int = 16) -> None:
        self._capacity = state_capacity(initial_capacity, type(self).__name__)
        super().__init__()

    def covariance(self) -> np.ndarray:
        """The full covariance of [pose, landmarks] (a copy)."""
        return self._p.matrix.copy()

    def _init_cov(self, cov: np.ndarray) -> None:
        self._p = SquareBuffer(cov, self._capacity)

    def _cov_block(self, start: int, stop: int) -> np.ndarray:
        return self._p.matrix[start:stop, start:stop].copy()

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
        return self._moments(self.index[landmark], cov)

    def _moments(self, offset: int, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self._p.matrix
        a = active(offset)
        p_aa = p[np.ix_(a, a)]
        reg = measurement(self.x[a], cholesky(p_aa, f"CKF covariance of pose and landmark at {offset}"),
                          cholesky(cov, "observation covariance"))
        return reg.mean, reg.covariance(p_aa), p[:, a] @ reg.gain.T

    def _correct(self, offset: int, obs: Observation) -> None:
        z_mean, z_cov, p_xz = self._moments(offset, obs.cov)
        w = cholesky(z_cov, "CKF innovation covariance")
        g = np.linalg.solve(w, p_xz.T).T  # K = g w^-1, K W K^T = g g^T
        self.x += g @ np.linalg.solve(w, obs.xy - z_mean)
        subtract_gram(self._p.matrix, g)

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
