"""Metrics: eq. 9 RMSE, eq. 10/11 errors per axis, landmark RMSE, NEES and its bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from bench.core.metrics import (
    chi2_quantile,
    compute_metrics,
    landmark_rmse,
    max_abs_errors,
    nees,
    nees_bounds,
    pose_errors,
    position_rmse,
    squared_errors,
)


def path(rng: np.random.Generator, n: int = 50) -> np.ndarray:
    p = rng.normal(size=(n, 3)) * [10.0, 10.0, 3.0]
    p[:, 2] = (p[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return p


def test_rmse_is_equation_9() -> None:
    rng = np.random.default_rng(0)
    ref = path(rng)
    est = ref + rng.normal(size=ref.shape) * 0.3
    total = sum((est[t, 0] - ref[t, 0]) ** 2 + (est[t, 1] - ref[t, 1]) ** 2 for t in range(len(ref)))
    assert position_rmse(est, ref) == pytest.approx(math.sqrt(total / len(ref)), rel=1e-12)


def test_rmse_of_a_constant_offset_is_its_length_and_ignores_heading() -> None:
    ref = path(np.random.default_rng(1))
    est = ref + [3.0, -4.0, 0.0]
    est[:, 2] += 1.0
    assert position_rmse(est, ref) == pytest.approx(5.0, rel=1e-12)


def test_errors_per_axis_and_their_maxima() -> None:
    ref = path(np.random.default_rng(2), 20)
    est = ref.copy()
    est[7, 0] -= 0.168
    est[12, 1] += 0.494
    est[3, 1] -= 0.2
    sq = squared_errors(est, ref)
    assert sq.shape == (20, 2)
    assert np.argmax(sq[:, 0]) == 7 and np.argmax(sq[:, 1]) == 12
    mx, my = max_abs_errors(est, ref)
    assert mx == pytest.approx(0.168, rel=1e-9) and my == pytest.approx(0.494, rel=1e-9)


def test_heading_difference_is_wrapped() -> None:
    a = np.array([[0.0, 0.0, 3.1]])
    b = np.array([[0.0, 0.0, -3.1]])
    assert pose_errors(a, b)[0, 2] == pytest.approx(6.2 - 2 * np.pi)


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        position_rmse(np.zeros((4, 3)), np.zeros((5, 3)))


def test_landmark_rmse_matches_by_id() -> None:
    ref = {1: np.array([0.0, 0.0]), 2: np.array([5.0, 5.0]), 3: np.array([1.0, 1.0])}
    est = {2: np.array([5.0, 8.0]), 1: np.array([4.0, 0.0]), 9: np.array([100.0, 100.0])}
    assert landmark_rmse(est, ref) == pytest.approx(math.sqrt((16 + 9) / 2))
    assert landmark_rmse({7: np.zeros(2)}, ref) is None


def test_nees_is_the_mahalanobis_square() -> None:
    truth = np.zeros((2, 3))
    est = np.array([[1.0, 2.0, 0.5], [0.0, 0.0, 2 * np.pi - 0.1]])
    covs = np.array([np.diag([1.0, 4.0, 0.25]), np.diag([1.0, 1.0, 0.01])])
    np.testing.assert_allclose(nees(est, covs, truth), [1 + 1 + 1, 1.0], rtol=1e-12)


def test_average_nees_of_a_consistent_estimate_falls_in_the_bounds() -> None:
    rng = np.random.default_rng(3)
    n = 4000
    truth = path(rng, n)
    a = rng.normal(size=(n, 3, 3))
    covs = 0.01 * (a @ a.transpose(0, 2, 1) + 0.1 * np.eye(3))  # headings far from the wrap
    errors = np.einsum("nij,nj->ni", np.linalg.cholesky(covs), rng.normal(size=(n, 3)))
    lo, hi = nees_bounds(n)
    assert lo < np.mean(nees(truth + errors, covs, truth)) < hi
    assert np.mean(nees(truth + 1.5 * errors, covs, truth)) > hi
    assert np.mean(nees(truth + 0.7 * errors, covs, truth)) < lo


@pytest.mark.parametrize("dof", [10, 30, 300, 3000, 21000])
@pytest.mark.parametrize("p", [0.025, 0.5, 0.975])
def test_wilson_hilferty_against_scipy(dof: int, p: float) -> None:
    tolerance = 1e-2 if dof < 100 else 1e-4
    assert chi2_quantile(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=tolerance)


@pytest.mark.parametrize("n", [5, 100, 6969])
def test_nees_bounds_against_scipy(n: int) -> None:
    lo, hi = nees_bounds(n)
    assert lo == pytest.approx(chi2.ppf(0.025, 3 * n) / n, rel=1e-2)
    assert hi == pytest.approx(chi2.ppf(0.975, 3 * n) / n, rel=1e-2)
    assert lo < 3.0 < hi


@pytest.mark.parametrize("p, dof", [(0.0, 3), (1.0, 3), (0.5, 0)])
def test_chi2_quantile_rejects_bad_arguments(p: float, dof: int) -> None:
    with pytest.raises(ValueError):
        chi2_quantile(p, dof)


def test_compute_metrics_marks_what_does_not_apply() -> None:
    ref = path(np.random.default_rng(4), 11)
    est = ref + 0.1
    m = compute_metrics(est, {1: np.zeros(2)}, reference=ref, reference_landmarks=None, seconds=2.0, n_steps=10)
    assert m.rmse == pytest.approx(position_rmse(est, ref))
    assert m.landmark_rmse is None and m.nees is None and m.nees_bounds is None
    assert m.seconds_per_step == pytest.approx(0.2)
    none = compute_metrics(None, None, reference=ref, reference_landmarks=None)
    assert (none.rmse, none.max_error_x, none.seconds, none.seconds_per_step) == (None, None, None, None)
