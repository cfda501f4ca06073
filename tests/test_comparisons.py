"""Table 2 states the filters' ordering with a paired test over seeds (issue 12's targets): the
Wilcoxon signed-rank test on each pair's per-seed RMSE, exact for few seeds."""

from __future__ import annotations

import pytest

from bench.experiments.table2 import Row, Section, against, compare
from bench.experiments.seed_statistics import mean_interval
from bench.reports.table2 import _comparisons_md, section_md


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
    assert first.effect == -1.0 and third.effect == 1.0 and second.effect == 0.0  # rank-biserial
    assert first.p_holm == pytest.approx(3 * 2 / 2**5)  # Holm: the smallest of 3 p-values times 3
    assert third.p_holm == pytest.approx(3 * 2 / 2**5) and second.p_holm == 1.0


def test_differences_of_floating_point_noise_are_ties_so_every_cpu_reports_the_same_test():
    """ckf and srckf are one filter in two factorisations: their per-seed RMSE differ by 1e-12 m,
    of one sign on one CPU and of another on the next. Within RESOLUTION a difference is a tie;
    one real difference among the ties is still tested."""
    from bench.experiments.seed_statistics import RESOLUTION, paired

    base = (0.030, 0.031, 0.029, 0.032, 0.030)
    for noise in ((2e-12, -1e-12, 3e-12, 0.0, 1e-13), (-2e-12, 1e-12, -3e-12, -1e-13, 0.0)):
        test = paired("ckf", "srckf", base, [b + e for b, e in zip(base, noise)])
        assert (test.p_value, test.effect, test.first_wins, test.median_difference) == (1.0, 0.0, 0, 0.0)
    real = paired("ckf", "srckf", base, [b + e for b, e in zip(base, (1e-12, 1e-3, -1e-12, 1e-3, 1e-3))])
    assert real.first_wins == 3 and real.effect == -1.0 and real.p_value == pytest.approx(0.25)  # 3 pairs, all won
    assert RESOLUTION < 1e-6  # far below any difference a table shows (0.1 mm)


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


def test_every_row_is_tested_against_the_papers_ekf_with_holms_correction():
    ekf = row("ekf", (0.030, 0.031, 0.029, 0.032, 0.030, 0.031))
    better = row("isam2", (0.010, 0.012, 0.011, 0.013, 0.009, 0.012))
    mixed = row("ckf", (0.031, 0.030, 0.030, 0.031, 0.031, 0.030))
    failed = row("srckf", (0.02,) * 6, failures=("seed 1: boom",))
    tests = {t.first: t for t in against("ekf", [ekf, better, mixed, failed])}
    assert set(tests) == {"isam2", "ckf"} and all(t.second == "ekf" for t in tests.values())
    assert tests["isam2"].first_wins == 6 and tests["isam2"].effect == -1.0
    assert tests["isam2"].p_value == pytest.approx(2 / 2**6) and tests["isam2"].p_holm == pytest.approx(2 * 2 / 2**6)
    assert tests["ckf"].p_holm >= tests["ckf"].p_value and -1 < tests["ckf"].effect < 1
    assert against("nope", [ekf, better]) == () and against("ekf", [row("ekf", (0.03,))]) == ()
    text = "\n".join(section_md(Section("t", ("h",), "truth", tuple(range(6)), (ekf, better), against_paper=tuple(tests.values()))))
    assert "against the paper's EKF" in text and "| isam2 | ekf | -0.0190 | 6/6 | 0.0312 | 0.0625 | -1.00 |" in text


def test_the_mean_has_a_seeded_bootstrap_interval_that_covers_it():
    values = (0.030, 0.031, 0.029, 0.035, 0.030)
    low, high = mean_interval(values)
    assert low < sum(values) / len(values) < high and 0.029 <= low and high <= 0.035
    assert mean_interval(values) == (low, high)  # seeded
    assert mean_interval((0.03,)) is None and mean_interval((0.03, 0.03)) == (0.03, 0.03)
    wide = mean_interval((0.01, 0.05, 0.02, 0.09, 0.03))
    assert wide[1] - wide[0] > 3 * (high - low)
