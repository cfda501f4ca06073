"""GTSAM iSAM2 on the filters' own models: odometry as BetweenFactorPose2, observations as the
exact xy factor of `estimators.factors` (error R(theta)^T (l - t) - z, 2x2 noise).

Only new factors and new values go to each `ISAM2.update`. Steps without observations are
always batched into the next update (an odometry chain alone only extends dead reckoning,
which is what its initial guess already is); `update_every` (default 10) batches steps with
observations too. A query (pose, landmarks, trajectory) hands over what is pending, then runs
forced-relinearisation updates until no pose moves (`settle_iterations`), so the final answer
does not depend on the batching: with relinearize_threshold 0 it is the batch optimum to 1e-7,
with GTSAM's default 0.1 it stays within a few mm of it (tests/test_gtsam_estimators.py), and
batching is what keeps a Victoria Park run within seconds. Marginal covariances are computed
only when asked for.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np

from estimators.factors import (
    check_robust,
    GraphBuilder,
    landmark_key,
    pose_array,
    pose_cov_from_gtsam,
    pose_key,
    time_series,
)
from estimators.messages import Observation, Odometry
from estimators.models import wrap_angle


class ISAM2SLAM:
    """Incremental smoothing and mapping (Kaess et al. 2012) through GTSAM's ISAM2.

    relinearize_threshold: tangent-space change beyond which iSAM2 relinearises a variable;
    relinearize_skip: relinearisation is considered every this many updates;
    update_every: hand factors to iSAM2 once this many steps with observations are pending;
    settle_iterations: at most this many extra iSAM2 updates at a query, stopping early once no
    pose moves by more than `settle_tolerance` (m or rad).
    """

    def __init__(
        self,
        *,
        relinearize_threshold: float = 0.1,
        relinearize_skip: int = 10,
        update_every: int = 10,
        settle_iterations: int = 20,
        settle_tolerance: float = 1e-6,
        robust: float | None = None,
    ) -> None:
        if update_every < 1 or relinearize_skip < 1 or settle_iterations < 0:
            raise ValueError(
                "ISAM2SLAM: update_every and relinearize_skip must be >= 1, settle_iterations >= 0 "
                f"(got {update_every}, {relinearize_skip}, {settle_iterations})"
            )
        self.params = gtsam.ISAM2Params()
        self.params.setRelinearizeThreshold(float(relinearize_threshold))
        self.params.relinearizeSkip = int(relinearize_skip)
        self.update_every = int(update_every)
        self.settle_iterations = int(settle_iterations)
        self.settle_tolerance = float(settle_tolerance)
        self.graph = GraphBuilder(check_robust(robust, "ISAM2SLAM"))
        self.reset(self.graph.prior_pose, self.graph.prior_cov)

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        self.graph.reset(pose, cov)
        self.isam = gtsam.ISAM2(self.params)
        self._estimate: gtsam.Values | None = None

    def predict(self, odometry: Odometry) -> None:
        self.graph.add_odometry(odometry)

    def update(self, observations: Sequence[Observation]) -> None:
        self.graph.add_observations(observations)
        if self.graph.pending_observed_steps >= self.update_every:
            self._hand_over()

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        key = pose_key(self.graph.step)
        mean = pose_array(self.estimate().atPose2(key))
        return mean, pose_cov_from_gtsam(mean, self.isam.marginalCovariance(key))

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        estimate = self.estimate()
        out = {}
        for lid in sorted(self.graph.landmark_ids):
            key = landmark_key(lid)
            cov = self.isam.marginalCovariance(key)
            out[lid] = np.array(estimate.atPoint2(key), dtype=float), 0.5 * (cov + cov.T)
        return out

    def trajectory(self) -> np.ndarray:
        return time_series(self.graph.pose_keys(), self.estimate())

    # -- beyond the protocol --------------------------------------------------------------
    def estimate(self) -> gtsam.Values:
        """Every variable's settled estimate (poses X(k), landmarks L(id)): what is pending is
        handed over, then iSAM2 relinearises everything until no pose moves (idempotent)."""
        if self.graph.pending:
            self._hand_over()
        if self._estimate is None:
            self._estimate = self._settle()
        return self._estimate

    def _hand_over(self) -> None:
        factors, values = self.graph.take()
        self.isam.update(factors, values)
        self.graph.guess = pose_array(self.isam.calculateEstimatePose2(pose_key(self.graph.step)))
        self._estimate = None

    def _settle(self) -> gtsam.Values:
        keys = self.graph.pose_keys()
        estimate = self.isam.calculateBestEstimate()
        for _ in range(self.settle_iterations):
            before = time_series(keys, estimate)
            self.isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), force_relinearize=True)
            estimate = self.isam.calculateBestEstimate()
            moved = time_series(keys, estimate) - before
            moved[:, 2] = wrap_angle(moved[:, 2])
            if np.abs(moved).max() <= self.settle_tolerance:
                break
        return estimate


HUBER = 1.345  # sigmas: the Huber threshold with 95 % efficiency under Gaussian noise


def huber(**params) -> ISAM2SLAM:
    """iSAM2 with a Huber kernel on every observation (the registry's "isam2-huber"): robust to
    a stream's gross outliers, which the plain Gaussian model lets pull the whole map. It
    relinearises at every update past 0.01 so that the robust weights follow the estimate."""
    return ISAM2SLAM(**{"robust": HUBER, "relinearize_threshold": 0.01, "relinearize_skip": 1, **params})
