"""Square-root cubature Kalman filter SLAM: the CKF of `estimators.ckf` carried by a factor S
of the covariance, P = S S^T, which is never formed to be updated.

The cubature points and regressions are the CKF's (`estimators.cubature`); only the storage
differs. S is square and keeps one invariant: its first three columns are zero outside the pose
rows (P = S S^T then reads "pose given the rest" in those columns). With it
- a prediction is O(n): the pose rows become gain S[:3, 3:] and tria([gain S[:3, :3], noise]);
- a new landmark appends two rows [gain S[:3, :], its noise factor] and two columns, and an
  upper triangularisation (`tria_upper`) of the 5 x 5 block of the pose columns and the new
  columns restores the invariant, O(n);
- the update of one frame, m observations of k landmarks (H is 2m x n, nonzero in 3 + 2k
  columns), is the exact Kalman downdate P - P H^T W^-1 H P as S <- S Omega, where
  Omega Omega^T = I - V W^-1 V^T, V = S^T H^T. Omega differs from I only on the
  (3 + 2m)-dimensional span Q of the pose columns and V, where it is an upper-triangular factor
  taken by QR from the array [[R^1/2, B^T], [0, J]] (B = Q^T V, J the exchange matrix), never by
  subtraction; being upper triangular it keeps the invariant. Cost: S Q and one rank-(3 + 2m)
  change of S, O(n^2).
"""

from __future__ import annotations


import numpy as np

from estimators.cubature import cholesky, measurement, motion, new_landmark, tria, tria_upper
from estimators.gaussian import GaussianFilter, Stacked
from estimators.messages import Observation, Odometry
from estimators.square_buffer import SquareBuffer, add_product


def factor_downdate(noise_sqrt: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For W = R + B^T B (R = noise_sqrt noise_sqrt^T, B is k x q): a lower square root of W
    and an upper-triangular U with U U^T = I - B W^-1 B^T, both from one QR (`tria`)."""
    k, nz = b.shape
    c = noise_sqrt.shape[1]
    array = np.zeros((nz + k, c + k))
    array[:nz, :c] = noise_sqrt
    array[:nz, c:] = b.T
    array[nz:, c:] = np.eye(k)[::-1]
    t = tria(array)
    return t[:nz, :nz], t[nz:, nz:][::-1, ::-1]


class SRCKFSLAM(GaussianFilter):
    """Square-root cubature Kalman filter SLAM storing a square root S of the covariance.

    Parameters (initial_capacity, robust): see `GaussianFilter`.
    """

    def _init_cov(self, cov: np.ndarray) -> None:
        self._s = SquareBuffer(cholesky(cov, "reset cov"), self._capacity)

    def _marginal(self, indices: np.ndarray) -> np.ndarray:
        rows = self._s.matrix[indices]
        return rows @ rows.T

    def _predict(self, odometry: Odometry) -> None:
        s = self._s.matrix
        reg = motion(self.x[:3], tria(s[:3]), odometry.delta, cholesky(odometry.cov, "odometry covariance"))
        self.x[:3] = reg.mean
        s[:3, :3] = tria(np.hstack([reg.gain @ s[:3, :3], reg.noise]))
        s[:3, 3:] = reg.gain @ s[:3, 3:]

    def _correct(self, st: Stacked, lin: tuple[np.ndarray, np.ndarray] | None) -> None:
        s = self._s.matrix
        s_a = s[st.active]  # (3 + 2k) x n
        reg = measurement(self.x[st.active], tria(s_a), st.noise_sqrt(), st.slots)
        v = s_a.T @ reg.gain.T  # n x 2m
        q_o = np.linalg.qr(v[3:])[0]  # with e_0..e_2 it spans every column of v
        b = np.vstack([v[:3], q_o.T @ v[3:]])  # v = Q b
        y = np.hstack([s[:, :3], s[:, 3:] @ q_o])  # S Q
        w, u = factor_downdate(reg.noise, b)
        gain = y @ np.linalg.solve(w.T, np.linalg.solve(w, b.T)).T  # S V W^-1 = P H^T W^-1
        self.x += gain @ (st.z - reg.mean)
        change = y @ (u - np.eye(u.shape[0]))  # S <- S + S Q (U - I) Q^T
        s[:, :3] += change[:, :3]
        add_product(s[:, 3:], change[:, 3:], q_o)

    def _augment(self, obs: Observation) -> int:
        n = self.n
        s_p = self._s.matrix[:3].copy()
        reg = new_landmark(self.x[:3], tria(s_p), obs.xy, cholesky(obs.cov, "observation covariance"))
        s = self._s.grow(2)
        s[n:, 3:n] = reg.gain @ s_p[:, 3:]
        # columns 0..2 and n, n + 1 are zero outside the pose and new rows: their block, with
        # the new landmark's noise, triangularised upwards, is zero in the new rows' 0..2
        block = np.zeros((5, 3 + reg.noise.shape[1]))
        block[:3, :3] = s_p[:, :3]
        block[3:, :3] = reg.gain @ s_p[:, :3]
        block[3:, 3:] = reg.noise
        cols = np.r_[0:3, n : n + 2]
        s[np.ix_(cols, cols)] = tria_upper(block)
        self.x = np.concatenate([self.x, reg.mean])
        return n
