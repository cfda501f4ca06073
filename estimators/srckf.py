"""Square-root cubature Kalman filter SLAM: the CKF of `estimators.ckf` carried by a factor S
of the covariance, P = S S^T, which is never formed to be updated.

The cubature points and regressions are the CKF's (`estimators.cubature`); only the storage
differs. S is square and keeps one invariant: its first three columns are zero outside the pose
rows (P = S S^T then reads "pose given the rest" in those columns). Its columns are otherwise
arbitrary, and `estimators.local_factor` orders them so that the rows of a local area A (the pose
and the landmarks near it) are zero right of the first d columns (d is at most about
GROWTH (3 + 2 local_landmarks), `estimators.local_area`): every operation below touches only
rows of A and so only the n x d block S[:, :d] (with no area, d = n). With it
- a prediction is O(d): the pose rows become gain S[:3, 3:d] and tria([gain S[:3, :3], noise]);
- a new landmark (it joins A) gets two rows [gain S[:3, :d], its noise factor] and two columns,
  put at d, d + 1; an upper triangularisation (`tria_upper`) of the 5 x 5 block of the pose
  columns and the new columns restores the invariant, O(n);
- the update of one frame, m observations of k landmarks of A (H is 2m x n, nonzero in 3 + 2k
  columns), is the exact Kalman downdate P - P H^T W^-1 H P as S <- S Omega, where
  Omega Omega^T = I - V W^-1 V^T, V = S^T H^T (zero below row d). Omega differs from I only on
  the (3 + 2m)-dimensional span Q of the pose columns and V, where it is an upper-triangular
  factor taken by QR from the array [[R^1/2, B^T], [0, J]] (B = Q^T V, J the exchange matrix),
  never by subtraction; being upper triangular it keeps the invariant. Cost: S[:, :d] Q and one
  rank-(3 + 2m) change of S[:, :d], exact: the area's rows take it at once, O(n_A d m), the
  others' means at once and their factor later (`LocalFactor.defer`: O(n d + d^2 m) a frame,
  O(n d^2) when the area changes; O(n^2 m) dense);
- bringing an observed landmark into A, or choosing a smaller A, rotates columns of S
  (`LocalFactor.focus`: O(n (n - d)) per admission call, O(n d^2) per new area).
"""

from __future__ import annotations


import numpy as np

from estimators.cubature import cholesky, measurement, motion, new_landmark, tria, tria_upper
from estimators.gaussian import GaussianFilter, Stacked
from estimators.local_factor import LocalFactor
from estimators.messages import Observation, Odometry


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
    """Square-root cubature Kalman filter SLAM storing a square root S of the covariance, whose
    local area's rows alone occupy its first d columns, so that updates touch only those (exact:
    see `estimators.local_factor`). Parameters (initial_capacity, robust, local_landmarks): see
    `GaussianFilter`.
    """

    @property
    def admissions(self) -> int:
        """Landmarks admitted into the local area since the last reset."""
        return self._s.admissions

    @property
    def shrinks(self) -> int:
        """How often the local area was chosen anew since the last reset."""
        return self._s.shrinks

    def _init_cov(self, cov: np.ndarray) -> None:
        self._s = LocalFactor(cholesky(cov, "reset cov"), self._capacity, self.local_landmarks)

    def _focus(self, active: np.ndarray) -> None:
        self._s.focus(active, self.x)

    def _marginal(self, indices: np.ndarray) -> np.ndarray:
        rows = self._s.rows(indices)
        return rows @ rows.T

    def _predict(self, odometry: Odometry) -> None:
        s = self._s.active  # the pose rows are zero right of it
        reg = motion(self.x[:3], tria(s[:3]), odometry.delta, cholesky(odometry.cov, "odometry covariance"))
        self.x[:3] = reg.mean
        s[:3, :3] = tria(np.hstack([reg.gain @ s[:3, :3], reg.noise]))
        s[:3, 3:] = reg.gain @ s[:3, 3:]

    def _correct(self, st: Stacked, lin: tuple[np.ndarray, np.ndarray], s: np.ndarray) -> None:
        store = self._s
        s = store.active  # n x d; `_focus` put the observed landmarks in the area
        s_a = s[st.active]  # (3 + 2k) x d
        reg = measurement(self.x[st.active], tria(s_a), st.noise_sqrt(), st.slots)
        v = s_a.T @ reg.gain.T  # d x 2m (the rows d.. of S^T H^T are zero)
        q_o = np.linalg.qr(v[3:])[0]  # with e_0..e_2 it spans every column of v
        b = np.vstack([v[:3], q_o.T @ v[3:]])  # v = Q b
        w, u = factor_downdate(reg.noise, b)
        # x += S V W^-1 innovation (S V W^-1 = P H^T W^-1, the gain) = S Q g
        g = np.linalg.solve(w.T, np.linalg.solve(w, b.T)).T @ (st.z - reg.mean)
        u -= np.eye(u.shape[0])  # S <- S + S Q (U - I) Q^T, the area's rows now
        area = store.area_rows
        rows = s[area]
        y = np.hstack([rows[:, :3], rows[:, 3:] @ q_o])  # their S Q
        self.x[area] += y @ g
        rows[:, :3] += y[:, :3] @ u[:3, :3]  # y[:, :3] is zero outside the pose rows, U upper triangular
        rows[:, 3:] += (y @ u[:, 3:]) @ q_o.T
        s[area] = rows
        store.defer(q_o, u, g, self.x)  # the other rows: their mean now, their factor later

    def _augment(self, obs: Observation) -> int:
        n = self.n
        s_p = self._s.active[:3].copy()  # the pose rows, zero right of the active columns
        reg = new_landmark(self.x[:3], tria(s_p), obs.xy, cholesky(obs.cov, "observation covariance"))
        c = self._s.append()  # the new columns are c, c + 1, the new rows n, n + 1
        s = self._s.matrix
        s[n:, 3:c] = reg.gain @ s_p[:, 3:]
        # columns 0..2 and c, c + 1 are zero outside the pose and new rows: their block, with
        # the new landmark's noise, triangularised upwards, is zero in the new rows' 0..2
        block = np.zeros((5, 3 + reg.noise.shape[1]))
        block[:3, :3] = s_p[:, :3]
        block[3:, :3] = reg.gain @ s_p[:, :3]
        block[3:, 3:] = reg.noise
        rows, cols = np.r_[0:3, n : n + 2], np.r_[0:3, c : c + 2]
        s[np.ix_(rows, cols)] = tria_upper(block)
        self.x = np.concatenate([self.x, reg.mean])
        return n
