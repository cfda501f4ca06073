"""What every Gaussian SLAM filter shares: the joint state over pose and landmarks, the
landmark index, the pose history and the outputs of the `Estimator` protocol.

A filter subclasses `GaussianFilter` and supplies only how uncertainty moves: `_init_cov`,
`_predict`, `_correct` (one joint update from observations of landmarks already in the state),
`_augment` (a new landmark) and `_marginal` (a marginal covariance). EKF, CKF and SRCKF thus
differ in nothing else. State layout: x = [x, y, theta, l1x, l1y, l2x, l2y, ...]; landmark ids
map to offsets in order of first sight.

All re-observations of one `update` call are fused at once, so a dense camera frame costs one
O(n^2) pass over the covariance (a rank-2m change for m observations) instead of m passes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from estimators.cubature import cholesky
from estimators.messages import Observation, Odometry, _covariance, _vector
from estimators.models import observe, observe_jacobians, wrap_angle
from estimators.square_buffer import state_capacity, subtract_gram


POSE = np.arange(3)
# The Huber threshold on an observation's innovation, in standard deviations (Mahalanobis
# distance under the predicted innovation covariance): sqrt of the chi-square 99.9 % point with
# 2 dof, so a consistent stream has 0.1 % of its observations down-weighted.
HUBER = 3.7169


class GaussianFilter(ABC):
    """A filter whose belief is one Gaussian over [pose, landmarks].

    initial_capacity: landmarks the covariance buffer holds before it first grows;
    robust: the Huber threshold k (sigmas) on each re-observation's innovation distance d; beyond
    it the observation is fused with its covariance inflated by d / k, so an outlier's pull stays
    bounded while a true but surprising one (a loop closure) still corrects the state over a few
    frames. None fuses everything as given. `downweighted` counts the observations it inflated.
    """

    cheap_pose_covariance = True  # pose() is a 3x3 read: the runner may call it every step

    def __init__(self, *, initial_capacity: int = 16, robust: float | None = HUBER) -> None:
        self._capacity = state_capacity(initial_capacity, type(self).__name__)
        if robust is not None and not (isinstance(robust, (int, float)) and robust > 0):
            raise ValueError(f"{type(self).__name__} robust: expected a positive threshold or None, got {robust!r}")
        self.robust = None if robust is None else float(robust)
        self.reset(np.zeros(3), np.diag([1e-6, 1e-6, 1e-8]))

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        pose = np.array(_vector("reset pose", pose, 3))
        cov = np.array(_covariance("reset cov", cov, 3))
        pose[2] = wrap_angle(pose[2])
        self.x = pose
        self.index: dict[int, int] = {}
        self._history: list[np.ndarray] = []
        self.downweighted = 0
        self._init_cov(cov)

    def predict(self, odometry: Odometry) -> None:
        if not isinstance(odometry, Odometry):
            raise TypeError(f"predict expects an Odometry, got {type(odometry).__name__}")
        self._history.append(self.x[:3].copy())
        self._predict(odometry)
        self.x[2] = wrap_angle(self.x[2])

    def update(self, observations: Sequence[Observation]) -> None:
        """Fuse one frame's observations, in three stages:
        1. every observation of a landmark already in the state, in one joint Kalman update;
        2. each newly seen landmark, in order of first appearance, from its first observation
           (so from the pose already corrected by stage 1);
        3. any further observation of a landmark new in this call, again in one joint update.
        A landmark seen twice simply contributes two measurement rows. For linear models this
        is exactly the sequential result in any order; otherwise it differs only by where the
        models are linearised."""
        for obs in observations:
            if not isinstance(obs, Observation):
                raise TypeError(f"update expects Observations, got {type(obs).__name__}")
        known = [obs for obs in observations if obs.landmark in self.index]
        first: dict[int, Observation] = {}
        repeats = []
        for obs in observations:
            if obs.landmark in first:
                repeats.append(obs)
            elif obs.landmark not in self.index:
                first[obs.landmark] = obs
        self._fuse(known)
        for lid, obs in first.items():
            self.index[lid] = self._augment(obs)
        self._fuse(repeats)

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x[:3].copy(), self._marginal(POSE)

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        return {lid: (self.x[i : i + 2].copy(), self._marginal(np.arange(i, i + 2))) for lid, i in self.index.items()}

    def trajectory(self) -> np.ndarray:
        return np.array(self._history + [self.x[:3]], dtype=float).reshape(-1, 3)

    @property
    def n(self) -> int:
        """The state size."""
        return self.x.shape[0]

    def _weighted(self, observations: list[Observation]) -> list[Observation]:
        """The observations with Huber weights applied (their covariance inflated beyond the
        threshold), judged on the linearised measurement model for every filter alike (pose and
        landmark marginal, the models' Jacobians)."""
        offsets = np.array([self.index[obs.landmark] for obs in observations])
        st = Stacked.of(offsets, observations)
        p_active = self._marginal(st.active)
        pose = self.x[:3]
        out = []
        for obs, offset, slot in zip(observations, offsets, st.slots):
            rows = np.r_[POSE, 3 + 2 * slot, 4 + 2 * slot]
            lm = self.x[offset : offset + 2]
            h = np.hstack(observe_jacobians(pose, lm))
            s = h @ p_active[np.ix_(rows, rows)] @ h.T + obs.cov
            r = obs.xy - observe(pose, lm)
            d = float(np.sqrt(r @ np.linalg.solve(s, r)))
            if d > self.robust:
                obs = Observation(obs.landmark, obs.xy, obs.cov * (d / self.robust))
                self.downweighted += 1
            out.append(obs)
        return out

    def _fuse(self, observations: list[Observation]) -> None:
        """One joint `_correct` from observations of landmarks in the state (if any), Huber-weighted."""
        if observations and self.robust is not None:
            observations = self._weighted(observations)
        if observations:
            self._correct(np.array([self.index[obs.landmark] for obs in observations]), observations)
            self.x[2] = wrap_angle(self.x[2])

    # -- what a filter supplies ---------------------------------------------------------------
    @abstractmethod
    def _init_cov(self, cov: np.ndarray) -> None:
        """Set the covariance (or its factor) of a state holding the pose alone."""

    @abstractmethod
    def _predict(self, odometry: Odometry) -> None:
        """Move the pose x[:3] by odometry and propagate the uncertainty."""

    @abstractmethod
    def _correct(self, offsets: np.ndarray, observations: Sequence[Observation]) -> None:
        """Fuse, jointly, observations[j] of the landmark stored at x[offsets[j]:offsets[j] + 2]
        (offsets may repeat)."""

    @abstractmethod
    def _augment(self, obs: Observation) -> int:
        """Append a newly seen landmark with its full cross-covariance; return its offset."""

    @abstractmethod
    def _marginal(self, indices: np.ndarray) -> np.ndarray:
        """The marginal covariance of x[indices] (a copy)."""


@dataclass(frozen=True, eq=False)
class Stacked:
    """m observations of k distinct landmarks in the state, as one measurement of size 2m.

    active: the state indices they touch, [0, 1, 2, then each landmark's two once] (3 + 2k);
    slots: (m,) which of those k landmarks observation j sees; z: (2m,) the measurements;
    covs: (m, 2, 2) their covariances.
    """

    active: np.ndarray
    slots: np.ndarray
    z: np.ndarray
    covs: np.ndarray

    @classmethod
    def of(cls, offsets: np.ndarray, observations: Sequence[Observation]) -> Stacked:
        landmarks, slots = np.unique(offsets, return_inverse=True)
        active = np.concatenate([np.arange(3), (landmarks[:, None] + np.arange(2)).ravel()])
        z = np.concatenate([obs.xy for obs in observations])
        return cls(active, slots.ravel(), z, np.stack([obs.cov for obs in observations]))

    def noise(self) -> np.ndarray:
        """The block-diagonal covariance R (2m x 2m) of the stacked measurement."""
        return block_diagonal(self.covs)

    def noise_sqrt(self) -> np.ndarray:
        """A block-diagonal lower square root of R."""
        return block_diagonal(cholesky(self.covs, "observation covariance"))


def block_diagonal(blocks: np.ndarray) -> np.ndarray:
    """The (m d x m d) block-diagonal matrix of `blocks` (m, d, d)."""
    m, d, _ = blocks.shape
    out = np.zeros((m, d, m, d))
    out[np.arange(m), :, np.arange(m), :] = blocks
    return out.reshape(m * d, m * d)


def kalman_update(p: np.ndarray, x: np.ndarray, pht: np.ndarray, s: np.ndarray, innovation: np.ndarray,
                  what: str) -> None:
    """x += K innovation and P -= K S K^T, in place, for K = P H^T S^-1 (pht = P H^T, n x q).

    With S = L L^T and M = P H^T L^-T, K S K^T = M M^T, which `subtract_gram` takes off P
    keeping it exactly symmetric. For the optimal gain this equals the Joseph form up to a
    second-order term in the gain's rounding error. `what` names S in an error."""
    l = cholesky(0.5 * (s + s.T), what)
    m = np.linalg.solve(l, pht.T).T
    x += m @ np.linalg.solve(l, innovation)
    subtract_gram(p, m)
