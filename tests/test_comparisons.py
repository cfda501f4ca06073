"""Table 2 states the filters' ordering with a paired test over seeds (issue 12's targets): the
Wilcoxon signed-rank test on each pair's per-seed RMSE, exact for few seeds."""

from __future__ import annotations

import pytest

from bench.experiments.table2 import Row, compare
from bench.reports.table2 import _comparisons_md


def row(name: str, rmse: tuple[float, ...], failures: tuple[str, ...] = ()) -> Row:
    return Row(name, len(rmse), failures, rmse, sum(rmse) / len(rmse), 0.0, None, None, None, None, None, None,
               None, "none")


def test_a_pair_is_tested_seed_by_seed_and_five_seeds_cannot_reach_five_percent():
    ekf = row("ekf", (0.030, 0.031, 0.029, 0.032, 0.030))
    fej = row("ekf-fej", (0.050, 0.041, 0.059, 0.057, 0.036))
    ckf = row("ckf", (0.030, 0.031, 0.029, 0.032, 0.030))
    (first, second, third) = compare([ekf, fej, ckf, row("isam2", (0.01,) * 5)])
    assert (first.first, first.second) == ("ekf", "ekf-fej") and first.first_wins == 5
    assert first.p_value == pytest.approx(2 / 2**5)  # every seed one way: the smallest exact p of 5 pairs
    assert first.median_difference == pytest.approx(-0.020)  # of -0.020, -0.010, -0.030, -0.025, -0.006
    assert (second.first, second.second, second.p_value) == ("ekf", "ckf", 1.0)  # identical: no difference
    assert (third.first, third.second, third.first_wins) == ("ekf-fej", "ckf", 0)


def test_mixed_wins_give_a_larger_p_and_failed_rows_are_left_out():
    a = row("ekf", (0.030, 0.035, 0.029, 0.040, 0.030, 0.033))
    b = row("ckf", (0.031, 0.034, 0.030, 0.038, 0.031, 0.032))
    (pair,) = compare([a, b, row("srckf", (0.03,) * 6, failures=("seed 2: boom",))])
    assert pair.first_wins == 3 and 0.3 < pair.p_value <= 1.0
    text = "\n".join(_comparisons_md([pair]))
    assert "| ekf | ckf |" in text and "6 seeds" in text and "0.0312" in text  # 2 / 2^6


def _benchmarks(scale: float, seeds: int = 8, steps: int = 400):
    """Runs whose pose errors are drawn from N(0, P) and whose stated covariance is scale * P."""
    import numpy as np

    from bench.core.runner import Benchmark, Reference, RunResult
    from estimators.robust import NONE

    rng = np.random.default_rng(3)
    p = np.diag([0.04, 0.02, 0.01])
    truth = np.zeros((steps + 1, 3))
    out = []
    for seed in range(seeds):
        means = rng.multivariate_normal(np.zeros(3), p, size=steps + 1)
        covs = np.tile(scale * p, (steps + 1, 1, 1))
        result = RunResult("ekf", None, means, {}, means, covs, 1.0, steps)
        out.append((seed, Benchmark("sim", "h", steps, (result,), Reference("ground truth", truth, {}, True), "",
                                    NONE)))
    return out


def test_the_monte_carlo_nees_test_passes_a_consistent_filter_and_fails_an_overconfident_one():
    from bench.experiments.table2 import summarise

    consistent = summarise("ekf", _benchmarks(1.0))
    assert 0.9 <= consistent.nees_steps_inside <= 0.99  # 95 % expected
    low, high = consistent.nees_step_bounds
    assert (low, high) == pytest.approx((12.401 / 8, 39.364 / 8), abs=1e-3)  # chi2(24)'s 2.5 and 97.5 % points (tables), / 8
    overconfident = summarise("ekf", _benchmarks(0.25))  # covariances stated a quarter as large: NEES about 12
    assert overconfident.nees_steps_inside < 0.2
    assert summarise("ekf", _benchmarks(1.0, seeds=1)).nees_steps_inside is None  # one run: no Monte Carlo test
