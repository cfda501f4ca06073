"""Dead reckoning as an estimator plug-in: integrates odometry and places each landmark by
inverse_observe, fusing repeated sights as independent Gaussians (no pose-map correlation).

A demonstration of the plug-in route (entry point group vslam_bench.estimators), not a SLAM
method: the pose is never corrected by the map.
"""

from __future__ import annotations

import numpy as np

from estimators import Observation, Odometry
from estimators.models import compose, compose_jacobians, inverse_observe, inverse_observe_jacobians, wrap_angle


class DeadReckoning:
    ignores_robust = True  # it weighs no observation: an outlier policy has nothing to act on

    def __init__(self) -> None:
        self.reset(np.zeros(3), np.eye(3) * 1e-6)

    def reset(self, pose, cov) -> None:
        pose, cov = np.array(pose, dtype=float), np.array(cov, dtype=float)
        if pose.shape != (3,) or cov.shape != (3, 3):
            raise ValueError(f"reset expects a (3,) pose and a (3, 3) cov, got {pose.shape}, {cov.shape}")
        pose[2] = wrap_angle(pose[2])
        self._pose, self._cov = pose, cov
        self._path = [pose.copy()]
        self._landmarks: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def predict(self, odometry: Odometry) -> None:
        if not isinstance(odometry, Odometry):
            raise TypeError(f"predict expects an Odometry, got {type(odometry).__name__}")
        f, g = compose_jacobians(self._pose, odometry.delta)
        self._cov = f @ self._cov @ f.T + g @ odometry.cov @ g.T
        self._pose = compose(self._pose, odometry.delta)
        self._path.append(self._pose.copy())

    def update(self, observations) -> None:
        if not all(isinstance(o, Observation) for o in observations):
            raise TypeError("update expects a sequence of Observations")
        for obs in observations:
            g_pose, g_z = inverse_observe_jacobians(self._pose, obs.xy)
            mean = inverse_observe(self._pose, obs.xy)
            cov = g_pose @ self._cov @ g_pose.T + g_z @ obs.cov @ g_z.T
            if obs.landmark in self._landmarks:
                old_mean, old_cov = self._landmarks[obs.landmark]
                gain = old_cov @ np.linalg.inv(old_cov + cov)
                mean = old_mean + gain @ (mean - old_mean)
                cov = old_cov - gain @ old_cov
            self._landmarks[obs.landmark] = (mean, 0.5 * (cov + cov.T))

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pose.copy(), self._cov.copy()

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        return {lid: (m.copy(), c.copy()) for lid, (m, c) in self._landmarks.items()}

    def trajectory(self) -> np.ndarray:
        return np.array(self._path)
