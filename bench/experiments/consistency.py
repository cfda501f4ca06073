"""Where the NEES misses its bounds, and why: the building's Monte Carlo seeds run twice, once on
the observation stream as the front-end built it and once on the same observations redrawn from
the covariances the stream states (each error replaced by an independent draw of N(0, cov): the
model every estimator assumes, with the same landmarks seen at the same steps and the same
odometry). What changes between the two is the stream's honesty alone: an estimator consistent
on the redrawn stream but not on the built one is let down by its input (errors that repeat from
frame to frame, a heavy tail), one inconsistent on both by its own approximations (the EKF's
linearisation, Huang, Mourikis and Roumeliotis 2010).

`run_consistency` returns a `ConsistencyResult` (two `bench.experiments.table2.Section`s and their
NEES curves); `bench.reports.consistency` writes results/consistency.md (`vslam-bench consistency`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from bench.core.jobs import EstimatorSpec, run_all
from bench.core.run_cache import RunCache
from bench.data import Dataset, Step
from bench.experiments.table2 import NeesCurve, Section, nees_curves, section, simulated_title
from bench.frontend.scenario import Scenario
from bench.frontend.stream import Stream
from estimators.messages import Observation
from estimators.models import observe
from estimators.robust import DEFAULT, Robust

DEFAULT_SEEDS = 5
ESTIMATORS = ("ekf", "ekf-fej", "ckf", "isam2", "batch")
REDRAW_SEED = 1000  # seed s redraws its observations with numpy's default_rng(REDRAW_SEED + s)


def redrawn(dataset: Dataset, rng: np.random.Generator) -> Dataset:
    """`dataset` with every observation's error replaced by a draw of N(0, its stated cov) about
    the true landmark seen from the true pose (the same ids, covariances and steps)."""
    if dataset.truth is None or dataset.landmarks_truth is None:
        raise ValueError(f"{dataset.name}: redrawing observations needs the true poses and landmarks")
    truth, landmarks = dataset.truth, dataset.landmarks_truth

    def draw(observations: Sequence[Observation], pose: np.ndarray) -> tuple[Observation, ...]:
        return tuple(Observation(o.landmark, observe(pose, landmarks[o.landmark])
                                 + rng.multivariate_normal(np.zeros(2), o.cov), o.cov) for o in observations)

    steps = tuple(Step(s.odometry, draw(s.observations, truth[k + 1])) for k, s in enumerate(dataset.steps))
    return replace(dataset, name=f"{dataset.name} (redrawn)", steps=steps,
                   initial_observations=draw(dataset.initial_observations, truth[0]))


@dataclass(frozen=True, eq=False)
class RedrawnSource:
    """Monte Carlo seed `seed` of `scenario` with its observations redrawn (a
    `bench.core.jobs.Source`)."""

    scenario: Scenario
    stream: Stream
    seed: int

    def dataset(self) -> Dataset:
        return redrawn(self.scenario.dataset(self.seed, self.stream), np.random.default_rng(REDRAW_SEED + self.seed))


@dataclass(frozen=True, eq=False)
class ConsistencyResult:
    """The rows on the stream as built and on the redrawn one, the NEES over time of each, the
    outlier policy and how many runs were computed now or read from the run cache."""

    built: Section
    redrawn: Section
    built_curves: tuple[NeesCurve, ...]
    redrawn_curves: tuple[NeesCurve, ...]
    robust: str
    computed: int
    cached: int
    cache_notes: tuple[str, ...]

    @property
    def failures(self) -> list[tuple[str, str]]:
        return [(f"{r.name} ({title})", "; ".join(r.failures))
                for title, sec in (("built", self.built), ("redrawn", self.redrawn)) for r in sec.rows if not r.ok]


def run_consistency(names: Sequence[EstimatorSpec] = ESTIMATORS, seeds: int = DEFAULT_SEEDS,
                    scenario: Scenario | None = None, workers: int | None = None, cache: RunCache | None = None,
                    timeout: float | None = None, robust: Robust = DEFAULT) -> ConsistencyResult:
    """Every estimator of `names` on `seeds` seeds of the building, on the stream as built and
    redrawn (one pool for all the runs)."""
    scenario = scenario or Scenario()
    stream = scenario.stream()
    seed_list = list(range(seeds))
    sources = scenario.sources(stream, seed_list) + [RedrawnSource(scenario, stream, s) for s in seed_list]
    labels = [f"seed {s}" for s in seed_list] + [f"seed {s} redrawn" for s in seed_list]
    outcome = run_all(sources, names, cache=cache, workers=workers, timeout=timeout, label="consistency",
                      names=labels, robust=robust)
    title = simulated_title(scenario, seeds)
    halves = outcome.benchmarks[:seeds], outcome.benchmarks[seeds:]
    built, again = (section(f"{title}, {what}", "ground truth", seed_list, names, benches)
                    for what, benches in zip(("the stream as built", "its observations redrawn from their stated "
                                              "covariances"), halves))
    curves = [nees_curves(sec.rows, list(zip(seed_list, benches))) for sec, benches in zip((built, again), halves)]
    return ConsistencyResult(built, again, curves[0], curves[1], str(robust), outcome.computed, outcome.cached,
                             outcome.cache_notes)
