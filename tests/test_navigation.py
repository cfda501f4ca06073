"""Closed-loop navigation: a short tour driven on the EKF's pose, a failing estimator beside it,
unreachable goals, and the command through its parser."""

from __future__ import annotations

import argparse
import json
import math
import os

import numpy as np
import pytest

import estimators
from bench.core.errors import ConfigError
from bench.cli import main as cli
from bench.cli import navigate as navigate_command
from bench.experiments.navigation import (
    GOAL_TOLERANCE,
    SNAP_REACH,
    _free_point,
    collision_counts,
    default_goals,
    navigate_all,
    plan_tour,
)
from bench.recordings.navigation import drive_recording
from bench.frontend.scenario import Scenario
from estimators.robust import DEFAULT
from planners import OccupancyGrid, PlanningError

# 20 m east along the south corridor, then round the south-east corner and 4 m north
SHORT_TOUR = [(50.0, 1.6), (58.4, 6.0)]
FAIL_AT = 7


class BrokenReset:
    """An estimator that cannot even start."""

    def reset(self, pose, cov) -> None:
        raise ValueError("cannot reset")


class FailingEKF:
    """The EKF, but its update raises at step FAIL_AT."""

    def __init__(self) -> None:
        self.inner = estimators.create("ekf")
        self.updates = 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def update(self, observations) -> None:
        if self.updates == FAIL_AT:
            raise RuntimeError("injected failure")
        self.updates += 1
        self.inner.update(observations)


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario(cache_dir=None)


@pytest.fixture(scope="module")
def drive(scenario):
    return navigate_all(["ekf", ("failing", FailingEKF)], scenario, SHORT_TOUR, seed=3)


def test_ekf_reaches_every_goal_without_collision(drive):
    tour, (ekf, _) = drive
    assert ekf.ok, ekf.error
    assert ekf.reached == ekf.goals == 2
    # measured at seeds 0-5: at most 0.32 m (0.31 m here), the EKF's drift over ~30 m plus the
    # tolerance; dead reckoning alone drifts about 1 m (1 sigma of heading times the lever)
    assert np.all(ekf.reach_errors < 0.5)
    assert ekf.collisions == 0 and ekf.collision_episodes == 0
    assert 0.9 < ekf.ratio < 1.15
    assert ekf.steps == len(ekf.true_path) - 1 == len(ekf.estimated_path) - 1
    # the true start, and the last estimate within the tolerance of the last goal
    np.testing.assert_allclose(ekf.true_path[0], tour.start)
    assert math.dist(ekf.estimated_path[-1][:2], tour.goals[-1]) <= GOAL_TOLERANCE


def test_reach_error_is_the_true_distance_when_the_estimate_arrives(drive):
    tour, (ekf, _) = drive
    near = [np.flatnonzero(np.hypot(*(ekf.estimated_path[:, :2] - g).T) <= GOAL_TOLERANCE)
            for g in tour.goals]
    firsts = []
    for idx in near:  # the first arrival after the previous goal's
        after = idx[idx > (firsts[-1] if firsts else 0)]
        firsts.append(int(after[0]))
    expected = [math.dist(ekf.true_path[k][:2], g) for k, g in zip(firsts, tour.goals)]
    np.testing.assert_allclose(ekf.reach_errors, expected)
    assert firsts[-1] == ekf.steps


def test_driven_and_optimal_lengths(drive, scenario):
    tour, (ekf, _) = drive
    steps = np.diff(ekf.true_path[:, :2], axis=0)
    assert ekf.driven == pytest.approx(np.sum(np.hypot(*steps.T)))
    # the optimal tour is at least the straight-line distance through the goals
    points = np.vstack([tour.start[:2], tour.goals])
    assert ekf.optimal >= np.sum(np.hypot(*np.diff(points, axis=0).T)) - 1e-9
    assert ekf.optimal == tour.optimal


def test_a_failing_estimator_gets_an_error_row_naming_the_step(drive):
    _, (ekf, failing) = drive
    assert ekf.ok
    assert not failing.ok
    assert failing.error == f"step {FAIL_AT}: RuntimeError: injected failure"
    assert failing.reached == 0 and len(failing.reach_errors) == 0
    assert failing.steps == FAIL_AT - 1  # the failed step has no estimate
    assert len(failing.true_path) == len(failing.estimated_path) == FAIL_AT


def test_same_seed_same_noise_for_every_estimator(drive):
    _, (ekf, failing) = drive
    # both drive the EKF until the failure: the same seed gives the same steps
    np.testing.assert_array_equal(failing.true_path, ekf.true_path[:FAIL_AT])


@pytest.mark.parametrize("goal, words", [
    ((10.0, 10.0), "goal 1 (10, 10)"),  # inside a room's wall block
    ((100.0, 1.6), "outside the grid"),
])
def test_an_unreachable_goal_is_a_config_error(scenario, goal, words):
    with pytest.raises(ConfigError, match=r"goal 1 .*cannot be reached") as info:
        plan_tour(scenario.building, [goal])
    assert words in str(info.value)


def test_a_goal_in_a_wall_after_a_good_one_is_named(scenario):
    with pytest.raises(ConfigError, match=r"goal 2 \(25, 12\).*from goal 1.*inside an obstacle"):
        plan_tour(scenario.building, [(40.0, 1.6), (25.0, 12.0)])


def test_default_goals_form_a_loop_back_to_the_start(scenario):
    tour = plan_tour(scenario.building)
    np.testing.assert_allclose(tour.goals, default_goals())
    np.testing.assert_allclose(tour.goals[-1], tour.start[:2])
    assert 100.0 < tour.optimal < 150.0


def test_collision_counts_steps_and_episodes():
    occupied = np.zeros((10, 10), bool)
    occupied[:, 5] = True
    walls = OccupancyGrid(occupied, 1.0)
    xs = np.array([1, 5.5, 5.5, 2, 5.2, 7, 5.9])
    poses = np.stack([xs, np.full_like(xs, 3.0), np.zeros_like(xs)], axis=1)
    assert collision_counts(walls, poses) == (4, 3)


def test_max_steps_ends_the_run_short_of_the_goals(scenario):
    _, (r,) = navigate_all(["ekf"], scenario, SHORT_TOUR, max_steps=10)
    assert r.ok and r.steps == 10 and r.reached == 0 and r.goals == 2


def test_an_estimate_off_free_space_is_planned_from_the_nearest_free_cell():
    occupied = np.ones((40, 40), bool)
    occupied[10:30, 10:12] = False  # a free strip x in [1.0, 1.2), y in [1, 3)
    grid = OccupancyGrid(occupied, 0.1)
    np.testing.assert_allclose(_free_point(grid, np.array([1.05, 2.0])), [1.05, 2.0])
    np.testing.assert_allclose(_free_point(grid, np.array([1.6, 2.03])), [1.15, 2.05])
    with pytest.raises(PlanningError, match=rf"\(3\.90, 2\.00\) is more than {SNAP_REACH} m"):
        _free_point(grid, np.array([3.9, 2.0]))


def _args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="vslam-bench navigate")
    navigate_command.configure(parser)
    args = parser.parse_args(argv)
    args.command = "vslam-bench navigate " + " ".join(argv)
    return args


def test_cmd_navigate_writes_the_table_json_and_figure(tmp_path, capsys):
    argv = ["--estimator", "ekf", "--goals", "36,1.6", "--seed", "1", "--out", str(tmp_path)]
    assert navigate_command.run(_args(argv)) == 0
    md = (tmp_path / "navigation.md").read_text()
    assert "vslam-bench navigate --estimator ekf --goals 36,1.6" in md
    assert f"| ekf | {DEFAULT} | 1/1 |" in md
    data = json.loads((tmp_path / "navigation.json").read_text())
    assert data["seed"] == 1 and data["goals"] == [[36.0, 1.6]]
    row = data["results"][0]
    assert row["estimator"] == "ekf" and row["reached"] == 1 and row["error"] is None
    assert (tmp_path / "figures" / "navigation.png").stat().st_size > 0
    assert "| ekf |" in capsys.readouterr().out


def test_main_runs_navigate_as_the_cli_wires_it(tmp_path):
    argv = ["navigate", "--estimator", "ekf", "--goals", "33,1.6", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    md = (tmp_path / "navigation.md").read_text()
    assert "`vslam-bench navigate --estimator ekf --goals 33,1.6 --out " in md
    assert cli.main(["navigate", "--goals", "10,10", "--out", str(tmp_path)]) == 2


def test_cmd_navigate_returns_1_when_an_estimator_fails(tmp_path, monkeypatch):
    monkeypatch.setattr(estimators.registry, "create_under", lambda name, robust, **kw: BrokenReset())
    argv = ["--estimator", "ekf", "--goals", "33,1.6", "--out", str(tmp_path)]
    assert navigate_command.run(_args(argv)) == 1
    row = json.loads((tmp_path / "navigation.json").read_text())["results"][0]
    assert row["error"] == "step 0: ValueError: cannot reset"


def test_default_estimators_leave_out_batch(monkeypatch):
    seen = []

    def fake_navigate_all(names, *a, **kw):
        seen.extend(names)
        raise ConfigError("stop here")

    monkeypatch.setattr(navigate_command, "navigate_all", fake_navigate_all)
    with pytest.raises(ConfigError, match="stop here"):
        navigate_command.run(_args([]))
    assert seen and "batch" not in seen
    seen.clear()
    with pytest.raises(ConfigError):
        navigate_command.run(_args(["--estimator", "batch"]))
    assert seen == ["batch"]


@pytest.mark.parametrize("argv", [["--goals", "1;2"], ["--goals", "nan,1"], ["--max-steps", "0"]])
def test_bad_options_are_rejected_by_the_parser(argv):
    with pytest.raises(SystemExit):
        _args(argv)


def test_unknown_estimator_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown estimator 'nope'"):
        navigate_command.run(_args(["--estimator", "nope"]))


def test_a_recorded_drive_is_the_same_drive_and_its_recording_reads_back(scenario, drive, tmp_path):
    import rerun.chunk as rc

    tour, (plain, _) = drive
    _, (recorded, failed) = navigate_all(["ekf", ("failing", FailingEKF)], scenario, SHORT_TOUR, seed=3,
                                         on_drive=drive_recording)
    np.testing.assert_array_equal(recorded.true_path, plain.true_path)  # keeping frames changes nothing
    np.testing.assert_array_equal(recorded.estimated_path, plain.estimated_path)
    assert recorded.frames == () and len(recorded.plans) >= 1  # frames dropped once recorded
    for result in (recorded, failed):
        (tmp_path / f"navigate-{result.name}.rrd").write_bytes(result.recorded)
    for name in ("ekf", "failing"):
        rrd = tmp_path / f"navigate-{name}.rrd"
        paths = {p.lstrip("/") for p in rc.RrdReader(rrd).store().schema().entity_paths()}
        for entity in ("world/truth", f"world/{name}/path", "plan/grid", "plan/path"):
            assert any(p == entity or p.startswith(entity + "/") for p in paths), (name, entity)
    ekf_paths = {p.lstrip("/") for p in rc.RrdReader(tmp_path / "navigate-ekf.rrd").store().schema().entity_paths()}
    assert {"camera/raw", "camera/filtered", "camera/mask"} <= {p.split("/detections")[0] for p in ekf_paths}


def test_drives_in_parallel_processes_are_the_same_drives(scenario, drive):
    _, serial = drive
    _, parallel = navigate_all(["ekf", ("failing", FailingEKF)], scenario, SHORT_TOUR, seed=3, workers=2)
    assert [r.name for r in parallel] == ["ekf", "failing"]
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a.true_path, b.true_path)
        np.testing.assert_array_equal(a.estimated_path, b.estimated_path)
        assert a.error == b.error and a.reached == b.reached


def test_the_recordings_of_drives_on_a_cluster_elsewhere_are_written_where_the_command_runs(tmp_path, monkeypatch):
    from distributed import Client, LocalCluster

    here, elsewhere = tmp_path / "here", tmp_path / "elsewhere"
    here.mkdir(), elsewhere.mkdir()
    monkeypatch.chdir(here)
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster, Client(cluster) as client:
        client.run(os.chdir, str(elsewhere))  # the workers' disk is not the command's
        argv = ["navigate", "--estimator", "ekf", "--goals", "33,1.6", "--out", "out", "--scheduler",
                cluster.scheduler_address]
        assert cli.main(argv) == 0
    assert (here / "out" / "navigate-ekf.rrd").stat().st_size > 0 and not list(elsewhere.rglob("*.rrd"))
