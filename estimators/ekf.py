"""The paper's EKF-SLAM with known data association, at O(n^2) per frame of observations.

Only the pose rows move in a prediction (O(n)); m observations of k landmarks touch the pose and
those landmarks only, so H is nonzero in 3 + 2k columns, P H^T is the n x 2m product of those
columns of P with H's, and the covariance update is one rank-2m downdate. Models and Jacobians
come from `estimators.models` alone.

Covariance update (`estimators.gaussian.kalman_update`): P <- P - M M^T with M = P H^T L^-T,
S = L L^T. For the optimal gain this equals the Joseph form (I - KH) P (I - KH)^T + K R K^T
exactly; the two differ only by E S^-1 E^T, where E = K S - P H^T is the rounding error of the
gain, a second-order term. M M^T is taken off exactly symmetrically and every other block write
mirrors its transpose, so P stays exactly symmetric; positive semi-definiteness is tested on
long runs (tests/test_ekf.py).

P lives in a `SquareBuffer` whose capacity doubles, so adding a landmark is O(n) amortised
instead of an O(n^2) reallocation each time, and the downdate runs block-wise in place.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimators.gaussian import GaussianFilter, Stacked, kalman_update
from estimators.messages import Observation, Odometry
from estimators.square_buffer import SquareBuffer
from estimators.models import (
    compose,
    compose_jacobians,
    inverse_observe,
    inverse_observe_jacobians,
    observe_jacobians,
    observe_many,
)


class EKFSLAM(GaussianFilter):
    """Extended Kalman filter SLAM over [pose, landmarks] (the paper's estimator).

    Parameters (initial_capacity, robust): see `GaussianFilter`.
    """

    @property
    def P(self) -> np.ndarray:
        """The full covariance of [pose, landmarks] (a view)."""
        return self._p.matrix

    def _init_cov(self, cov: np.ndarray) -> None:
        self._p = SquareBuffer(cov, self._capacity)

    def _marginal(self, indices: np.ndarray) -> np.ndarray:
        return self.P[np.ix_(indices, indices)]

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

    def _correct(self, offsets: np.ndarray, observations: Sequence[Observation]) -> None:
        st = Stacked.of(offsets, observations)
        pose = self.x[:3]
        lms = self.x[offsets[:, None] + np.arange(2)]  # m x 2
        h = np.zeros((st.z.shape[0], st.active.shape[0]))  # H on the active columns
        for j, (slot, lm) in enumerate(zip(st.slots, lms)):
            h_pose, h_lm = observe_jacobians(pose, lm)
            h[2 * j : 2 * j + 2, :3] = h_pose
            h[2 * j : 2 * j + 2, 3 + 2 * slot : 5 + 2 * slot] = h_lm
        innovation = st.z - observe_many(np.broadcast_to(pose, (len(lms), 3)), lms).ravel()
        pht = self.P[:, st.active] @ h.T  # n x 2m
        s = h @ pht[st.active] + st.noise()
        kalman_update(self.P, self.x, pht, s, innovation, "EKF innovation covariance")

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
