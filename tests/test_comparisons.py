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
