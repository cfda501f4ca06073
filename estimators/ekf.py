"""The paper's EKF-SLAM with known data association, at O(n^2) per landmark update.

Only the pose rows move in a prediction (O(n)); an observation touches the pose and one
landmark, so P H^T is an n x 2 product of the five active columns and the covariance update is
a rank-2 downdate. Models and Jacobians come from `estimators.models` alone.

Covariance update: P <- P - M M^T with M = P H^T L^-T, S = L L^T. For the optimal gain this
equals the Joseph form (I - KH) P (I - KH)^T + K R K^T exactly; the two differ only by
E S^-1 E^T, where E = K S - P H^T is the rounding error of the gain, a second-order term. M M^T
is symmetric by construction and every other block write mirrors its transpose, so P stays
exactly symmetric; positive semi-definiteness is tested on long runs (tests/test_ekf.py).

P lives in a `SquareBuffer` whose capacity doubles, so adding a landmark is O(n) amortised
instead of an O(n^2) reallocation each time, and the downdate runs block-wise in place.
"""

from __future__ import annotations

import numpy as np

from estimators.gaussian import GaussianFilter
from estimators.messages import Observation, Odometry
from estimators.square_buffer import SquareBuffer, state_capacity, subtract_gram
from estimators.models import (
    compose,
    compose_jacobians,
    inverse_observe,
    inverse_observe_jacobians,
    observe,
    observe_jacobians,
)


def _inverse_cholesky_2x2(s: np.ndarray) -> np.ndarray:
    """L^-1 for the lower Cholesky factor L of a 2x2 positive definite S (S^-1 = L^-T L^-1)."""
    a = np.sqrt(s[0, 0])
    b = s[1, 0] / a
    c2 = s[1, 1] - b * b
    if not (a > 0.0 and c2 > 0.0):
        raise ValueError(f"EKF innovation covariance is not positive definite: {s.tolist()}")
    c = np.sqrt(c2)
    return np.array([[1.0 / a, 0.0], [-b / (a * c), 1.0 / c]])


class EKFSLAM(GaussianFilter):
    """Extended Kalman filter SLAM over [pose, landmarks] (the paper's estimator).

    initial_capacity: landmarks the covariance buffer holds before it first grows.
    """

    def __init__(self, *, initial_capacity: int = 16) -> None:
        self._capacity = state_capacity(initial_capacity, type(self).__name__)
        super().__init__()

    @property
    def P(self) -> np.ndarray:
        """The full covariance of [pose, landmarks] (a view)."""
        return self._p.matrix

    def _init_cov(self, cov: np.ndarray) -> None:
        self._p = SquareBuffer(cov, self._capacity)

    def _cov_block(self, start: int, stop: int) -> np.ndarray:
        return self.P[start:stop, start:stop].copy()

    # -- the filter ---------------------------------------------------------------------------
    def _predict(self, odometry: Odometry) -> None:
        pose = self.x[:3].copy()
        f, g = compose_jacobians(pose, odometry.delta)
        self.x[:3] = compose(pose, odometry.delta)
        p_pp = f @ self.P[:3, :3] @ f.T + g @ odometry.cov @ g.T
        self.P[:3, :3] = 0.5 * (p_pp + p_pp.T)
        if self.n > 3:
            cross = f @ self.P[:3, 3:]
            self.P[:3, 3:] = cross
            self.P[3:, :3] = cross.T

    def _correct(self, offset: int, obs: Observation) -> None:
        pose, lm = self.x[:3], self.x[offset : offset + 2]
        h_pose, h_lm = observe_jacobians(pose, lm)
        innovation = obs.xy - observe(pose, lm)
        pht = self.P[:, :3] @ h_pose.T + self.P[:, offset : offset + 2] @ h_lm.T  # n x 2
        s = h_pose @ pht[:3] + h_lm @ pht[offset : offset + 2] + obs.cov
        l_inv = _inverse_cholesky_2x2(0.5 * (s + s.T))
        m = pht @ l_inv.T  # K = M L^-1, K S K^T = M M^T
        self.x += m @ (l_inv @ innovation)
        subtract_gram(self.P, m)

    def _augment(self, obs: Observation) -> int:
        n = self.n
        pose = self.x[:3].copy()
        g_pose, g_z = inverse_observe_jacobians(pose, obs.xy)
        cross = g_pose @ self.P[:3, :]  # 2 x n
        p_ll = g_pose @ self.P[:3, :3] @ g_pose.T + g_z @ obs.cov @ g_z.T
        p = self._p.grow(2)
        self.x = np.concatenate([self.x, inverse_observe(pose, obs.xy)])
        p[n:, :n] = cross
        p[:n, n:] = cross.T
        p[n:, n:] = 0.5 * (p_ll + p_ll.T)
        return n
