"""Statistics across Monte Carlo seeds, so that a difference between two rows can be judged: the
mean with a bootstrap confidence interval, and paired tests over the seeds (Wilcoxon signed-rank,
exact for these few seeds) with their effect size and Holm's correction for a family of them.

scipy.stats does the statistics (`bootstrap`, `wilcoxon`, `rankdata`); statsmodels does Holm's
step-down correction, which scipy.stats lacks (`multipletests`). Everything is seeded: the
bootstrap draws with numpy's default_rng(BOOTSTRAP_SEED).
"""

from __future__ import annotations

import gc
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import stats

BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95
RESOLUTION = 1e-9  # m: per-seed differences this small are floating-point noise, ties: ckf and srckf
# (one filter, two factorisations) differ by 1e-12 m on one CPU and by 1e-13 m of the other sign on another


def mean_interval(values: Sequence[float], confidence: float = CONFIDENCE) -> tuple[float, float] | None:
    """The percentile bootstrap `confidence` interval of the mean of `values` (None for fewer
    than two; the value itself where they are all equal)."""
    x = np.asarray(values, float)
    if x.size < 2:
        return None
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    result = stats.bootstrap((x,), np.mean, confidence_level=confidence, n_resamples=BOOTSTRAP_RESAMPLES,
                             method="percentile", rng=np.random.default_rng(BOOTSTRAP_SEED))
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


@dataclass(frozen=True)
class Paired:
    """Two rows' RMSE paired by seed: the median of first minus second (m; negative: the first
    is better), how many seeds the first won, the two-sided p-value of the Wilcoxon signed-rank
    test of the differences (exact for these few seeds; 1.0 where every difference is zero;
    differences within RESOLUTION count as zero),
    its effect size (the matched-pairs rank-biserial correlation, -1 when the first wins on
    every seed, +1 when it loses on every one) and, within a family of tests, the p-value after
    Holm's correction (None outside one). With n seeds no p-value can fall below 2 / 2^n
    (0.0625 for 5)."""

    first: str
    second: str
    seeds: int
    median_difference: float
    first_wins: int
    p_value: float
    effect: float
    p_holm: float | None = None


def paired(first: str, second: str, x: Sequence[float], y: Sequence[float]) -> Paired:
    """The `Paired` comparison of per-seed values x (of `first`) and y (of `second`)."""
    d = np.asarray(x, float) - np.asarray(y, float)
    d[np.abs(d) <= RESOLUTION] = 0.0
    nonzero = d[d != 0]
    if nonzero.size == 0:
        return Paired(first, second, len(d), 0.0, 0, 1.0, 0.0)
    ranks = stats.rankdata(np.abs(nonzero))
    effect = float((ranks[nonzero > 0].sum() - ranks[nonzero < 0].sum()) / ranks.sum())
    p = float(stats.wilcoxon(d, method="exact").pvalue)
    return Paired(first, second, len(d), float(np.median(d)), int((d < 0).sum()), p, effect)


def holm(tests: Sequence[Paired]) -> tuple[Paired, ...]:
    """`tests` as one family, each with its Holm-corrected p-value."""
    if not tests:
        return ()
    from statsmodels.stats.multitest import multipletests  # pandas comes with it: only when needed

    gc.freeze()  # its Holm calls gc.collect(): 0.15 s a family over a sweep's heap, now over nothing
    try:
        adjusted = multipletests([t.p_value for t in tests], method="holm")[1]
    finally:
        gc.unfreeze()
    return tuple(replace(t, p_holm=float(p)) for t, p in zip(tests, adjusted))
