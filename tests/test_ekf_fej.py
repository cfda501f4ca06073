"""The first-estimates-Jacobian EKF (issue 12, item 3): its linearised system keeps SLAM's three
unobservable directions (a global translation and rotation) where the standard EKF's keeps two,
the rotation made spuriously observable (Huang, Mourikis and Roumeliotis, IJRR 2010); checked
numerically on a small world from the Jacobians each filter really used. And it is an estimator
like the others: the conformance suite, the registry."""

from __future__ import annotations

import numpy as np

import estimators
from estimators import Observation, Odometry
from estimators.ekf import EKFSLAM
from estimators.ekf_fej import FEJEKFSLAM, fej_propagation_jacobian
from estimators.models import compose, compose_jacobians, observe
from estimators.testing import check_estimator

LANDMARKS = (np.array([4.0, 3.0]), np.array([2.0, -3.0]))
ODOMETRY_COV = np.diag([0.05, 0.05, 0.02]) ** 2
SIGHTING_COV = np.eye(2) * 0.1**2
STEPS = 12


def jacobians_used(filter_class: type[EKFSLAM], seed: int = 4) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The propagation Jacobians (pose rows, 3 x 3) and measurement Jacobians (embedded in the full
    7-dim state) the filter used on a noisy drive among two landmarks seen at every pose."""
    rng = np.random.default_rng(seed)
    est = filter_class(robust=None, local_landmarks=None)
    fs, hs = [], []
    move_pose, kalman = est._move_pose, est._kalman

    def recorded_move(mean, f, p_pp):
        fs.append(f.copy())
        move_pose(mean, f, p_pp)

    def recorded_kalman(active, h, s, innovation, what):
        full = np.zeros((h.shape[0], 7))
        full[:, active] = h
        hs.append(full)
        kalman(active, h, s, innovation, what)

    est._move_pose, est._kalman = recorded_move, recorded_kalman

    def seen(pose):
        return [Observation(i, observe(pose, l) + rng.multivariate_normal(np.zeros(2), SIGHTING_COV), SIGHTING_COV)
                for i, l in enumerate(LANDMARKS)]

    truth = np.zeros(3)
    est.reset(truth, np.diag([1e-6, 1e-6, 1e-6]))
    est.update(seen(truth))  # both landmarks initialised at pose 0: no Kalman update yet
    for _ in range(STEPS):
        move = np.array([0.5, 0.1, 0.15])
        truth = compose(truth, move)
        est.predict(Odometry(move + rng.multivariate_normal(np.zeros(3), ODOMETRY_COV), ODOMETRY_COV))
        est.update(seen(truth))
    assert len(fs) == len(hs) == STEPS
    return fs, hs


def unobservable_dimension(fs: list[np.ndarray], hs: list[np.ndarray]) -> int:
    """The null-space dimension of the observability matrix [H_1 Φ_1; H_2 Φ_2 Φ_1; ...]."""
    phi, rows = np.eye(7), []
    for f, h in zip(fs, hs):
        step = np.eye(7)
        step[:3, :3] = f
        phi = step @ phi
        rows.append(h @ phi)
    singular = np.linalg.svd(np.vstack(rows), compute_uv=False)
    return int(np.sum(singular < 1e-9 * singular[0]))


def test_first_estimates_keep_three_unobservable_directions_where_the_ekf_keeps_two():
    assert unobservable_dimension(*jacobians_used(FEJEKFSLAM)) == 3
    assert unobservable_dimension(*jacobians_used(EKFSLAM)) == 2


def test_the_propagation_jacobian_is_the_ekfs_when_the_first_estimate_is_the_latest():
    pose, delta = np.array([1.0, -2.0, 0.7]), np.array([0.4, 0.1, 0.2])
    np.testing.assert_allclose(fej_propagation_jacobian(pose, compose(pose, delta)),
                               compose_jacobians(pose, delta)[0], atol=1e-12)


def test_without_updates_it_is_the_ekf_and_it_conforms():
    a, b = FEJEKFSLAM(), EKFSLAM()
    for est in (a, b):
        est.reset(np.zeros(3), np.eye(3) * 0.01)
        for _ in range(5):
            est.predict(Odometry(np.array([0.3, 0.0, 0.1]), ODOMETRY_COV))
    np.testing.assert_allclose(a.pose()[0], b.pose()[0], atol=1e-12)
    np.testing.assert_allclose(a.pose()[1], b.pose()[1], atol=1e-12)
    check_estimator(FEJEKFSLAM)
    assert isinstance(estimators.create("ekf-fej"), FEJEKFSLAM)


def test_a_local_area_changes_nothing():
    """The local-area covariance (exact) gives the dense filter's answer for FEJ too."""
    rng = np.random.default_rng(1)
    lms = rng.uniform(-5, 5, (6, 2))
    runs = []
    for local in (None, 2):
        est, truth = FEJEKFSLAM(local_landmarks=local), np.zeros(3)
        rng = np.random.default_rng(2)
        for _ in range(30):
            move = np.array([0.3, 0.0, 0.12])
            truth = compose(truth, move)
            est.predict(Odometry(move + rng.multivariate_normal(np.zeros(3), ODOMETRY_COV), ODOMETRY_COV))
            est.update([Observation(i, observe(truth, l) + rng.normal(0, 0.1, 2), SIGHTING_COV)
                        for i, l in enumerate(lms) if np.hypot(*(l - truth[:2])) < 4])
        runs.append(est)
    np.testing.assert_allclose(runs[0].covariance(), runs[1].covariance(), atol=1e-10)
    np.testing.assert_allclose(runs[0].trajectory(), runs[1].trajectory(), atol=1e-10)
