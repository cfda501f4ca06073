"""The paper's EKF-SLAM: hand-computed Kalman steps, exactness against a dense full-matrix EKF,
and a covariance that stays symmetric positive semi-definite on long runs."""

from __future__ import annotations

import numpy as np
import pytest

from estimators import Observation, Odometry
from estimators.ekf import EKFSLAM
from estimators.models import (
    compose,
    compose_jacobians,
    inverse_observe,
    inverse_observe_jacobians,
    observe,
    observe_jacobians,
    wrap_angle,
)
from estimators.testing import simulate


def test_prediction_matches_a_hand_computed_step():
    ekf = EKFSLAM(robust=None)
    ekf.reset([1.0, 2.0, np.pi / 2], np.diag([0.01, 0.02, 0.04]))
    ekf.predict(Odometry([0.5, 0.0, 0.0], np.diag([0.001, 0.002, 0.003])))
    mean, cov = ekf.pose()
    # heading pi/2: 0.5 m forward is +0.5 in y; a heading error moves x by -0.5 m per rad (F);
    # G rotates the odometry noise by 90 deg, swapping its x and y variances
    np.testing.assert_allclose(mean, [1.0, 2.5, np.pi / 2], atol=1e-15)
    expected = np.array([[0.01 + 0.25 * 0.04 + 0.002, 0.0, -0.5 * 0.04], [0.0, 0.02 + 0.001, 0.0], [-0.02, 0.0, 0.043]])
    np.testing.assert_allclose(cov, expected, atol=1e-15)


def test_landmark_initialisation_and_second_sight_match_a_hand_computed_kalman_step():
    # heading 0 and a heading variance of ~0 make the problem linear and x, y decouple:
    # z = l - p, so each axis is a two-state Kalman filter over (p, l).
    ekf = EKFSLAM(robust=None)
    ekf.reset([0.0, 0.0, 0.0], np.diag([0.04, 0.09, 1e-14]))
    r = np.diag([0.01, 0.04])
    ekf.update([Observation(3, [2.0, 1.0], r)])
    mean, cov = ekf.landmarks()[3]
    np.testing.assert_allclose(mean, [2.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(cov, np.diag([0.05, 0.13]), atol=1e-12)
    np.testing.assert_allclose(ekf.covariance()[:2, 3:], np.diag([0.04, 0.09]), atol=1e-12)

    ekf.update([Observation(3, [2.2, 0.9], r)])
    # x axis: S = 0.04 + 0.05 - 2 * 0.04 + 0.01 = 0.02, P H^T = (0, 0.01): K = (0, 0.5)
    # y axis: S = 0.09 + 0.13 - 2 * 0.09 + 0.04 = 0.08, P H^T = (0, 0.04): K = (0, 0.5)
    mean, cov = ekf.landmarks()[3]
    np.testing.assert_allclose(mean, [2.0 + 0.5 * 0.2, 1.0 - 0.5 * 0.1], atol=1e-12)
    np.testing.assert_allclose(cov, np.diag([0.05 - 0.01**2 / 0.02, 0.13 - 0.04**2 / 0.08]), atol=1e-12)
    pose_mean, pose_cov = ekf.pose()
    np.testing.assert_allclose(pose_mean, 0.0, atol=1e-12)
    np.testing.assert_allclose(pose_cov, np.diag([0.04, 0.09, 1e-14]), atol=1e-12)


# -- a dense reference: full n x n Jacobians, Joseph-form joint update ------------------------
class DenseEKF:
    def __init__(self, pose, cov):
        self.x = np.array(pose, dtype=float)
        self.P = np.array(cov, dtype=float)
        self.index: dict[int, int] = {}

    def predict(self, odo: Odometry) -> None:
        n = len(self.x)
        f, g = compose_jacobians(self.x[:3], odo.delta)
        big_f, big_g = np.eye(n), np.zeros((n, 3))
        big_f[:3, :3], big_g[:3] = f, g
        self.x[:3] = compose(self.x[:3], odo.delta)
        self.P = big_f @ self.P @ big_f.T + big_g @ odo.cov @ big_g.T

    def update(self, observations) -> None:
        """Known landmarks in one joint update, then the new ones in order (no repeats here)."""
        known = [obs for obs in observations if obs.landmark in self.index]
        if known:
            self._correct(known)
        for obs in observations:
            if obs not in known:
                self.index[obs.landmark] = self._augment(obs)

    def _correct(self, observations) -> None:
        n, m = len(self.x), len(observations)
        h, r, innovation = np.zeros((2 * m, n)), np.zeros((2 * m, 2 * m)), np.zeros(2 * m)
        for j, obs in enumerate(observations):
            i, rows = self.index[obs.landmark], slice(2 * j, 2 * j + 2)
            h[rows, :3], h[rows, i : i + 2] = observe_jacobians(self.x[:3], self.x[i : i + 2])
            r[rows, rows] = obs.cov
            innovation[rows] = obs.xy - observe(self.x[:3], self.x[i : i + 2])
        s = h @ self.P @ h.T + r
        k = self.P @ h.T @ np.linalg.inv(s)
        self.x = self.x + k @ innovation
        self.x[2] = wrap_angle(self.x[2])
        a = np.eye(n) - k @ h
        self.P = a @ self.P @ a.T + k @ r @ k.T

    def _augment(self, obs: Observation) -> int:
        n = len(self.x)
        g_pose, g_z = inverse_observe_jacobians(self.x[:3], obs.xy)
        j = np.zeros((n + 2, n + 2))
        j[:n, :n] = np.eye(n)
        j[n:, :3], j[n:, n:] = g_pose, g_z
        joint = np.zeros((n + 2, n + 2))
        joint[:n, :n], joint[n:, n:] = self.P, obs.cov
        self.x = np.concatenate([self.x, inverse_observe(self.x[:3], obs.xy)])
        self.P = j @ joint @ j.T
        return n


@pytest.mark.parametrize("capacity", [1, 16])
def test_equals_a_dense_full_matrix_ekf_on_a_random_scenario(capacity):
    rng = np.random.default_rng(11)
    moves = np.column_stack([rng.uniform(0.3, 1.0, 30), rng.normal(0, 0.1, 30), rng.normal(0.2, 0.4, 30)])
    landmarks = {int(i): p for i, p in zip(rng.permutation(100)[:12], rng.uniform(-6, 6, (12, 2)))}
    scenario = simulate(
        moves, landmarks, start=(0.0, 0.0, 3.0), odometry_sigma=(0.05, 0.03, 0.03), observation_sigma=0.2, seed=2
    )
    ekf = EKFSLAM(initial_capacity=capacity, robust=None)
    ekf.reset(scenario.prior_pose, scenario.prior_cov)
    dense = DenseEKF(scenario.prior_pose, scenario.prior_cov)
    updates, joint = 0, 0
    for odometry, observations in scenario.steps:
        ekf.predict(odometry)
        dense.predict(odometry)
        joint = max(joint, sum(o.landmark in dense.index for o in observations))
        ekf.update(observations)
        dense.update(observations)
        updates += sum(o.landmark in dense.index for o in observations)
        assert ekf.index == dense.index
        np.testing.assert_allclose(ekf.x, dense.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ekf.covariance(), dense.P, rtol=0, atol=1e-9)
    assert len(ekf.index) >= 8 and updates >= 60  # the scenario really exercises the update
    assert joint >= 3  # several re-observations fused in one update
    for lid, (mean, cov) in ekf.landmarks().items():
        i = dense.index[lid]
        np.testing.assert_allclose(mean, dense.x[i : i + 2], atol=1e-9)
        np.testing.assert_allclose(cov, dense.P[i : i + 2, i : i + 2], atol=1e-9)


def _assert_exactly_symmetric_psd(p: np.ndarray, where: str) -> None:
    assert np.array_equal(p, p.T), f"P not exactly symmetric {where}"
    eig = np.linalg.eigvalsh(p)
    assert eig[0] >= -1e-12 * eig[-1], f"P not PSD {where}: eigenvalues {eig[0]:.3g} .. {eig[-1]:.3g}"


@pytest.mark.parametrize("observation_sigma", [0.05, 1e-6], ids=["typical", "ill-conditioned"])
def test_covariance_stays_symmetric_psd_on_a_long_random_run(observation_sigma):
    rng = np.random.default_rng(5)
    steps = 1000
    moves = np.column_stack([np.full(steps, 0.5), np.zeros(steps), rng.normal(0.1, 0.3, steps)])
    landmarks = {i: p for i, p in enumerate(rng.uniform(-15, 15, (40, 2)))}
    scenario = simulate(moves, landmarks, odometry_sigma=(0.1, 0.1, 0.05), observation_sigma=observation_sigma, seed=1)
    ekf = EKFSLAM()
    ekf.reset(scenario.prior_pose, scenario.prior_cov)
    ekf.update(scenario.initial_observations)
    for k, (odometry, observations) in enumerate(scenario.steps, start=1):
        ekf.predict(odometry)
        ekf.update(observations)
        if k % 100 == 0:
            _assert_exactly_symmetric_psd(ekf.covariance(), f"after {k} steps")
    assert len(ekf.index) >= 20


def test_victoria_park_full_run_keeps_a_psd_covariance():
    from bench.data import load

    data = load("victoria-park")
    ekf = data.drive(EKFSLAM())
    assert len(ekf.landmarks()) == len(data.landmark_ids()) == 151
    assert ekf.trajectory().shape == (len(data.steps) + 1, 3)
    _assert_exactly_symmetric_psd(ekf.covariance(), "at the end of Victoria Park")


def test_outputs_are_copies():
    ekf = EKFSLAM()
    ekf.update([Observation(1, [2.0, 0.0], np.eye(2))])
    ekf.pose()[0][:] = 99.0
    ekf.pose()[1][:] = 99.0
    ekf.landmarks()[1][0][:] = 99.0
    ekf.trajectory()[:] = 99.0
    assert np.all(ekf.x < 99.0) and np.all(ekf.covariance() < 99.0)


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="initial_capacity"):
        EKFSLAM(initial_capacity=0)
    with pytest.raises(TypeError):
        EKFSLAM(4)  # keyword-only
