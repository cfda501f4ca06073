"""The full MAP optimum of every factor so far: GTSAM Levenberg-Marquardt (or Gauss-Newton, or
Powell's Dogleg: `optimizer`) on the factors of `estimators.factors`, the reference wherever a
data set has no ground truth.

Started from dead reckoning, LM on Victoria Park stops in local minima tens of metres away, so
it starts from an incremental solution: an `ISAM2SLAM` fed the same calls (run coarsely, since
LM finishes the job). The optimisation runs on the first query after new input and is cached;
a run that does not converge raises `ConvergenceError` instead of passing off a wrong optimum.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gtsam
import numpy as np

from estimators.factors import (Solution, explained, landmark_marginals, pose_covariances, pose_marginal,
                                predicted_observations, time_series)
from estimators.isam2 import ISAM2SLAM
from estimators.messages import Observation, Odometry
from estimators.robust import DEFAULT, Robust


# optimizer -> (its name in messages, its parameters, the optimizer) of GTSAM's nonlinear solvers
OPTIMIZERS = {
    "levenberg-marquardt": ("Levenberg-Marquardt", gtsam.LevenbergMarquardtParams, gtsam.LevenbergMarquardtOptimizer),
    "gauss-newton": ("Gauss-Newton", gtsam.GaussNewtonParams, gtsam.GaussNewtonOptimizer),
    "dogleg": ("Dogleg", gtsam.DoglegParams, gtsam.DoglegOptimizer),
}


class ConvergenceError(ValueError):
    """Levenberg-Marquardt stopped before converging; the message says how far it got."""


@dataclass(frozen=True)
class Optimum:
    """One LM solve. cost is GTSAM's 0.5 * sum of squared whitened residuals."""

    values: gtsam.Values
    initial_cost: float
    cost: float
    iterations: int


class BatchSLAM:
    """Batch smoothing and mapping: the optimum of all factors, by Levenberg-Marquardt.

    optimizer: "levenberg-marquardt" (default), "gauss-newton" or "dogleg" (`OPTIMIZERS`);
    max_iterations, relative_tolerance, absolute_tolerance: its stopping rules (it converged
    if it stopped on a tolerance, not on the iteration cap nor, for LM, on a diverging damping);
    update_every, relinearize_threshold, relinearize_skip: the incremental initialiser's
    settings (see `ISAM2SLAM`); robust: the outlier policy on every observation (see
    `ISAM2SLAM`): under one, this is the robust optimum (an M-estimator's, by LM on the
    reweighted problem).
    """

    def __init__(
        self,
        *,
        optimizer: str = "levenberg-marquardt",
        max_iterations: int = 1000,
        relative_tolerance: float = 1e-9,
        absolute_tolerance: float = 1e-9,
        update_every: int = 50,
        relinearize_threshold: float = 0.1,
        relinearize_skip: int = 10,
        robust: Robust | str | None = DEFAULT,
    ) -> None:
        if optimizer not in OPTIMIZERS:
            raise ValueError(f"BatchSLAM optimizer: {optimizer!r} is not one of {', '.join(OPTIMIZERS)}")
        self.optimizer = optimizer
        self.params = OPTIMIZERS[optimizer][1]()
        self.params.setMaxIterations(int(max_iterations))
        self.params.setRelativeErrorTol(float(relative_tolerance))
        self.params.setAbsoluteErrorTol(float(absolute_tolerance))
        self.initializer = ISAM2SLAM(
            update_every=update_every,
            relinearize_threshold=relinearize_threshold,
            relinearize_skip=relinearize_skip,
            settle_iterations=0,
            robust=robust,
        )
        self._forget()  # the initializer has just reset itself

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        self.initializer.reset(pose, cov)
        self._forget()

    def predict(self, odometry: Odometry) -> None:
        self.initializer.predict(odometry)
        self._forget()

    @explained
    def update(self, observations: Sequence[Observation]) -> None:
        self.initializer.update(observations)
        if observations:
            self._forget()

    @explained
    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        values = self.optimum().values
        return pose_marginal(values, self._marginals().marginalCovariance, self.initializer.graph.step)

    @explained
    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        values = self.optimum().values
        return landmark_marginals(values, self._marginals().marginalCovariance, self.initializer.graph.landmark_ids)

    @explained
    def predicted(self, ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """What the optimum expects to observe of the landmarks `ids` from its newest pose, with
        the joint covariance of those predictions from the joint marginal (cross terms included):
        what an associator (`associators`) gates detections by. Each new input solves again."""
        solution = Solution(self.optimum().values, self._marginals())
        return predicted_observations(solution, self.initializer.graph.step, ids,
                                      self.initializer.graph.landmark_ids)

    @explained
    def trajectory(self) -> np.ndarray:
        return time_series(self.initializer.graph.pose_keys(), self.optimum().values)

    @explained
    def trajectory_covariances(self) -> np.ndarray:
        """(T + 1, 3, 3): the marginal covariance of every pose of the optimum."""
        return pose_covariances(self.optimum().values, self._marginals().marginalCovariance,
                                self.initializer.graph.step)

    # -- beyond the protocol --------------------------------------------------------------
    @property
    def factors(self) -> gtsam.NonlinearFactorGraph:
        """Every factor so far (prior, odometry, observations)."""
        return self.initializer.graph.all_factors

    def optimum(self) -> Optimum:
        """The converged LM solution of every factor so far (cached until new input)."""
        if self._optimum is None:
            self._optimum = self._solve()
        return self._optimum

    def _solve(self) -> Optimum:
        graph, start = self.factors, self.initializer.estimate()
        title, _, solver = OPTIMIZERS[self.optimizer]
        optimizer = solver(graph, start, self.params)
        values = optimizer.optimize()
        out = Optimum(values, graph.error(start), graph.error(values), optimizer.iterations())
        damped = isinstance(optimizer, gtsam.LevenbergMarquardtOptimizer)
        stuck = (out.iterations >= self.params.getMaxIterations()
                 or (damped and optimizer.lambda_() >= self.params.getlambdaUpperBound()))
        if stuck and out.cost > self.params.getAbsoluteErrorTol():  # a cost below the tolerance is converged
            damping = f", damping {optimizer.lambda_():.3g}" if damped else ""
            raise ConvergenceError(
                f"BatchSLAM: {title} did not converge on {graph.size()} factors after "
                f"{out.iterations} iterations (cost {out.initial_cost:.6g} -> {out.cost:.6g}{damping}); "
                "raise max_iterations or check the data"
            )
        return out

    def _marginals(self) -> gtsam.Marginals:
        if self._marginals_cache is None:
            self._marginals_cache = gtsam.Marginals(self.factors, self.optimum().values)
        return self._marginals_cache

    def _forget(self) -> None:
        self._optimum: Optimum | None = None
        self._marginals_cache: gtsam.Marginals | None = None
