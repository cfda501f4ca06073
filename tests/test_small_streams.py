"""Stopping rules that work on every problem size (issue 12, item 4): every built-in estimator
runs to a finite answer on tiny and degenerate streams (one step; one landmark; no landmarks; a
landmark seen once; a long odometry-only stretch before the landmarks come back) and on the
shared DLR excerpt, the real file on which a smoother's Levenberg-Marquardt once gave up."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import estimators
from bench.core.dataset import Dataset, Step
from bench.core.runner import run_estimators
from bench.data import load
from estimators import Observation, Odometry
from estimators.models import compose, observe

BUILT_INS = list(estimators.registry.BUILTINS)
ODOMETRY_COV = np.diag([0.02, 0.01, 0.005]) ** 2
SIGHTING_COV = np.eye(2) * 0.05**2
LANDMARKS = {1: np.array([3.0, 2.0]), 2: np.array([6.0, -2.0]), 3: np.array([1.0, -3.0])}


def stream(name: str, n_steps: int, seen: dict[int, tuple[int, ...]], seed: int = 0) -> Dataset:
    """A robot driving an arc in `n_steps` steps, with its truth; `seen` maps a pose (0: the
    first, before any step) to the landmarks observed there (noisy by their stated covariances)."""
    rng = np.random.default_rng(seed)
    truth, steps = [np.zeros(3)], []

    def sightings(k: int) -> tuple[Observation, ...]:
        return tuple(Observation(i, observe(truth[k], LANDMARKS[i]) + rng.multivariate_normal(np.zeros(2), SIGHTING_COV),
                                 SIGHTING_COV) for i in seen.get(k, ()))

    initial = sightings(0)
    for k in range(1, n_steps + 1):
        move = np.array([0.1, 0.0, 0.02])
        truth.append(compose(truth[-1], move))
        steps.append(Step(Odometry(move + rng.multivariate_normal(np.zeros(3), ODOMETRY_COV), ODOMETRY_COV),
                          sightings(k)))
    return Dataset(name, tuple(steps), truth=np.array(truth), landmarks_truth=dict(LANDMARKS),
                   initial_observations=initial)


BLIND = 1500  # the odometry-only stretch: the pose's uncertainty grows to metres before the landmarks return
CASES = {
    "one step": stream("one step", 1, {1: (1,)}),
    "one landmark": stream("one landmark", 20, {k: (1,) for k in range(21)}),
    "no landmarks": stream("no landmarks", 20, {}),
    "a landmark seen once": stream("a landmark seen once", 20, {10: (2,)}),
    "a long odometry-only stretch": stream("a long odometry-only stretch", BLIND + 10,
                                           {k: (1, 2, 3) for k in (*range(5), *range(BLIND + 5, BLIND + 11))}),
}


def assert_finished(dataset: Dataset) -> None:
    benchmark = run_estimators(dataset, BUILT_INS, progress="never")
    failed = {r.name: r.error for r in benchmark.results if not r.ok}
    assert not failed, f"{dataset.name}: {failed}"
    for r in benchmark.results:
        assert r.trajectory.shape == (len(dataset.steps) + 1, 3) and np.isfinite(r.trajectory).all(), r.name
        for i, (mean, cov) in r.landmarks.items():
            assert np.isfinite(mean).all() and np.all(np.linalg.eigvalsh(cov) > 0), f"{r.name}: landmark {i}"
        assert set(r.landmarks) <= {o.landmark for s in dataset.steps for o in s.observations} | \
            {o.landmark for o in dataset.initial_observations}, r.name


@pytest.mark.parametrize("case", CASES)
def test_every_builtin_finishes_a_tiny_or_degenerate_stream(case):
    assert_finished(CASES[case])


def test_every_builtin_finishes_the_shared_dlr_excerpt(shared_data: Path):
    assert_finished(load(f"dlr:{shared_data / 'dlr' / 'real_excerpt.txt'}"))
