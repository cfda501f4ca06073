"""The factor graph shared by iSAM2 and the batch optimum: keys, noise models, the exact xy
factor, and the bookkeeping that turns reset / predict / update into new factors and guesses.

The measurement factor is gtsam_unstable's `DeltaFactor` (shipped in the same gtsam wheel): its
error is `Pose2.transformTo(l) - z = R(theta)^T (l - t) - z`, i.e. exactly `models.observe - z`,
whitened by the observation's own 2x2 covariance, with analytic Jacobians in C++. Rejected
alternatives, measured (results/perf.md): `BearingRangeFactor2D` with a polar-transformed
covariance is a different model (it moves the optimum), and `gtsam.CustomFactor` is exact but
slow inside GTSAM's optimisers.

Frames: GTSAM perturbs a Pose2 in its own frame (translation in the body frame), while the
framework's pose covariances are in world (x, y, theta). `pose_cov_to_gtsam` and
`pose_cov_from_gtsam` convert between the two.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Collection, Iterable, Sequence

import gtsam
import gtsam_unstable
import numpy as np
from gtsam.symbol_shorthand import L, X

from estimators.gaussian import Stacked, linearised
from estimators.messages import PRIOR_COV, Observation, Odometry, prior
from estimators.models import compose, inverse_observe, rotation, wrap_angle
from estimators.robust import NONE, Robust



def pose_key(step: int) -> int:
    """The key of the pose after `step` odometry steps (X(0) is the reset pose)."""
    return X(step)


def landmark_key(landmark: int) -> int:
    """The key of a landmark id; ids must be non-negative (GTSAM symbol indices are unsigned)."""
    if landmark < 0:
        raise ValueError(f"Observation.landmark: GTSAM estimators need ids >= 0, got {landmark}")
    return L(landmark)


def noise(cov: np.ndarray) -> gtsam.noiseModel.Gaussian:
    """A Gaussian noise model with exactly this covariance."""
    return gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=float))


def _frame(theta: float) -> np.ndarray:
    """d(world pose) / d(GTSAM tangent) at heading theta: blockdiag(R(theta), 1)."""
    j = np.eye(3)
    j[:2, :2] = rotation(theta)
    return j


def pose_cov_to_gtsam(pose: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """A world-frame pose covariance expressed in GTSAM's Pose2 tangent space at `pose`."""
    j = _frame(pose[2])
    return j.T @ cov @ j


def pose_cov_from_gtsam(pose: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """A GTSAM Pose2 tangent-space covariance at `pose` expressed in world (x, y, theta)."""
    j = _frame(pose[2])
    out = j @ cov @ j.T
    return 0.5 * (out + out.T)


def pose_array(pose: gtsam.Pose2) -> np.ndarray:
    return np.array([pose.x(), pose.y(), wrap_angle(pose.theta())])


class IndeterminateError(RuntimeError):
    """GTSAM found the linear system indeterminate: some variable no factor constrains enough."""


_INDETERMINATE = re.compile(
    r"Indeterminate linear system detected while working near variable\s+\d+\s+\(Symbol: ([a-z])(\d+)\)")
_VARIABLES = {"x": "pose", "l": "landmark"}


def explained(method: Callable) -> Callable:
    """`method` with GTSAM's indeterminate-system error (a page of text naming a raw key) turned
    into one line naming the pose or landmark and the likely reason."""

    @functools.wraps(method)
    def call(*args, **kwargs):
        try:
            return method(*args, **kwargs)
        except RuntimeError as err:
            found = _INDETERMINATE.search(str(err))
            if found is None:
                raise
            what = f"{_VARIABLES.get(found[1], 'variable')} {found[2]}"
            raise IndeterminateError(
                f"GTSAM: the linear system is indeterminate near {what}: no factor constrains it enough "
                "(e.g. a landmark all of whose observations a redescending kernel such as tukey weighs 0)"
            ) from None

    return call


KERNELS = {"huber": gtsam.noiseModel.mEstimator.Huber, "cauchy": gtsam.noiseModel.mEstimator.Cauchy,
           "tukey": gtsam.noiseModel.mEstimator.Tukey}  # estimators.robust's kinds as GTSAM's M-estimators


def kernel(robust: Robust) -> gtsam.noiseModel.mEstimator.Base:
    """GTSAM's M-estimator of an (active) outlier policy, with its threshold."""
    return KERNELS[robust.kind].Create(robust.threshold)


def xy_noise(cov: np.ndarray, robust: Robust) -> gtsam.noiseModel.Base:
    """The observation's Gaussian noise, under the policy's kernel when it has one (weighing
    the residual whitened by `cov`)."""
    gaussian = noise(cov)
    if not robust.active:
        return gaussian
    return gtsam.noiseModel.Robust.Create(kernel(robust), gaussian)


def xy_factor(step: int, obs: Observation, robust: Robust = NONE) -> gtsam.NoiseModelFactor:
    """The exact measurement factor: error R(theta)^T (l - t) - obs.xy, noise obs.cov (under the
    outlier policy's kernel)."""
    return gtsam_unstable.DeltaFactor(pose_key(step), landmark_key(obs.landmark), obs.xy,
                                      xy_noise(obs.cov, robust))


def odometry_factor(step: int, odometry: Odometry) -> gtsam.BetweenFactorPose2:
    """The motion factor from pose step - 1 to pose step.

    odometry.cov is additive noise on (dx, dy, dtheta) in the frame of the pose before the step,
    as the filters use it; GTSAM perturbs the delta in its own frame, so the covariance is
    rotated by dtheta (for Victoria Park's steps a tiny rotation, but exact)."""
    delta = odometry.delta
    return gtsam.BetweenFactorPose2(
        pose_key(step - 1), pose_key(step), gtsam.Pose2(*delta), noise(pose_cov_to_gtsam(delta, odometry.cov))
    )


def prior_factor(pose: np.ndarray, cov: np.ndarray) -> gtsam.PriorFactorPose2:
    """The prior on X(0); `cov` is in world (x, y, theta)."""
    return gtsam.PriorFactorPose2(pose_key(0), gtsam.Pose2(*pose), noise(pose_cov_to_gtsam(pose, cov)))


def time_series(keys: Sequence[int], estimate: gtsam.Values) -> np.ndarray:
    """The Pose2 values of `keys` as an (N, 3) array with wrapped headings.

    All poses are read in one C++ call (`extractPose2`, in key order, as `allPose2s` lists
    them) instead of one Python call per key: about ten times faster on thousands of poses."""
    stored = np.asarray(gtsam.utilities.allPose2s(estimate).keys(), dtype=np.uint64)
    wanted = np.asarray(keys, dtype=np.uint64).reshape(-1)
    index = np.searchsorted(stored, wanted)
    found = index < len(stored)
    found[found] = stored[index[found]] == wanted[found]
    if not found.all():
        missing = gtsam.Symbol(int(wanted[~found][0])).string()
        raise KeyError(f"time_series: no Pose2 value for key {missing}")
    out = gtsam.utilities.extractPose2(estimate).reshape(-1, 3)[index]
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def pose_marginal(values: gtsam.Values, marginal: Callable[[int], np.ndarray], step: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The pose after `step` steps and its world-frame covariance, from a solution's `values` and
    its tangent-space marginal covariance by key (`ISAM2` or `Marginals` marginalCovariance)."""
    key = pose_key(step)
    mean = pose_array(values.atPose2(key))
    return mean, pose_cov_from_gtsam(mean, marginal(key))


def online_pose(solver, step: int) -> tuple[np.ndarray, np.ndarray]:
    """The pose after `step` steps and its world-frame covariance as an incremental `solver`
    (an `ISAM2`, a fixed-lag smoother) estimates it now, read without solving for anything else."""
    key = pose_key(step)
    mean = pose_array(solver.calculateEstimatePose2(key))
    return mean, pose_cov_from_gtsam(mean, solver.marginalCovariance(key))


class Solution:
    """A batch solution (its values and their `Marginals`) read as an incremental solver is
    read, for `predicted_observations`: GTSAM's method names."""

    def __init__(self, values: gtsam.Values, marginals: gtsam.Marginals) -> None:
        self.values, self.marginals = values, marginals

    def calculateEstimatePose2(self, key: int) -> gtsam.Pose2:
        return self.values.atPose2(key)

    def calculateEstimatePoint2(self, key: int) -> np.ndarray:
        return self.values.atPoint2(key)

    def jointMarginalCovariance(self, keys: gtsam.KeyVector) -> gtsam.JointMarginal:
        return self.marginals.jointMarginalCovariance(keys)


def predicted_observations(solver, step: int, ids: Sequence[int], known: Collection[int]
                           ) -> tuple[np.ndarray, np.ndarray]:
    """What a `solver` (an `ISAM2`, a batch `Solution`) expects to observe of the landmarks
    `ids` (all among `known`, its graph's) from the pose after `step` steps, as it estimates them
    now: the observations (m, 2) and their joint covariance J S J^T (2m, 2m), S the joint
    marginal of that pose and those landmarks (`joint_state`), J the observation model's
    Jacobians: the cross terms an associator needs."""
    missing = [i for i in ids if i not in known]
    if missing:
        raise KeyError(f"predicted: landmarks {missing} are not in the graph")
    if len(ids) == 0:
        return np.zeros((0, 2)), np.zeros((0, 0))
    return observed_from(*joint_state(solver, step, ids))


def joint_state(solver, step: int, ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """The state [pose after `step` steps, the landmarks `ids`] (3 + 2m,) as `solver` estimates
    it now and its joint marginal covariance, the pose's rows turned from GTSAM's tangent space
    into the world frame."""
    m = len(ids)
    keys = [pose_key(step), *(landmark_key(i) for i in ids)]
    pose = pose_array(solver.calculateEstimatePose2(keys[0]))
    points = np.array([solver.calculateEstimatePoint2(k) for k in keys[1:]], dtype=float).reshape(m, 2)
    joint = solver.jointMarginalCovariance(gtsam.KeyVector(keys))
    sizes = [3] + [2] * m
    starts = np.concatenate([[0], np.cumsum(sizes)])
    cov = np.zeros((starts[-1], starts[-1]))
    for a, ka in enumerate(keys):
        for b, kb in enumerate(keys):
            cov[starts[a]:starts[a + 1], starts[b]:starts[b + 1]] = joint.at(ka, kb)
    to_world = np.eye(starts[-1])
    to_world[:3, :3] = _frame(pose[2])
    return np.concatenate([pose, points.ravel()]), to_world @ cov @ to_world.T


def observed_from(state: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The observations (m, 2) of the m landmarks of `state` = [pose, landmarks] from its pose,
    and their covariance H cov H^T (2m, 2m): the filters' own stacked linearisation."""
    m = (len(state) - 3) // 2
    h, innovation = linearised(state, Stacked.at(3 + 2 * np.arange(m)))
    out = h @ cov @ h.T
    return -innovation.reshape(m, 2), 0.5 * (out + out.T)


def pose_covariances(values: gtsam.Values, marginal: Callable[[int], np.ndarray], steps: int) -> np.ndarray:
    """(steps + 1, 3, 3): the world-frame covariance of every pose X(0..steps) of a solution
    (`pose_marginal`'s), a smoother's `trajectory_covariances`."""
    return np.array([pose_marginal(values, marginal, k)[1] for k in range(steps + 1)]).reshape(-1, 3, 3)


def landmark_marginals(values: gtsam.Values, marginal: Callable[[int], np.ndarray], ids: Iterable[int]
                       ) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{id: (position, symmetrised covariance)} of the landmarks `ids`, in id order."""
    out = {}
    for lid in sorted(ids):
        key = landmark_key(lid)
        cov = marginal(key)
        out[lid] = np.array(values.atPoint2(key), dtype=float), 0.5 * (cov + cov.T)
    return out


class GraphBuilder:
    """The factors and initial guesses that the Estimator calls add, held until a solver takes
    them; it also keeps every factor so far, for a batch solver or a check."""

    def __init__(self, robust: Robust = NONE) -> None:
        self.robust = robust
        self.reset(np.zeros(3), PRIOR_COV)

    def reset(self, pose, cov) -> None:
        pose, cov = prior(pose, cov)
        self.prior_pose, self.prior_cov = pose, cov
        self.step = 0
        self.landmark_ids: set[int] = set()  # every landmark seen since the reset
        self._dropped: set[int] = set()  # seen, but their variables gone from the solver
        self.all_factors = gtsam.NonlinearFactorGraph()
        self._factors = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self.guess = pose
        self._add(prior_factor(pose, cov))
        self._values.insert(pose_key(0), gtsam.Pose2(*pose))

    def add_odometry(self, odometry: Odometry) -> None:
        if not isinstance(odometry, Odometry):
            raise TypeError(f"predict expects an Odometry, got {type(odometry).__name__}")
        self.step += 1
        self._add(odometry_factor(self.step, odometry))
        self.guess = compose(self.guess, odometry.delta)
        self._values.insert(pose_key(self.step), gtsam.Pose2(*self.guess))

    def add_observations(self, observations: Sequence[Observation]) -> None:
        for obs in observations:
            if not isinstance(obs, Observation):
                raise TypeError(f"update expects Observations, got {type(obs).__name__}")
            landmark_key(obs.landmark)  # validates the id before anything is added
        for obs in observations:
            self._add(xy_factor(self.step, obs, self.robust))
            if obs.landmark not in self.landmark_ids or obs.landmark in self._dropped:
                self.landmark_ids.add(obs.landmark)
                self._dropped.discard(obs.landmark)
                self._values.insert(landmark_key(obs.landmark), inverse_observe(self.guess, obs.xy))

    def drop_landmark(self, landmark: int) -> None:
        """The solver has dropped this landmark's variable (a fixed-lag smoother marginalised
        it): its next sighting brings a new initial guess."""
        self._dropped.add(landmark)

    @property
    def pending(self) -> bool:
        """Whether factors await a solver."""
        return self._factors.size() > 0

    def peek(self) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """The pending factors and the initial guesses of their new variables, left pending."""
        return self._factors, self._values

    def take(self) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """The pending factors and the initial guesses of their new variables; clears them."""
        out = self._factors, self._values
        self._factors, self._values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        return out

    def pose_keys(self) -> list[int]:
        return [pose_key(k) for k in range(self.step + 1)]

    def _add(self, factor: gtsam.NonlinearFactor) -> None:
        self._factors.add(factor)
        self.all_factors.add(factor)
