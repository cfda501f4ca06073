"""GTSAM iSAM2 on the filters' own models: odometry as BetweenFactorPose2, observations as the
exact xy factor of `estimators.factors` (error R(theta)^T (l - t) - z, 2x2 noise).

Only new factors and new values go to each `ISAM2.update`. Steps without observations are
always batched into the next update (an odometry chain alone only extends dead reckoning,
which is what its initial guess already is); `update_every` (default 50) batches steps with
observations too. A query (pose, landmarks, trajectory) hands over what is pending, then
settles: passes of relinearisation until no pose moves (`settle_iterations`). By default a
pass is iSAM2's forced relinearisation, which relinearises only the variables that moved past
relinearize_threshold: with threshold 0 the answer is the batch optimum to 1e-7, with GTSAM's
default 0.1 it stays within a few mm of it (tests/test_gtsam_estimators.py). Under a robust
kernel the variables below the threshold keep stale weights, so `settle_all` restarts iSAM2 on
all factors at the current estimate instead, one Gauss-Newton (reweighting) step per pass: the
settled answer is then the robust optimum whatever the incremental settings (a query at every
step does this only each time the factors have grown by `settle_growth`), which is what lets
iSAM2 under a robust policy run on GTSAM's coarse defaults: on the simulated building and on
Victoria Park it then reaches the batch's robust optimum (RMSE within 0.5 mm of it) in about a
third of the time that relinearising at every update past 0.01 took, and more accurately (that
left the weights of the variables below the threshold stale; tests/test_gtsam_estimators.py
checks the convergence on a small case). Batching and coarse
relinearisation are what keep a run within seconds. Marginal covariances are computed only
when asked for, from the settled iSAM2.

The online estimate's consistency is measured at every hand-over: `pose_covariance_every`
(= update_every) tells the benchmark runner to ask pose() every that many steps (a query
settles, as it would for a user asking then); `trajectory_covariances` gives the final
smoothed marginals of every pose.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np

from estimators.factors import (
    GraphBuilder,
    explained,
    landmark_marginals,
    pose_array,
    pose_covariances,
    pose_key,
    pose_marginal,
    time_series,
)
from estimators.messages import Observation, Odometry
from estimators.models import wrap_angle
from estimators.robust import DEFAULT, Robust, robust_of


class ISAM2SLAM:
    """Incremental smoothing and mapping (Kaess et al. 2012) through GTSAM's ISAM2.

    relinearize_threshold: tangent-space change beyond which iSAM2 relinearises a variable;
    relinearize_skip: relinearisation is considered every this many updates;
    update_every: hand factors to iSAM2 once this many steps with observations are pending;
    settle_iterations: at most this many settling passes at a query, stopping early once no
    pose moves by more than `settle_tolerance` (m or rad; default 1e-6, 1e-3 with settle_all);
    settle_all: what a pass relinearises (default: True under an outlier policy, else False).
    False: iSAM2's forced relinearisation, which touches
    only the variables whose change passed relinearize_threshold (cheap, and it leaves the other
    linearisation points as they are); True: every variable, by restarting iSAM2 on all factors
    at the current estimate, i.e. one Gauss-Newton step at about the cost of one batch
    elimination, and what a robust kernel needs to reweight every observation;
    settle_growth: with settle_all, a query settles everything only once the factors have grown
    by this fraction since the last such settle (the first query always does), and otherwise
    like settle_all False: a query at every step (closed-loop navigation) then costs a bounded
    number of batch eliminations per step on average instead of several each, at the price of
    answers in between that reweight only what moved past the threshold;
    robust: the outlier policy (`estimators.robust`) on every observation, as GTSAM's
    M-estimator of the same kind and threshold (default `estimators.robust.DEFAULT`); None: none.
    """

    def __init__(
        self,
        *,
        relinearize_threshold: float = 0.1,
        relinearize_skip: int = 10,
        update_every: int = 50,
        settle_iterations: int = 20,
        settle_tolerance: float | None = None,
        settle_all: bool | None = None,
        settle_growth: float = 0.1,
        robust: Robust | str | None = DEFAULT,
    ) -> None:
        robust = robust_of(robust, "ISAM2SLAM")
        settle_all = robust.active if settle_all is None else settle_all
        settle_tolerance = (1e-3 if settle_all else 1e-6) if settle_tolerance is None else settle_tolerance
        if update_every < 1 or relinearize_skip < 1 or settle_iterations < 0 or not settle_growth >= 0:
            raise ValueError(
                "ISAM2SLAM: update_every and relinearize_skip must be >= 1, settle_iterations and "
                f"settle_growth >= 0 (got {update_every}, {relinearize_skip}, {settle_iterations}, {settle_growth})"
            )
        self.params = gtsam.ISAM2Params()
        self.params.setRelinearizeThreshold(float(relinearize_threshold))
        self.params.relinearizeSkip = int(relinearize_skip)
        self.update_every = int(update_every)
        self.settle_iterations = int(settle_iterations)
        self.settle_tolerance = float(settle_tolerance)
        self.settle_all = bool(settle_all)
        self.settle_growth = float(settle_growth)
        self.pose_covariance_every = self.update_every
        self.graph = GraphBuilder(robust)
        self.reset(self.graph.prior_pose, self.graph.prior_cov)

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        self.graph.reset(pose, cov)
        self.isam = gtsam.ISAM2(self.params)
        self._estimate: gtsam.Values | None = None
        self._settled_factors = 0  # how many factors the last full settle saw

    def predict(self, odometry: Odometry) -> None:
        self.graph.add_odometry(odometry)

    @explained
    def update(self, observations: Sequence[Observation]) -> None:
        self.graph.add_observations(observations)
        if self.graph.pending_observed_steps >= self.update_every:
            self._hand_over()

    @explained
    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        estimate = self.estimate()  # settles first: the marginals are those of the settled iSAM2
        return pose_marginal(estimate, self.isam.marginalCovariance, self.graph.step)

    @explained
    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        estimate = self.estimate()
        return landmark_marginals(estimate, self.isam.marginalCovariance, self.graph.landmark_ids)

    @explained
    def trajectory(self) -> np.ndarray:
        return time_series(self.graph.pose_keys(), self.estimate())

    @explained
    def trajectory_covariances(self) -> np.ndarray:
        """(T + 1, 3, 3): the smoothed marginal covariance of every pose of trajectory()."""
        return pose_covariances(self.estimate(), self.isam.marginalCovariance, self.graph.step)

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
        n_factors = self.graph.all_factors.size()
        full = self.settle_all and n_factors >= (1 + self.settle_growth) * self._settled_factors
        for _ in range(self.settle_iterations):
            before = time_series(keys, estimate)
            if full:
                self.isam = gtsam.ISAM2(self.params)
                self.isam.update(self.graph.all_factors, estimate)
            else:
                self.isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), force_relinearize=True)
            estimate = self.isam.calculateBestEstimate()
            moved = time_series(keys, estimate) - before
            moved[:, 2] = wrap_angle(moved[:, 2])
            if np.abs(moved).max() <= self.settle_tolerance:
                break
        if full:
            self._settled_factors = n_factors
        return estimate
