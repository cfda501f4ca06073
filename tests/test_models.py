"""The shared SE(2) models: every Jacobian against central finite differences (headings near
+-pi included), compose/between and observe/inverse_observe as inverses, wrap_angle's range,
and the row-wise *_many variants against the single ones."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from estimators import models

RNG_SEED = 20240611
HEADINGS_NEAR_PI = [np.pi - 1e-7, -np.pi + 1e-7, np.pi - 0.3, -np.pi, 3.0, -3.0]


def _random_poses(n: int) -> np.ndarray:
    rng = np.random.default_rng(RNG_SEED)
    poses = np.column_stack([rng.uniform(-20, 20, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    poses[: len(HEADINGS_NEAR_PI), 2] = HEADINGS_NEAR_PI
    return poses


POSES = _random_poses(24)
RNG = np.random.default_rng(RNG_SEED + 1)
DELTAS = np.column_stack([RNG.uniform(-3, 3, (24, 2)), RNG.uniform(-np.pi, np.pi, 24)])
POINTS = RNG.uniform(-20, 20, (24, 2))


def numeric_jacobian(f, x: np.ndarray, angle_rows: tuple[int, ...] = (), eps: float = 1e-6) -> np.ndarray:
    """Central differences of f at x; output rows in angle_rows are differenced through wrap_angle."""
    columns = []
    for i in range(len(x)):
        step = np.zeros_like(x)
        step[i] = eps
        diff = np.asarray(f(x + step)) - np.asarray(f(x - step))
        for r in angle_rows:
            diff[r] = models.wrap_angle(diff[r])
        columns.append(diff / (2 * eps))
    return np.column_stack(columns)


CASES = list(zip(POSES, DELTAS, POINTS))


@pytest.mark.parametrize(("pose", "delta", "_"), CASES)
def test_compose_jacobians(pose, delta, _):
    f_pose, f_delta = models.compose_jacobians(pose, delta)
    np.testing.assert_allclose(f_pose, numeric_jacobian(lambda p: models.compose(p, delta), pose, (2,)), atol=1e-6)
    np.testing.assert_allclose(f_delta, numeric_jacobian(lambda d: models.compose(pose, d), delta, (2,)), atol=1e-6)


@pytest.mark.parametrize(("pose", "_", "point"), CASES)
def test_observe_jacobians(pose, _, point):
    h_pose, h_lm = models.observe_jacobians(pose, point)
    np.testing.assert_allclose(h_pose, numeric_jacobian(lambda p: models.observe(p, point), pose), atol=1e-6)
    np.testing.assert_allclose(h_lm, numeric_jacobian(lambda l: models.observe(pose, l), point), atol=1e-6)


@pytest.mark.parametrize(("pose", "_", "z"), CASES)
def test_inverse_observe_jacobians(pose, _, z):
    g_pose, g_z = models.inverse_observe_jacobians(pose, z)
    np.testing.assert_allclose(g_pose, numeric_jacobian(lambda p: models.inverse_observe(p, z), pose), atol=1e-6)
    np.testing.assert_allclose(g_z, numeric_jacobian(lambda v: models.inverse_observe(pose, v), z), atol=1e-6)


def _assert_same_pose(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(a[:2], b[:2], atol=1e-9)
    assert abs(models.wrap_angle(a[2] - b[2])) < 1e-12


@pytest.mark.parametrize(("pose", "delta", "_"), CASES)
def test_compose_and_between_are_inverses(pose, delta, _):
    _assert_same_pose(models.between(pose, models.compose(pose, delta)), delta)
    other = models.compose(pose, delta[::-1] * [1.0, -1.0, 0.5])
    _assert_same_pose(models.compose(pose, models.between(pose, other)), other)


@pytest.mark.parametrize(("pose", "_", "point"), CASES)
def test_observe_and_inverse_observe_are_inverses(pose, _, point):
    np.testing.assert_allclose(models.inverse_observe(pose, models.observe(pose, point)), point, atol=1e-9)
    np.testing.assert_allclose(models.observe(pose, models.inverse_observe(pose, point)), point, atol=1e-9)


def test_observe_is_the_landmark_in_the_robot_frame():
    # facing +y from (1, 1): a landmark at (1, 3) is 2 m straight ahead, one at (0, 1) 1 m to the left
    pose = np.array([1.0, 1.0, np.pi / 2])
    np.testing.assert_allclose(models.observe(pose, np.array([1.0, 3.0])), [2.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(models.observe(pose, np.array([0.0, 1.0])), [0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(models.compose(pose, np.array([1.0, 0.0, np.pi])), [1.0, 2.0, -np.pi / 2], atol=1e-15)


def test_many_variants_equal_the_single_ones_row_by_row():
    composed = models.compose_many(POSES, DELTAS)
    observed = models.observe_many(POSES, POINTS)
    placed = models.inverse_observe_many(POSES, POINTS)
    h_poses, h_lms = models.observe_jacobians_many(POSES, POINTS)
    for k in range(len(POSES)):
        h_pose, h_lm = models.observe_jacobians(POSES[k], POINTS[k])
        np.testing.assert_allclose(h_poses[k], h_pose, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(h_lms[k], h_lm)
        np.testing.assert_array_equal(composed[k], models.compose(POSES[k], DELTAS[k]))
        np.testing.assert_array_equal(observed[k], models.observe(POSES[k], POINTS[k]))
        np.testing.assert_array_equal(placed[k], models.inverse_observe(POSES[k], POINTS[k]))
    assert np.all((composed[:, 2] >= -np.pi) & (composed[:, 2] < np.pi))


def test_between_wraps_the_heading_difference():
    a, b = np.array([0.0, 0.0, np.pi - 0.1]), np.array([0.0, 0.0, -np.pi + 0.1])
    assert models.between(a, b)[2] == pytest.approx(0.2)


@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_wrap_angle_range_and_equivalence(a):
    w = float(models.wrap_angle(a))
    assert -np.pi <= w < np.pi
    turns = (a - w) / (2 * np.pi)
    assert abs(turns - round(turns)) < 1e-9


def test_wrap_angle_edges_and_arrays():
    assert models.wrap_angle(np.pi) == -np.pi
    assert models.wrap_angle(-np.pi) == -np.pi
    assert models.wrap_angle(0.0) == 0.0
    np.testing.assert_allclose(models.wrap_angle(np.array([3 * np.pi / 2, -3 * np.pi / 2, 7.0])),
                               [-np.pi / 2, np.pi / 2, 7.0 - 2 * np.pi])


def test_rotation_is_orthonormal_and_counter_clockwise():
    r = models.rotation(0.7)
    np.testing.assert_allclose(r @ r.T, np.eye(2), atol=1e-15)
    np.testing.assert_allclose(models.rotation(np.pi / 2) @ [1.0, 0.0], [0.0, 1.0], atol=1e-15)


def test_between_many_is_between_row_by_row():
    rng = np.random.default_rng(11)
    a, b = rng.uniform(-5, 5, (20, 3)), rng.uniform(-5, 5, (20, 3))
    rows = np.array([models.between(p, q) for p, q in zip(a, b)])
    np.testing.assert_allclose(models.between_many(a, b), rows, rtol=0, atol=1e-12)
