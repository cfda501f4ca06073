"""What every Gaussian SLAM filter shares: the joint state over pose and landmarks, the
landmark index, the pose history and the outputs of the `Estimator` protocol.

A filter subclasses `GaussianFilter` and supplies only how uncertainty moves: `_init_cov`,
`_predict`, `_correct` (one joint update from observations of landmarks already in the state),
`_augment` (a new landmark) and `_marginal` (a marginal covariance). EKF, CKF and SRCKF thus
differ in nothing else. State layout: x = [x, y, theta, l1x, l1y, l2x, l2y, ...]; landmark ids
map to offsets in order of first sight. `CovarianceFilter` is the common part of the two that
store P itself (EKF, CKF): the storage (`estimators.local_area`) and the Kalman update on it.

All re-observations of one `update` call are fused at once, so a dense camera frame costs one
O(n^2) pass over the covariance (a rank-2m change for m observations) instead of m passes, or
one O(n_A^2) pass over a local area of n_A states (`estimators.local_area`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from estimators.cubature import cholesky
from estimators.local_area import POSE, LocalCovariance, local_landmarks_parameter
from estimators.messages import PRIOR_COV, Observation, Odometry, prior
from estimators.models import observe_jacobians_many, observe_many, wrap_angle
from estimators.robust import DEFAULT, Robust, robust_of
from estimators.square_buffer import state_capacity


# The landmarks in the P-form filters' local area when it is chosen (estimators.local_area,
# where the measurements that picked it are quoted).
LOCAL_LANDMARKS = 32


class GaussianFilter(ABC):
    """A filter whose belief is one Gaussian over [pose, landmarks].

    initial_capacity: landmarks the covariance buffer holds before it first grows;
    local_landmarks: the landmarks of the local area the updates work on (exact: the P-form's
    `estimators.local_area`, the factor's `estimators.local_factor`); None keeps the whole
    covariance (or factor) dense;
    robust: the outlier policy (`estimators.robust`) on each re-observation's innovation,
    whitened by its predicted covariance: an observation of weight w is fused with its
    covariance divided by w (left out at w = 0), so under Huber an outlier's pull stays bounded
    while a true but surprising one (a loop closure) still corrects the state over a few frames.
    None fuses everything as given; the default is the project's (`estimators.robust.DEFAULT`).
    `downweighted` counts the observations of weight below 1, `rejected` those of weight 0.
    `nis()` is the last update's normalised innovation squared, for Bar-Shalom's NIS test.
    """

    cheap_pose_covariance = True  # pose() is a 3x3 read: the runner may call it every step

    def __init__(self, *, initial_capacity: int = 16, robust: Robust | str | None = DEFAULT,
                 local_landmarks: int | None = LOCAL_LANDMARKS) -> None:
        self.local_landmarks = local_landmarks_parameter(local_landmarks, type(self).__name__)
        self._capacity = state_capacity(initial_capacity, type(self).__name__)
        self.robust = robust_of(robust, type(self).__name__)
        self.reset(np.zeros(3), PRIOR_COV)

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        pose, cov = prior(pose, cov)
        self.x = pose
        self.index: dict[int, int] = {}
        self._history: list[np.ndarray] = []
        self.downweighted = 0
        self.rejected = 0
        self._nis = (0.0, 0)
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
        self._nis = (0.0, 0)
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

    def nis(self) -> tuple[float, int]:
        """The normalised innovation squared of the last update() and its degrees of freedom:
        r^T S^-1 r over every re-observation it fused or weighed (2 per observation, before the
        outlier policy's weights, with the joint S = H P H^T + R of the linearised model), summed
        over its joint updates; (0.0, 0) when it re-observed nothing. For a consistent filter
        its sum over steps follows chi2 of the summed degrees of freedom."""
        return self._nis

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        return {lid: (self.x[i : i + 2].copy(), self._marginal(np.arange(i, i + 2))) for lid, i in self.index.items()}

    def trajectory(self) -> np.ndarray:
        return np.array(self._history + [self.x[:3]], dtype=float).reshape(-1, 3)

    def predicted(self, ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """What this filter expects to observe of the landmarks `ids` (all in the state) from
        its current pose: the predicted observations (m, 2) in the robot frame and their joint
        covariance H P H^T (2m, 2m), the pose-landmark and landmark-landmark cross terms
        included, through the filter's own linearisation: what an associator (`associators`)
        gates detections by. The state is not changed."""
        missing = [i for i in ids if i not in self.index]
        if missing:
            raise KeyError(f"predicted: landmarks {missing} are not in the state")
        m = len(ids)
        if m == 0:
            return np.zeros((0, 2)), np.zeros((0, 0))
        st = Stacked.at(np.array([self.index[i] for i in ids]))
        h, innovation = self._linearise(st)
        return -innovation.reshape(m, 2), h @ self._marginal(st.active) @ h.T

    def covariance(self) -> np.ndarray:
        """The full covariance of [pose, landmarks] (a copy), in the state's layout."""
        return self._marginal(np.arange(self.n))

    @property
    def n(self) -> int:
        """The state size."""
        return self.x.shape[0]

    def _projected(self, st: Stacked, lin: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """H P_active H^T (2m x 2m) of the linearised measurement model `lin` = (H, innovation):
        with R added, the innovation covariance S every filter alike judges an innovation by (the
        outlier policy, the NIS) and the EKF updates with."""
        h = lin[0]
        return h @ self._marginal(st.active) @ h.T

    def _weights(self, st: Stacked, lin: tuple[np.ndarray, np.ndarray], s: np.ndarray) -> np.ndarray:
        """The policy's weight of each stacked observation: observation j's innovation whitened
        by the j-th 2 x 2 diagonal block of the innovation covariance `s`."""
        m = st.covs.shape[0]
        blocks = s.reshape(m, 2, m, 2)[np.arange(m), :, np.arange(m), :]
        r = lin[1].reshape(m, 2)
        return self.robust.weight(np.sqrt(np.einsum("ji,ji->j", r, np.linalg.solve(blocks, r[:, :, None])[:, :, 0])))

    def _fuse(self, observations: list[Observation]) -> None:
        """One joint `_correct` from observations of landmarks in the state (if any), weighted
        by the outlier policy; their NIS is added to the update's (`nis`)."""
        if not observations:
            return
        st = self._stacked(observations)
        lin = self._linearise(st)
        projected = self._projected(st, lin)
        s = projected + st.noise()
        l = cholesky(0.5 * (s + s.T), "innovation covariance")
        white = np.linalg.solve(l, lin[1])
        self._nis = (self._nis[0] + float(white @ white), self._nis[1] + white.shape[0])
        if self.robust.active:
            w = self._weights(st, lin, s)
            self.downweighted += int((w < 1).sum())
            if not w.all():
                self.rejected += int((w == 0).sum())
                observations = [obs for obs, keep in zip(observations, w > 0) if keep]
                if not observations:
                    return
                st, w = self._stacked(observations), w[w > 0]
                lin = self._linearise(st)
                projected = self._projected(st, lin)
            st = replace(st, covs=st.covs / w[:, None, None])
            s = projected + st.noise()
        self._correct(st, lin, s)
        self.x[2] = wrap_angle(self.x[2])

    def _stacked(self, observations: list[Observation]) -> Stacked:
        st = Stacked.of(np.array([self.index[obs.landmark] for obs in observations]), observations)
        self._focus(st.active)
        return st

    def _linearise(self, st: Stacked) -> tuple[np.ndarray, np.ndarray]:
        """The measurement model of `st` linearised for this filter: (H, innovation) at the
        current estimate (a first-estimates filter evaluates H elsewhere)."""
        return linearised(self.x, st)

    def _focus(self, active: np.ndarray) -> None:
        """Called before a joint update touching x[active] (a sorted array of state indices):
        a filter working on a local area moves it there. Nothing by default."""

    # -- what a filter supplies ---------------------------------------------------------------
    @abstractmethod
    def _init_cov(self, cov: np.ndarray) -> None:
        """Set the covariance (or its factor) of a state holding the pose alone."""

    @abstractmethod
    def _predict(self, odometry: Odometry) -> None:
        """Move the pose x[:3] by odometry and propagate the uncertainty."""

    @abstractmethod
    def _correct(self, st: Stacked, lin: tuple[np.ndarray, np.ndarray], s: np.ndarray) -> None:
        """Fuse, jointly, the stacked observations `st` of landmarks in the state (their
        covariances already divided by the policy's weights); `lin` is the filter's
        `_linearise(st)`, `s` its innovation covariance H P H^T + R with those covariances."""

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
        return cls.at(offsets, np.concatenate([obs.xy for obs in observations]),
                      np.stack([obs.cov for obs in observations]))

    @classmethod
    def at(cls, offsets: np.ndarray, z: np.ndarray | None = None, covs: np.ndarray | None = None) -> Stacked:
        """One observation of the landmark at each state offset of `offsets` (their values z
        (2m,) and covs (m, 2, 2); none: zeros, a prediction's layout)."""
        m = len(offsets)
        landmarks, slots = np.unique(offsets, return_inverse=True)
        active = np.concatenate([POSE, (landmarks[:, None] + np.arange(2)).ravel()])
        return cls(active, slots.ravel(), np.zeros(2 * m) if z is None else z,
                   np.zeros((m, 2, 2)) if covs is None else covs)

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


def linearised(x: np.ndarray, st: Stacked, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The stacked measurement's Jacobian H on the active states (2m x active) at x (or at the
    state `at`, laid out as x), and the innovation z - h(x) (2m,)."""
    def observed(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation j's pose and landmark in `state` ((m, 3), (m, 2))."""
        lms = state[st.active[3:]].reshape(-1, 2)[st.slots]
        return np.broadcast_to(state[:3], lms.shape[:1] + (3,)), lms

    poses, lms = observed(x)
    h_pose, h_lm = observe_jacobians_many(*(observed(at) if at is not None else (poses, lms)))
    m = lms.shape[0]
    h = np.zeros((m, 2, st.active.shape[0]))
    h[:, :, :3] = h_pose
    cols = 3 + 2 * st.slots[:, None] + np.arange(2)  # m x 2: observation j's landmark columns
    h[np.arange(m)[:, None, None], np.arange(2)[None, :, None], cols[:, None, :]] = h_lm
    return h.reshape(2 * m, -1), st.z - observe_many(poses, lms).ravel()


def whiten(h: np.ndarray, s: np.ndarray, innovation: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """C = H^T L^-T and w = L^-1 innovation for S = L L^T (H is q x active): the Kalman update
    on the active columns, x += M w and P -= M M^T with M = P[:, active] C (= K L), so that
    K S K^T = M M^T comes off P exactly symmetrically. For the optimal gain this equals the
    Joseph form up to a second-order term in the gain's rounding error. `what` names S in an
    error."""
    l = cholesky(0.5 * (s + s.T), what)
    return np.linalg.solve(l, h).T, np.linalg.solve(l, innovation)


class CovarianceFilter(GaussianFilter):
    """A filter storing the covariance P itself (EKF, CKF), in a `LocalCovariance` (Guivant &
    Nebot's compressed filter, exact: see `estimators.local_area`). Parameters: see
    `GaussianFilter`.
    """

    @property
    def flushes(self) -> int:
        """How often a local area was written back into the dense P since the last reset."""
        return self._p.flushes

    def _init_cov(self, cov: np.ndarray) -> None:
        self._p = LocalCovariance(cov, self._capacity, self.local_landmarks)

    def _marginal(self, indices: np.ndarray) -> np.ndarray:
        return self._p.block(indices)

    def covariance(self) -> np.ndarray:
        return self._p.full().copy()

    def _focus(self, active: np.ndarray) -> None:
        self._p.focus(active, self.x)

    def _move_pose(self, mean: np.ndarray, f: np.ndarray, p_pp: np.ndarray) -> None:
        """A prediction to pose `mean` with pose Jacobian f (3 x 3) and pose covariance p_pp."""
        self.x[:3] = mean
        self._p.transform_pose(f, p_pp)

    def _kalman(self, active: np.ndarray, h: np.ndarray, s: np.ndarray, innovation: np.ndarray, what: str) -> None:
        """The Kalman update by a measurement with Jacobian h on x[active] (q x active),
        innovation covariance s and innovation (see `whiten`)."""
        c, w = whiten(h, s, innovation, what)
        self._p.downdate(active, c, w, self.x)

    def _append(self, mean: np.ndarray, g: np.ndarray, p_ll: np.ndarray) -> int:
        """A new landmark at `mean` with Jacobian g (2 x 3) on the pose and covariance p_ll;
        returns its offset."""
        n = self.n
        self._p.append(g, p_ll)
        self.x = np.concatenate([self.x, mean])
        return n
