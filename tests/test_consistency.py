"""Consistency as Bar-Shalom measures it, for every kind of estimator (issue 12, item 2): the
filters' NIS, the smoothers' NEES of their final marginals, iSAM2's online NEES every k steps,
each recorded by the runner, kept by the run cache and shown in Table 2 and its figure; and
each row's outlier policy carried by its run, not guessed from its name."""

from __future__ import annotations

import numpy as np
import pytest

from bench.core.jobs import run_all
from bench.core.metrics import nis_bounds, nis_per_dof
from bench.core.run_cache import RunCache
from bench.core.runner import evaluate, run_estimators
from bench.data import Dataset, Step
from bench.experiments.table2 import NeesCurve, estimate_nees, nees_curve, summarise
from bench.recordings.rerun import tracks_of
from bench.reports.run import metrics_json
from bench.reports.table2 import nees_figure
from estimators import Observation, Odometry
from estimators.batch import BatchSLAM
from estimators.ekf import EKFSLAM
from estimators.gaussian import Stacked, linearised
from estimators.isam2 import ISAM2SLAM
from estimators.models import compose, observe
from test_runner import assert_same_run

SIGMA_Z = 0.05
ODO_COV = np.diag([0.02, 0.01, 0.005]) ** 2


class Inline:
    """A `bench.core.jobs.Source` of a data set already built."""

    def __init__(self, dataset: Dataset) -> None:
        self._dataset = dataset

    def dataset(self) -> Dataset:
        return self._dataset


def world(seed: int, stated: float = 1.0, n_steps: int = 80) -> Dataset:
    """A robot on an arc among 8 landmarks; odometry and observation noise drawn from their
    covariances, which the stream states multiplied by `stated` squared (1: honest; below 1:
    overconfident)."""
    rng = np.random.default_rng(seed)
    landmarks = {i: rng.uniform(-8, 8, 2) for i in range(8)}
    z_cov = np.eye(2) * SIGMA_Z**2

    def seen(pose: np.ndarray) -> tuple[Observation, ...]:
        return tuple(Observation(i, observe(pose, l) + rng.normal(size=2) * SIGMA_Z, z_cov * stated**2)
                     for i, l in landmarks.items() if np.hypot(*(l - pose[:2])) < 7.0)

    poses, steps = [np.zeros(3)], []
    initial = seen(poses[0])
    for _ in range(n_steps):
        delta = np.array([0.3, 0.0, 0.08])
        poses.append(compose(poses[-1], delta))
        measured = delta + rng.multivariate_normal(np.zeros(3), ODO_COV)
        steps.append(Step(Odometry(measured, ODO_COV * stated**2), seen(poses[-1])))
    return Dataset("world", tuple(steps), truth=np.array(poses), landmarks_truth=landmarks,
                   initial_observations=initial)


def test_nis_is_the_innovation_whitened_by_its_joint_covariance():
    ekf = EKFSLAM(robust=None)
    ekf.reset(np.zeros(3), np.diag([1e-4, 1e-4, 1e-5]))
    ekf.update([Observation(1, [2.0, 1.0], np.eye(2) * 0.01), Observation(2, [1.0, -2.0], np.eye(2) * 0.02)])
    ekf.predict(Odometry([0.5, 0.0, 0.1], ODO_COV))
    observations = [Observation(1, [1.4, 1.2], np.eye(2) * 0.01), Observation(2, [0.7, -1.9], np.eye(2) * 0.02)]
    st = Stacked.of(np.array([ekf.index[1], ekf.index[2]]), observations)
    h, innovation = linearised(ekf.x, st)
    s = h @ ekf.covariance()[np.ix_(st.active, st.active)] @ h.T + st.noise()
    expected = innovation @ np.linalg.solve(s, innovation)
    ekf.update(observations)
    value, dof = ekf.nis()
    assert dof == 4 and value == pytest.approx(expected, rel=1e-10)
    ekf.update([])
    assert ekf.nis() == (0.0, 0)


def test_nis_per_dof_passes_an_honest_stream_and_fails_an_overconfident_one():
    def nis_of(stated: float) -> tuple[float, tuple[float, float]]:
        runs = [run_estimators(world(seed, stated), ["ekf"], progress=False, robust=None).results[0]
                for seed in range(4)]
        value, dof = nis_per_dof(np.concatenate([r.nis for r in runs]))
        return value, nis_bounds(dof)

    honest, (low, high) = nis_of(1.0)
    assert low <= honest <= high, (honest, low, high)
    overconfident, (_, high) = nis_of(0.5)
    assert overconfident > 2 * high, overconfident  # stated sigmas halved: about 4 per dof


def test_smoothers_report_the_nees_of_their_final_marginals():
    def final_nees(stated: float) -> float:
        bench = run_estimators(world(1, stated), ["batch"], progress=False, robust=None)
        (batch,) = bench.results
        assert batch.ok and batch.pose_means is None and batch.final_covariances.shape == (81, 3, 3)
        metrics = evaluate(batch, bench.reference)
        assert metrics.online_nees is None and metrics.nis is None
        return metrics.nees

    honest, overconfident = final_nees(1.0), final_nees(1 / 3)
    assert 1.0 < honest < 6.0, honest  # one seed, 81 correlated poses: loosely around 3
    assert overconfident > 5 * honest, (honest, overconfident)


def test_batch_final_marginals_are_its_pose_marginals():
    batch = BatchSLAM(robust=None)
    world(2).drive(batch)
    final = batch.trajectory_covariances()
    np.testing.assert_allclose(final[-1], batch.pose()[1], rtol=1e-9, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(final) > 0)


def test_isam2_is_asked_online_every_k_steps_and_reports_both_nees():
    bench = run_estimators(world(3), [("isam2", lambda: ISAM2SLAM(update_every=20, robust=None))], progress=False)
    (run,) = bench.results
    assert run.ok
    np.testing.assert_array_equal(run.recorded_steps, np.arange(0, 81, 20))
    assert run.pose_covariances.shape == (5, 3, 3) and run.final_covariances.shape == (81, 3, 3)
    metrics = evaluate(run, bench.reference)
    assert metrics.online_nees is not None and metrics.nees is not None and metrics.online_nees != metrics.nees
    steps, values = estimate_nees(run, bench.reference.trajectory)
    assert len(steps) == 81 and np.isclose(values.mean(), metrics.nees)
    (track,) = tracks_of(bench)  # the recording draws the smoothed path with its final marginals
    np.testing.assert_array_equal(track.pose_covs, run.final_covariances)


def test_isam2_is_not_asked_online_where_no_truth_can_measure_it():
    data = world(3, n_steps=40)
    blind = Dataset("no truth", data.steps, initial_observations=data.initial_observations)
    (run,) = run_estimators(blind, [("isam2", lambda: ISAM2SLAM(update_every=20, robust=None))], progress=False,
                            reference=None).results[:1]
    assert run.ok and run.pose_means is None and run.final_covariances.shape == (41, 3, 3)
    (ekf,) = run_estimators(blind, ["ekf"], progress=False).results[:1]
    assert ekf.pose_means.shape == (41, 3)  # a cheap covariance is still recorded (the recording draws it)


def test_the_run_cache_keeps_what_the_consistency_tests_need(tmp_path):
    sources = [Inline(world(4, n_steps=60))]
    cache = RunCache(tmp_path)
    first = run_all(sources, ["ekf", "isam2", "batch"], cache=cache, workers=1)
    again = run_all(sources, ["ekf", "isam2", "batch"], cache=RunCache(tmp_path), workers=1)
    assert first.computed == 3 and again.cached == 3
    for a, b in zip(first.benchmarks[0].results, again.benchmarks[0].results):
        assert_same_run(a, b)
    ekf, isam2, batch = again.benchmarks[0].results
    assert ekf.nis is not None and isam2.pose_steps is not None and batch.final_covariances is not None


def test_a_factory_under_a_registry_name_is_labelled_as_built():
    bench = run_estimators(world(5, n_steps=20), ["ekf", ("ekf-fej", lambda: EKFSLAM(robust=None))], progress=False)
    assert [r.robust for r in bench.results] == ["huber:3", "as built"]
    assert metrics_json(bench)["ekf-fej"]["robust"] == "as built"
    assert summarise("ekf-fej", [(0, bench)]).robust == "as built"


def test_table2_rows_and_curve_show_every_kind_of_consistency(tmp_path):
    benches = [(seed, run_estimators(world(seed, n_steps=40), ["ekf", "batch"], progress=False, robust=None))
               for seed in range(3)]
    ekf, batch = summarise("ekf", benches), summarise("batch", benches)
    assert ekf.nis is not None and ekf.nis_bounds[0] < 1 < ekf.nis_bounds[1] and ekf.online_every == 1
    assert ekf.online_nees == pytest.approx(ekf.nees)
    assert batch.nees is not None and batch.nis is None and batch.online_nees is None
    assert batch.nees_steps_inside is not None and batch.nees_step_bounds == ekf.nees_step_bounds
    curve = nees_curve("batch", benches)
    assert isinstance(curve, NeesCurve) and curve.seeds == 3 and curve.average.shape == (41,)
    assert np.isclose(curve.average.mean(), batch.nees)
    path = nees_figure([curve, nees_curve("ekf", benches)], tmp_path / "nees.png")
    assert path.stat().st_size > 10_000


def test_answering_online_counts_in_the_seconds_of_an_estimator_whose_covariance_is_not_cheap():
    import time

    from bench.core.runner import run_one

    class Slow(EKFSLAM):
        cheap_pose_covariance = False
        pose_covariance_every = 10

        def pose(self):
            time.sleep(0.05)
            return super().pose()

    class Cheap(Slow):
        cheap_pose_covariance = True

    data = world(6, n_steps=40)
    slow, cheap = (run_one(n, f, data, progress="never") for n, f in (("slow", Slow), ("cheap", Cheap)))
    assert len(slow.recorded_steps) == len(cheap.recorded_steps) == 5
    assert slow.seconds >= 5 * 0.05 > cheap.seconds
