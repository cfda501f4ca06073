"""The fixed-lag smoother (issue 13, item 5): it conforms with its window short enough to
marginalise on the suite's small problems; the answer of a pose that has left the window is its
estimate at the last update before it left; the window holds what GTSAM's rule says; a landmark
seen again after it left starts afresh (or, asked, from a prior); a lag longer than the run is
the full optimum, one shorter than a loop cannot close it; a bad lag is one clear error."""

from __future__ import annotations

import json

import gtsam
import numpy as np
import pytest

from bench.cli.main import main
from bench.sim.route import SPEED, STEP
from estimators import Observation, Odometry, create, registry
from estimators.configuration import ConfigurationError
from estimators.factors import landmark_key, pose_key, time_series
from estimators.feeding import feed
from estimators.fixed_lag import BUILDING_STEP_SECONDS, FixedLagSLAM
from estimators.messages import PRIOR_COV
from estimators.testing import check_estimator, run, simulate, square_loop

LAP_STEPS = 80  # the loop world's lap: 40 m in 0.5 m steps, 12.9 s at the building's step period


def loop_world(seed: int, laps: int = 3):
    """Laps of a 10 m square in 0.5 m steps among 20 landmarks beside it, seen within 3 m: each
    landmark leaves the view for most of a lap and comes back on the next one."""
    side = [(0.5, 0.0, 0.0)] * 19 + [(0.5, 0.0, np.pi / 2)]
    marks = {}
    for t in np.arange(0.0, 10.0, 2.0):
        for point in ((t, -1.5), (11.5, t), (10.0 - t, 11.5), (-1.5, 10.0 - t)):
            marks[len(marks)] = point
    return simulate(np.array(side * 4 * laps), marks, max_range=3.0, seed=seed, noise=1.0)


def rmse(trajectory: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((trajectory[:, :2] - truth[:, :2]) ** 2, axis=1))))


@pytest.mark.parametrize("params", [{}, {"lag": 0.5}, {"lag": 0.5, "reobserved": "prior"}],
                         ids=["default 10 s", "0.5 s", "0.5 s, prior"])
def test_conformance(params) -> None:
    check_estimator("fixed-lag", **params)


def test_a_short_window_marginalises_on_the_suites_problems() -> None:
    """So the conformance above exercised the marginalisation: at 0.5 s (3 steps) poses and
    landmarks leave the window on the square loop, and landmarks come back."""
    problem = square_loop(1)
    est = FixedLagSLAM(lag=0.5)
    left, back = set(), set()
    for _ in feed(est, problem.prior_pose, problem.prior_cov, problem.initial_observations, problem.steps):
        back |= {lid for lid in left if landmark_key(lid) in est._stamps}
        left |= set(est._left_landmarks)
    assert len(est._left_poses) > 15 and back
    assert sorted(est.landmarks()) == sorted(problem.landmarks)


def test_a_pose_that_left_keeps_its_last_estimate_in_the_window() -> None:
    """trajectory() of the poses that left is exactly the window's estimate of each at the last
    update it was in the window; the poses inside are the window's current estimate."""
    problem = square_loop(2, seed=2)
    est = FixedLagSLAM(lag=1.0)
    last: dict[int, np.ndarray] = {}
    for _ in feed(est, problem.prior_pose, problem.prior_cov, problem.initial_observations, problem.steps):
        values = est.smoother.calculateEstimate()
        for key in est.smoother.timestamps():
            if chr(gtsam.symbolChr(key)) == "x":
                last[int(gtsam.symbolIndex(key))] = time_series([key], values)[0]
    path = est.trajectory()
    assert len(path) == len(problem.steps) + 1 == len(last)
    np.testing.assert_array_equal(path, np.array([last[k] for k in range(len(path))]))
    covs = est.trajectory_covariances()
    assert covs.shape == (len(path), 3, 3) and np.all(np.linalg.eigvalsh(covs) > 0)


def test_the_window_holds_what_gtsams_rule_says() -> None:
    """After the run, the window holds the poses stamped at most `lag` before the newest and
    the landmarks seen within `lag`, each pose stamped with its step's time."""
    problem = square_loop(2, seed=2)
    lag, dt = 1.0, BUILDING_STEP_SECONDS
    est = run(FixedLagSLAM(lag=lag), problem)
    stamps = est.smoother.timestamps()
    now = len(problem.steps) * dt
    poses = {int(gtsam.symbolIndex(k)): t for k, t in stamps.items() if chr(gtsam.symbolChr(k)) == "x"}
    assert sorted(poses) == [k for k in range(len(problem.steps) + 1) if k * dt >= now - lag]
    assert all(t == k * dt for k, t in poses.items())
    last_seen = {}
    for k, (_, observations) in enumerate(problem.steps, start=1):
        last_seen.update({o.landmark: k for o in observations})
    inside = {int(gtsam.symbolIndex(k)) for k in stamps if chr(gtsam.symbolChr(k)) == "l"}
    assert inside == {lid for lid, k in last_seen.items() if k * dt >= now - lag}


def _seen_leave_seen(reobserved: str) -> tuple[FixedLagSLAM, tuple[np.ndarray, np.ndarray]]:
    """Landmark 5 seen twice, out of sight for 10 steps (the window is 3), seen again: the
    estimator and the landmark as it was while out of sight."""
    cov = np.eye(2) * 0.04
    odometry = Odometry([0.1, 0.0, 0.0], np.diag([1e-4, 1e-4, 1e-5]))
    est = FixedLagSLAM(lag=0.5, reobserved=reobserved)
    est.reset(np.zeros(3), PRIOR_COV)
    est.update([Observation(5, [3.0, 1.0], cov)])
    est.predict(odometry)
    est.update([Observation(5, [2.9, 1.0], cov)])
    for _ in range(10):
        est.predict(odometry)
        est.update([])
    assert 5 in est._left_landmarks  # it has left the window
    away = est.landmarks()[5]
    est.predict(odometry)
    est.update([Observation(5, [1.8, 1.0], cov)])
    return est, away


def test_a_landmark_seen_again_after_it_left_starts_afresh_unless_asked_for_a_prior() -> None:
    """While out of the window a landmark keeps its last estimate; seen again, by default it is a
    new variable (its covariance one sighting's, larger than the two sightings' it left with:
    nothing counted twice), with reobserved="prior" it starts from that estimate (smaller)."""
    fresh, away = _seen_leave_seen("new")
    assert 5 not in fresh._left_landmarks and landmark_key(5) in fresh._stamps
    prior, away_too = _seen_leave_seen("prior")
    np.testing.assert_array_equal(away[0], away_too[0])
    one_sight, with_prior = fresh.landmarks()[5][1], prior.landmarks()[5][1]
    assert np.trace(one_sight) > 1.5 * np.trace(away[1])
    assert np.trace(with_prior) < np.trace(away[1])


def test_a_lag_longer_than_the_run_is_the_full_optimum() -> None:
    """Nothing leaves a window longer than the run: the path is the batch optimum's (to 1 mm;
    measured 1e-4 m) and its RMSE iSAM2's."""
    problem = loop_world(0)
    assert len(problem.steps) * BUILDING_STEP_SECONDS < 60.0
    long = run(create("fixed-lag[lag=60]"), problem).trajectory()
    assert np.abs(long - run(create("batch"), problem).trajectory()).max() < 1e-3
    assert abs(rmse(long, problem.truth) - rmse(run(create("isam2"), problem).trajectory(), problem.truth)) < 1e-3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_lag_closes_loops_only_within_it(seed: int) -> None:
    """A window shorter than a lap (10 s < 12.9 s) cannot close the loop: its RMSE is a tiny
    window's (measured: equal to 0.1 mm) and over 1.5 times the optimum's (measured 2.0-6.9); one
    longer than a lap (15 s) closes it, within 20 % of the optimum (measured -2 to +11 %). With
    reobserved="prior" even a short window takes the loop closures (at the price of counting
    the old sightings twice): better than the fresh start on these seeds."""
    problem = loop_world(seed)
    assert 10.0 < LAP_STEPS * BUILDING_STEP_SECONDS < 15.0
    error = {name: rmse(run(create(name), problem).trajectory(), problem.truth)
             for name in ("batch", "fixed-lag[lag=0.5]", "fixed-lag[lag=10]", "fixed-lag[lag=15]",
                          "fixed-lag[lag=3]", "fixed-lag[lag=3,reobserved=prior]")}
    optimum = error["batch"]
    assert abs(error["fixed-lag[lag=10]"] - error["fixed-lag[lag=0.5]"]) < 1e-3
    assert error["fixed-lag[lag=10]"] > 1.5 * optimum
    assert error["fixed-lag[lag=15]"] < 1.2 * optimum
    assert error["fixed-lag[lag=3,reobserved=prior]"] < error["fixed-lag[lag=3]"]


@pytest.mark.parametrize("lag", [0, -1.0, float("nan"), float("inf")])
def test_a_bad_lag_is_a_clear_error(lag) -> None:
    with pytest.raises(ValueError, match=r"FixedLagSLAM lag: must be a number of seconds > 0 .*got"):
        FixedLagSLAM(lag=lag)


def test_a_bad_configuration_names_the_key(sim_file, tmp_path, capsys) -> None:
    with pytest.raises(ConfigurationError, match=r"'fixed-lag\[lag=0\]'.*FixedLagSLAM lag"):
        registry.configure("fixed-lag[lag=0]")
    with pytest.raises(ConfigurationError, match="reobserved"):
        registry.configure("fixed-lag[reobserved=maybe]")
    code = main(["run", "--dataset", f"dlr:{sim_file}", "--out", str(tmp_path), "--no-rerun",
                 "--estimator", "fixed-lag[lag=-2]"])
    err = capsys.readouterr().err
    assert code == 2 and "FixedLagSLAM lag" in err and "Traceback" not in err


def test_it_runs_from_the_command_line_when_named_and_only_then(sim_file, tmp_path, capsys) -> None:
    """A family of configurations, run when named: not among the defaults, listed as such."""
    assert "fixed-lag" in registry.BUILTINS and "fixed-lag" not in registry.defaults()
    code = main(["run", "--dataset", f"dlr:{sim_file}", "--out", str(tmp_path), "--no-rerun", "--progress", "never",
                 "--estimator", "fixed-lag[lag=1]", "--estimator", "ekf"])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert list(metrics) == ["fixed-lag[lag=1]", "ekf"]
    assert main(["list"]) == 0
    assert "  fixed-lag  (runs when named)  keys: lag, step_seconds, reobserved" in capsys.readouterr().out


def test_its_default_step_is_the_buildings_frame_period() -> None:
    assert BUILDING_STEP_SECONDS == STEP / SPEED and FixedLagSLAM().step_seconds == STEP / SPEED


def test_poses_are_keyed_as_isams() -> None:
    """The same keys, factors and policy as iSAM2: one GraphBuilder."""
    est = run(FixedLagSLAM(lag=60.0), square_loop(1))
    isam = run(create("isam2"), square_loop(1))
    assert est.graph.all_factors.size() == isam.graph.all_factors.size()
    assert est.smoother.calculateEstimate().exists(pose_key(len(square_loop(1).steps)))
