"""GTSAM iSAM2 on the filters' own models: odometry as BetweenFactorPose2, observations as the
exact xy factor of `estimators.factors` (error R(theta)^T (l - t) - z, 2x2 noise).

Only new factors and new values go to each `ISAM2.update`, once every `update_every` steps
(default 50: at the update() of steps 0, 50, 100, ...). That schedule alone feeds the incremental iSAM2: no query changes it, so the answers
of a run never depend on how often, or when, anyone asked (tests/test_gtsam_estimators.py).

Two answers:
- pose(), the online answer: the newest pose as the incremental iSAM2 estimates it with what is
  pending added, and its marginal covariance, without any further relinearisation: what an
  online user of iSAM2 gets. At a hand-over step nothing is pending and it costs one marginal;
  between them the pending steps are added to a copy of iSAM2 (so the schedule is kept), which
  costs a copy (about 15 ms with 10,000 poses) and an update.
- estimate(), trajectory(), landmarks() and their covariances, the settled answer: a copy of
  the incremental iSAM2 with what is pending added, then passes of relinearisation until no
  pose moves (`settle_iterations`). By default a pass is iSAM2's forced relinearisation, which
  relinearises only the variables that moved past relinearize_threshold: with threshold 0 the
  answer is the batch optimum to 1e-7, with GTSAM's default 0.1 it stays within a few mm of it
  (tests/test_gtsam_estimators.py). Under a robust kernel the variables below the threshold keep
  stale weights, so `settle_all` restarts iSAM2 on all factors at the current estimate instead,
  one Gauss-Newton (reweighting) step per pass: the settled answer is then the robust optimum
  whatever the incremental settings, which is what lets iSAM2 under a robust policy run on
  GTSAM's coarse defaults: on the simulated building and on Victoria Park it then reaches the
  batch's robust optimum (RMSE within 0.5 mm of it) in about a third of the time that
  relinearising at every update past 0.01 took, and more accurately (that left the weights of
  the variables below the threshold stale; tests/test_gtsam_estimators.py checks the convergence
  on a small case). The settled answer is computed on the first such query after new input and
  kept until the next input. Marginal covariances are computed only when asked for.
Batching and coarse relinearisation are what keep a run within seconds.

The online estimate's consistency is measured at every hand-over: `pose_covariance_every`
(= update_every) tells the benchmark runner to ask pose() at the steps iSAM2 has just been
handed (the online answer, as a user asking then gets it, at the cost of a marginal);
`trajectory_covariances` gives the settled marginals of every pose.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np

from estimators.factors import (
    GraphBuilder,
    explained,
    landmark_marginals,
    online_pose,
    pose_array,
    pose_covariances,
    pose_key,
    predicted_observations,
    time_series,
)
from estimators.messages import Observation, Odometry
from estimators.models import wrap_angle
from estimators.robust import DEFAULT, Robust, robust_of


class ISAM2SLAM:
    """Incremental smoothing and mapping (Kaess et al. 2012) through GTSAM's ISAM2.

    relinearize_threshold: tangent-space change beyond which iSAM2 relinearises a variable;
    relinearize_skip: relinearisation is considered every this many updates;
    update_every: hand what is pending to iSAM2 every this many steps;
    settle_iterations: at most this many settling passes for the settled answer, stopping early
    once no pose moves by more than `settle_tolerance` (m or rad; default 1e-6, 1e-3 with
    settle_all);
    settle_all: what a pass relinearises (default: True under an outlier policy, else False).
    False: iSAM2's forced relinearisation, which touches
    only the variables whose change passed relinearize_threshold (cheap, and it leaves the other
    linearisation points as they are); True: every variable, by restarting iSAM2 on all factors
    at the current estimate, i.e. one Gauss-Newton step at about the cost of one batch
    elimination, and what a robust kernel needs to reweight every observation;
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
        robust: Robust | str | None = DEFAULT,
    ) -> None:
        robust = robust_of(robust, "ISAM2SLAM")
        settle_all = robust.active if settle_all is None else settle_all
        settle_tolerance = (1e-3 if settle_all else 1e-6) if settle_tolerance is None else settle_tolerance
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
        self.settle_all = bool(settle_all)
        self.pose_covariance_every = self.update_every
        self.graph = GraphBuilder(robust)
        self.reset(self.graph.prior_pose, self.graph.prior_cov)

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        self.graph.reset(pose, cov)
        self.isam = gtsam.ISAM2(self.params)  # the incremental iSAM2: fed by the schedule alone
        self._forget()

    def predict(self, odometry: Odometry) -> None:
        self.graph.add_odometry(odometry)
        self._forget()

    @explained
    def update(self, observations: Sequence[Observation]) -> None:
        self.graph.add_observations(observations)
        if observations:
            self._forget()
        if self.graph.step % self.update_every == 0 and self.graph.pending:
            self._hand_over()

    @explained
    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The online answer (module docstring): the incremental iSAM2's newest pose, pending
        steps included, and its marginal covariance; no settling."""
        if self._online is None:
            self._online = online_pose(self._current(), self.graph.step)
        mean, cov = self._online
        return mean.copy(), cov.copy()

    @explained
    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        estimate = self.estimate()
        return landmark_marginals(estimate, self._settled.marginalCovariance, self.graph.landmark_ids)

    @explained
    def predicted(self, ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """What the online answer expects to observe of the landmarks `ids` from its newest
        pose, with the joint covariance of those predictions, cross terms included, from the
        incremental iSAM2's joint marginal (pending steps added; no settling): what an
        associator (`associators`) gates detections by."""
        return predicted_observations(self._current(), self.graph.step, ids, self.graph.landmark_ids)

    @explained
    def trajectory(self) -> np.ndarray:
        return time_series(self.graph.pose_keys(), self.estimate())

    @explained
    def trajectory_covariances(self) -> np.ndarray:
        """(T + 1, 3, 3): the settled marginal covariance of every pose of trajectory()."""
        return pose_covariances(self.estimate(), self._settled.marginalCovariance, self.graph.step)

    # -- beyond the protocol --------------------------------------------------------------
    def estimate(self) -> gtsam.Values:
        """Every variable's settled estimate (poses X(k), landmarks L(id)): a copy of the
        incremental iSAM2 with what is pending, relinearised until no pose moves (computed once
        per input; the incremental iSAM2 is left as it is)."""
        if self._estimate is None:
            self._settled, self._estimate = self._settle()
        return self._estimate

    def _current(self) -> gtsam.ISAM2:
        """The incremental iSAM2 with what is pending added: itself when nothing is, else a copy
        (the pending steps stay pending, for the schedule)."""
        if not self.graph.pending:
            return self.isam
        current = gtsam.ISAM2(self.isam)
        current.update(*self.graph.peek())
        return current

    def _hand_over(self) -> None:
        self.isam.update(*self.graph.take())
        self.graph.guess = pose_array(self.isam.calculateEstimatePose2(pose_key(self.graph.step)))

    def _forget(self) -> None:
        """New input: the answers so far are no longer current."""
        self._online: tuple[np.ndarray, np.ndarray] | None = None
        self._estimate: gtsam.Values | None = None
        self._settled: gtsam.ISAM2 | None = None

    def _settle(self) -> tuple[gtsam.ISAM2, gtsam.Values]:
        keys = self.graph.pose_keys()
        isam = self._current()
        if isam is self.isam:
            isam = gtsam.ISAM2(self.isam)
        estimate = isam.calculateBestEstimate()
        for _ in range(self.settle_iterations):
            before = time_series(keys, estimate)
            if self.settle_all:
                isam = gtsam.ISAM2(self.params)
                isam.update(self.graph.all_factors, estimate)
            else:
                isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), force_relinearize=True)
            estimate = isam.calculateBestEstimate()
            moved = time_series(keys, estimate) - before
            moved[:, 2] = wrap_angle(moved[:, 2])
            if np.abs(moved).max() <= self.settle_tolerance:
                break
        return isam, estimate
