"""The runner with small estimators defined here: success, exceptions, NaN, references,
recorded covariances; and the progress bar it draws."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest

import estimators
from bench.data import Dataset, Step
from bench.core.metrics import position_rmse
from bench.core.progress import Progress
from bench.core.runner import Reference, RunResult, covariance_every, evaluate, run_estimators, run_one
from estimators import Observation, Odometry
from estimators.models import compose, compose_jacobians, inverse_observe, observe


def assert_same_run(a: RunResult, b: RunResult) -> None:
    """Two results of one run: the same name, policy, outcome, trajectory, map, recorded poses
    (and their steps), final covariances, NIS and association score and pairs, exactly."""
    assert a.name == b.name and a.ok == b.ok and a.robust == b.robust and a.association == b.association
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    assert sorted(a.landmarks) == sorted(b.landmarks)
    for i in a.landmarks:
        np.testing.assert_array_equal(a.landmarks[i][0], b.landmarks[i][0])
        np.testing.assert_array_equal(a.landmarks[i][1], b.landmarks[i][1])
    for x, y in ((a.pose_means, b.pose_means), (a.pose_covariances, b.pose_covariances),
                 (a.recorded_steps, b.recorded_steps), (a.final_covariances, b.final_covariances), (a.nis, b.nis),
                 (a.association_links, b.association_links)):
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)


def simulated(seed: int = 0, n_steps: int = 60, truth: bool = True) -> Dataset:
    """A robot driving a noisy arc among a few landmarks, odometry noise drawn from its cov."""
    rng = np.random.default_rng(seed)
    cov = np.diag([0.02, 0.01, 0.005]) ** 2
    landmarks = {i: rng.uniform(-8, 8, 2) for i in range(10, 16)}
    z_cov = np.eye(2) * 0.05**2
    poses, steps = [np.zeros(3)], []

    def seen(pose: np.ndarray) -> tuple[Observation, ...]:
        return tuple(
            Observation(i, observe(pose, l) + rng.normal(size=2) * 0.05, z_cov)
            for i, l in landmarks.items()
            if np.hypot(*(l - pose[:2])) < 6.0
        )

    initial = seen(poses[0])
    for _ in range(n_steps):
        true_delta = np.array([0.3, 0.0, 0.1])
        poses.append(compose(poses[-1], true_delta))
        measured = true_delta + rng.multivariate_normal(np.zeros(3), cov)
        steps.append(Step(Odometry(measured, cov), seen(poses[-1])))
    return Dataset(
        "sim",
        tuple(steps),
        truth=np.array(poses) if truth else None,
        landmarks_truth=landmarks if truth else None,
        initial_observations=initial,
    )


class DeadReckoning:
    """Odometry alone, its covariance propagated; a landmark stays where it was first seen."""

    cheap_pose_covariance = True
    ignores_robust = True  # it weighs no observation, so an outlier policy has nothing to act on

    def reset(self, pose, cov) -> None:
        self.x, self.P = np.array(pose, float), np.array(cov, float)
        self.history: list[np.ndarray] = []
        self.map: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def predict(self, odometry: Odometry) -> None:
        self.history.append(self.x.copy())
        f_pose, f_delta = compose_jacobians(self.x, odometry.delta)
        self.x = compose(self.x, odometry.delta)
        self.P = f_pose @ self.P @ f_pose.T + f_delta @ odometry.cov @ f_delta.T

    def update(self, observations) -> None:
        for o in observations:
            self.map.setdefault(o.landmark, (inverse_observe(self.x, o.xy), np.eye(2)))

    def pose(self):
        return self.x.copy(), self.P.copy()

    def landmarks(self):
        return dict(self.map)

    def trajectory(self):
        return np.array(self.history + [self.x])


class FailsAtStep3(DeadReckoning):
    def predict(self, odometry: Odometry) -> None:
        if len(self.history) == 2:
            raise RuntimeError("boom")
        super().predict(odometry)


class NaNAtStep5(DeadReckoning):
    cheap_pose_covariance = False

    def predict(self, odometry: Odometry) -> None:
        super().predict(odometry)
        if len(self.history) == 5:
            self.x[1] = np.nan


class NaNCovarianceAtStep4(DeadReckoning):
    def predict(self, odometry: Odometry) -> None:
        super().predict(odometry)
        if len(self.history) == 4:
            self.P[2, 2] = np.inf


class ShortTrajectory(DeadReckoning):
    def trajectory(self):
        return super().trajectory()[1:]


class Counting(DeadReckoning):
    made = 0

    def __init__(self) -> None:
        type(self).made += 1


def test_failures_are_rows_and_the_others_finish() -> None:
    d = simulated()
    bench = run_estimators(
        d,
        [("dr", DeadReckoning), ("fail", FailsAtStep3), ("nan", NaNAtStep5), ("nancov", NaNCovarianceAtStep4),
         ("short", ShortTrajectory)],
        progress=False,
    )
    by = {r.name: r for r in bench.results}
    assert [r.name for r in bench.results] == ["dr", "fail", "nan", "nancov", "short"]
    assert by["dr"].ok and by["dr"].trajectory.shape == (61, 3)
    assert by["fail"].error == "step 3: RuntimeError: boom"
    assert by["nan"].error.startswith("step 5: ") and "not finite" in by["nan"].error
    assert by["nancov"].error == "step 4: FloatingPointError: pose() covariance is not finite"
    assert "shape (60, 3), expected (61, 3)" in by["short"].error
    assert {r.name for r in bench.failed} == {"fail", "nan", "nancov", "short"}
    assert all(r.trajectory is None for r in bench.failed)


def test_creation_failure_is_a_row() -> None:
    def broken():
        raise ImportError("no such backend")

    (result,) = run_estimators(simulated(n_steps=3), [("broken", broken)], progress=False).results
    assert result.error == "create: ImportError: no such backend"


def test_truth_is_the_reference_and_metrics_follow() -> None:
    d = simulated()
    bench = run_estimators(d, {"dr": DeadReckoning}, progress=False)
    assert bench.reference.is_truth and bench.reference.source == "ground truth"
    assert bench.stream_hash == d.stream_hash() and bench.n_steps == 60
    (dr,) = bench.results
    m = evaluate(dr, bench.reference)
    assert m.rmse == pytest.approx(position_rmse(dr.trajectory, d.truth))
    assert 0.0 < m.rmse < 1.0
    assert m.landmark_rmse is not None and m.landmark_rmse < 1.0
    # Odometry noise drawn from the covariance the filter propagates: NEES is near its dof.
    assert 1.0 < m.nees < 6.0
    assert m.nees_bounds[0] < 3.0 < m.nees_bounds[1]
    assert m.seconds == dr.seconds > 0.0 and m.seconds_per_step == pytest.approx(dr.seconds / 60)


def test_recorded_poses_follow_every_update() -> None:
    d = simulated(n_steps=10)
    (dr,) = run_estimators(d, [("dr", DeadReckoning)], progress=False).results
    assert dr.pose_means.shape == (11, 3) and dr.pose_covariances.shape == (11, 3, 3)
    np.testing.assert_array_equal(dr.pose_means, dr.trajectory)
    assert np.all(np.diff(dr.pose_covariances[:, 0, 0]) > 0)  # dead reckoning only grows
    assert set(dr.landmarks) == d.landmark_ids()


def test_smoother_like_estimators_get_no_nees() -> None:
    class Smoother(DeadReckoning):
        cheap_pose_covariance = False

        def pose(self):
            raise AssertionError("pose() must not be called on an expensive estimator")

    bench = run_estimators(simulated(n_steps=10), [("s", Smoother)], progress=False)
    (s,) = bench.results
    assert s.ok and s.pose_covariances is None
    assert evaluate(s, bench.reference).nees is None
    assert covariance_every(object()) == 0


def test_batch_among_the_estimators_is_the_reference_and_runs_once(monkeypatch) -> None:
    monkeypatch.setattr(Counting, "made", 0)
    monkeypatch.setattr(estimators.registry, "create_under", lambda name, robust: pytest.fail("batch must not run twice"))
    d = simulated(truth=False)
    bench = run_estimators(d, [("dr", DeadReckoning), ("batch", Counting)], progress=False)
    assert Counting.made == 1
    assert bench.reference.source == "batch optimum" and not bench.reference.is_truth
    np.testing.assert_array_equal(bench.reference.trajectory, bench.results[1].trajectory)
    assert evaluate(bench.results[1], bench.reference).rmse == 0.0
    assert evaluate(bench.results[0], bench.reference).nees is None  # never against an estimate


def test_batch_runs_once_on_its_own_when_not_asked_for(monkeypatch) -> None:
    made = []
    monkeypatch.setattr(estimators.registry, "create_under", lambda name, robust: made.append(name) or DeadReckoning())
    bench = run_estimators(simulated(truth=False), [("fail", FailsAtStep3)], progress=False)
    assert made == ["batch"]
    assert [r.name for r in bench.results] == ["fail"]
    assert bench.reference.source == "batch optimum"


def test_a_failed_batch_leaves_no_reference(monkeypatch) -> None:
    bench = run_estimators(simulated(truth=False), [("dr", DeadReckoning), ("batch", FailsAtStep3)], progress=False)
    assert bench.reference is None and "batch optimum failed (step 3: RuntimeError: boom)" in bench.reference_note
    m = evaluate(bench.results[0], None)
    assert m.rmse is None and m.landmark_rmse is None and m.seconds is not None


def test_a_given_reference_wins_over_truth() -> None:
    d = simulated(n_steps=5)
    ref = Reference("mine", np.zeros((6, 3)), None, False)
    bench = run_estimators(d, [("dr", DeadReckoning)], reference=ref, progress=False)
    assert bench.reference is ref


def test_names_must_be_unique() -> None:
    with pytest.raises(ValueError, match="unique"):
        run_estimators(simulated(n_steps=2), [("a", DeadReckoning), ("a", DeadReckoning)], progress=False)


def _plain(drawn: str) -> str:
    """What a bar drew, without its terminal control sequences (colours, cursor)."""
    return re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", drawn)


def test_forced_progress_draws_on_stderr(capsys) -> None:
    run_one("dr", DeadReckoning, simulated(n_steps=20), progress="always")
    err = _plain(capsys.readouterr().err)
    assert err.startswith("dr ") and "20/20" in err and err.endswith("\n")


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_silent_off_a_terminal_unless_forced() -> None:
    quiet, off, forced = io.StringIO(), FakeTTY(), io.StringIO()
    for stream, mode in ((quiet, "auto"), (off, "never"), (forced, "always")):
        with Progress(3, "x", mode=mode, stream=stream, delay=0.0) as bar:
            for _ in range(3):
                bar.advance()
    assert quiet.getvalue() == "" and off.getvalue() == ""
    assert "3/3" in _plain(forced.getvalue())


def test_progress_waits_then_throttles() -> None:
    clock, tty = FakeClock(), FakeTTY()
    bar = Progress(100, "run", stream=tty, delay=0.5, interval=0.1, clock=clock)
    for _ in range(40):  # 0.4 s, within the delay: nothing
        clock.now += 0.01
        bar.advance()
    assert tty.getvalue() == ""
    for _ in range(60):  # 0.6 s more in 0.01 s steps: about one drawing per 0.1 s after 0.5 s
        clock.now += 0.01
        bar.advance()
    draws = _plain(tty.getvalue()).count("/100")
    assert 4 <= draws <= 8
    bar.close()
    assert _plain(tty.getvalue()).endswith("100/100 0:00:01\n")


def test_progress_rejects_an_unknown_mode() -> None:
    with pytest.raises(ValueError, match="progress mode"):
        Progress(1, "x", mode="sometimes")
