"""The cubature algebra (estimators/cubature.py): the rule, the regression, tria."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators import cubature
from estimators.models import compose_jacobians, inverse_observe_jacobians, observe_jacobians


def random_sqrt(rng, m):
    a = rng.normal(size=(m, m))
    return np.linalg.cholesky(a @ a.T + 0.1 * np.eye(m))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 7), st.integers(1, 9), st.integers(0, 10_000))
def test_tria_is_a_lower_triangular_square_root(m, k, seed):
    a = np.random.default_rng(seed).normal(size=(m, k))
    t = cubature.tria(a)
    assert t.shape == (m, m)
    np.testing.assert_allclose(t @ t.T, a @ a.T, atol=1e-10)
    assert np.all(np.triu(t, 1) == 0.0) and np.all(np.diagonal(t) >= 0.0)
    u = cubature.tria_upper(a)
    np.testing.assert_allclose(u @ u.T, a @ a.T, atol=1e-10)
    assert np.all(np.tril(u, -1) == 0.0)


def test_points_reproduce_mean_and_covariance():
    rng = np.random.default_rng(0)
    mean, l = rng.normal(size=5), random_sqrt(rng, 5)
    pts = cubature.points(mean, l)
    assert pts.shape == (10, 5)
    np.testing.assert_allclose(pts.mean(axis=0), mean, atol=1e-12)
    dev = pts - mean
    np.testing.assert_allclose(dev.T @ dev / 10, l @ l.T, atol=1e-12)


def test_third_degree_rule_is_exact_for_cubic_means():
    rng = np.random.default_rng(1)
    mean, l = rng.normal(size=3), random_sqrt(rng, 3)
    p = l @ l.T
    # E[x0 x1] = p01 + m0 m1, E[x0^3] = m0^3 + 3 m0 p00
    reg = cubature.regress(lambda x: np.stack([x[:, 0] * x[:, 1], x[:, 0] ** 3], 1), mean, l)
    exact = [p[0, 1] + mean[0] * mean[1], mean[0] ** 3 + 3 * mean[0] * p[0, 0]]
    np.testing.assert_allclose(reg.mean, exact, rtol=1e-12)


def test_regression_of_an_affine_map_is_exact():
    rng = np.random.default_rng(2)
    a, b, c = rng.normal(size=(4, 3)), rng.normal(size=(4, 2)), rng.normal(size=4)
    mean, l = rng.normal(size=3), random_sqrt(rng, 3)
    w_mean, w_l = rng.normal(size=2), random_sqrt(rng, 2)
    extra = random_sqrt(rng, 4)
    reg = cubature.regress(lambda x: x[:, :3] @ a.T + x[:, 3:] @ b.T + c, mean, l,
                           noise=(w_mean, w_l), additive=extra)
    np.testing.assert_allclose(reg.mean, a @ mean + b @ w_mean + c, atol=1e-12)
    np.testing.assert_allclose(reg.gain, a, atol=1e-12)
    np.testing.assert_allclose(reg.noise @ reg.noise.T, b @ w_l @ w_l.T @ b.T + extra @ extra.T, atol=1e-12)
    np.testing.assert_allclose(reg.covariance(l @ l.T), a @ l @ l.T @ a.T + reg.noise @ reg.noise.T)


def test_headings_are_averaged_across_pi():
    values = np.array([[0.0, np.pi - 0.1], [0.0, -np.pi + 0.1], [0.0, np.pi - 0.2], [0.0, -np.pi + 0.2]])
    mean = cubature.weighted_mean(values, angles=(1,))
    assert abs(abs(mean[1]) - np.pi) < 1e-12  # not 0, which a plain mean gives
    dev = cubature.deviations(values, mean, angles=(1,))
    np.testing.assert_allclose(np.sort(np.abs(dev[:, 1])), [0.1, 0.1, 0.2, 0.2], atol=1e-12)


@pytest.mark.parametrize("heading", [0.3, np.pi - 1e-3, -np.pi + 1e-3])
def test_model_regressions_tend_to_the_jacobians(heading):
    """As the spread shrinks the statistical gains become the models' Jacobians."""
    rng = np.random.default_rng(3)
    pose = np.array([1.0, -2.0, heading])
    eps = 1e-5
    l3, l2 = eps * random_sqrt(rng, 3), eps * random_sqrt(rng, 2)
    delta, z, lm = np.array([0.5, 0.1, 0.2]), np.array([3.0, -1.0]), np.array([4.0, 2.0])
    f_pose, f_delta = compose_jacobians(pose, delta)
    reg = cubature.motion(pose, l3, delta, l3)
    np.testing.assert_allclose(reg.gain, f_pose, atol=1e-8)
    np.testing.assert_allclose(reg.noise @ reg.noise.T, f_delta @ l3 @ l3.T @ f_delta.T, rtol=1e-5, atol=1e-20)
    assert abs(reg.mean[2] - (heading + 0.2 + np.pi) % (2 * np.pi) + np.pi) < 1e-9
    h_pose, h_l = observe_jacobians(pose, lm)
    l5 = eps * random_sqrt(rng, 5)
    reg = cubature.measurement(np.r_[pose, lm], l5, l2)
    np.testing.assert_allclose(reg.gain, np.hstack([h_pose, h_l]), atol=1e-8)
    g_pose, g_z = inverse_observe_jacobians(pose, z)
    reg = cubature.new_landmark(pose, l3, z, l2)
    np.testing.assert_allclose(reg.gain, g_pose, atol=1e-8)
    np.testing.assert_allclose(reg.noise @ reg.noise.T, g_z @ l2 @ l2.T @ g_z.T, rtol=1e-5, atol=1e-20)


def test_cholesky_names_what_is_not_positive_definite():
    with pytest.raises(ValueError, match="pose covariance is not positive definite"):
        cubature.cholesky(np.diag([1.0, -1.0]), "pose covariance")
