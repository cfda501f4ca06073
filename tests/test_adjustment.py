"""The adjustment of a data set on its ids (bench.core.adjustment): its optimum is GTSAM's batch
optimum, its redundancies add up, the odometry's variance factor recovers how much wider the
odometry's errors are than stated, and an id given twice to one landmark is found."""

import re

import numpy as np
import pytest

from bench.core.adjustment import AdjustmentError, _Problem, _solve, adjust, indistinct, odometry_factor, restated
from bench.core.dataset import Dataset, Step
from bench.core.runner import run_estimators
from estimators import Observation, Odometry
from estimators.models import compose, observe, wrap_angle
from estimators.robust import NONE

STATED = np.array([0.02, 0.01, 0.004])  # the odometry's stated standard deviations
Z_SD = 0.05


def loop_world(odometry_wider: float, laps: int = 12, seed: int = 3, renamed_after: int | None = None) -> Dataset:
    """Laps of a 6 m square in 0.5 m steps among 8 landmarks; the odometry's errors
    `odometry_wider` times its stated standard deviations, the observations' as stated. With
    `renamed_after`, landmark 5's sightings after that step carry the id 50."""
    rng = np.random.default_rng(seed)
    landmarks = {1: (3, -1.5), 2: (7.5, 3), 3: (3, 7.5), 4: (-1.5, 3), 5: (3, 3), 6: (7.5, -1.5), 7: (-1.5, 7.5),
                 8: (5.0, 1.0)}
    side = [(0.5, 0.0, 0.0)] * 11 + [(0.5, 0.0, np.pi / 2)]
    cov, z_cov = np.diag(STATED**2), np.eye(2) * Z_SD**2
    pose, steps = np.zeros(3), []

    def seen(t: int, p: np.ndarray) -> tuple[Observation, ...]:
        out = []
        for lid, point in landmarks.items():
            z = observe(p, np.asarray(point, float))
            if np.hypot(*z) < 5.0 and abs(np.arctan2(z[1], z[0])) < 1.3:
                named = 50 if renamed_after is not None and lid == 5 and t > renamed_after else lid
                out.append(Observation(named, z + Z_SD * rng.standard_normal(2), z_cov))
        return tuple(out)

    initial = seen(0, pose)
    for t, move in enumerate(side * 4 * laps, start=1):
        pose = compose(pose, np.asarray(move, float))
        measured = np.asarray(move) + odometry_wider * STATED * rng.standard_normal(3)
        steps.append(Step(Odometry(measured, cov), seen(t, pose)))
    return Dataset("loop", tuple(steps), initial_observations=initial)


def test_the_adjustment_is_the_batch_optimum_and_its_redundancy_is_the_degrees_of_freedom_left():
    data = loop_world(1.0, laps=3)
    problem = _Problem(data)
    batch = run_estimators(data, ["batch"], progress=False, robust=NONE).results[0]
    # from dead reckoning, far from the optimum: Gauss-Newton must find GTSAM's optimum itself
    x = np.zeros(problem.size)
    poses = [np.zeros(3)]
    for s in data.steps:
        poses.append(compose(poses[-1], s.odometry.delta))
    x[:3 * problem.n_poses] = np.ravel(poses)
    x[3 * problem.n_poses:] = 1.0
    solved = _solve(problem, x, 1.0)
    error = solved[:3 * problem.n_poses].reshape(-1, 3) - batch.trajectory
    error[:, 2] = wrap_angle(error[:, 2])
    # GTSAM's odometry factor takes the error on the manifold (Logmap), ours in the plane: equal to first order
    assert np.abs(error).max() < 1e-4
    a = adjust(data)
    unknowns = problem.size
    assert a.redundancy_odometry + a.redundancy_observations == pytest.approx(problem.rows - unknowns, abs=1e-6)
    assert 0 < a.redundancy_odometry < 3 * len(data.steps)
    np.testing.assert_allclose(a.landmarks[5], batch.landmark_means()[5], atol=1e-4)
    assert a.landmark_block(1, 2).shape == (4, 4)


@pytest.mark.parametrize("wider", [1.0, 3.0])
def test_the_odometry_factor_finds_how_much_wider_the_odometry_errs_than_stated(wider):
    found = odometry_factor(loop_world(wider))
    assert found.factor == pytest.approx(wider**2, rel=0.3)
    assert found.adjustment.odometry_factor == pytest.approx(1.0, abs=1e-3)
    assert found.adjustment.odometry_scale == found.factor


def test_a_landmark_given_a_second_id_is_found_and_no_other():
    data = loop_world(1.0, laps=4, renamed_after=100)
    pairs = indistinct(data, adjust(data))
    assert [(later, earlier) for later, earlier, *_ in pairs] == [(50, 5)]
    (_, _, distance, d2), = pairs
    assert distance < 0.1 and d2 < 13.8
    # seen in one frame, or told apart: never paired, however far apart they may be
    plain = loop_world(1.0, laps=4)
    assert indistinct(plain, adjust(plain), within=np.inf) == []


def test_restated_scales_the_odometry_and_renames_the_ids_it_is_given():
    data = loop_world(1.0, laps=1, renamed_after=20)
    again = restated(data, 4.0, {50: 5}, name="loop restated")
    assert again.name == "loop restated" and len(again.steps) == len(data.steps)
    for a, b in zip(data.steps, again.steps):
        np.testing.assert_array_equal(b.odometry.cov, 4.0 * a.odometry.cov)
        np.testing.assert_array_equal(b.odometry.delta, a.odometry.delta)
        assert [o.landmark for o in b.observations] == [5 if o.landmark == 50 else o.landmark for o in a.observations]
        for o, p in zip(a.observations, b.observations):
            np.testing.assert_array_equal(o.xy, p.xy)
    assert 50 in data.landmark_ids() and 50 not in again.landmark_ids()


def test_clutter_has_no_place_in_an_adjustment_on_the_ids():
    data = loop_world(1.0, laps=1)
    cluttered = data.with_observations(lambda obs: [*obs, Observation(-1, (1.0, 1.0), np.eye(2))])
    with pytest.raises(AdjustmentError, match="loop: clutter"):
        adjust(cluttered)


def g2d_text(data: Dataset, offset: int = 10_000) -> str:
    """`data` in gtsam's ODOMETRY / LANDMARK lines (landmark ids moved past the pose ids)."""
    def numbers(*values) -> str:
        return " ".join(repr(float(v)) for v in values)

    lines = []
    for t, step in enumerate(data.steps, start=1):
        d, c = step.odometry.delta, step.odometry.cov
        lines.append(f"ODOMETRY {t - 1} {t} {numbers(*d, c[0, 0], c[0, 1], c[0, 2], c[1, 1], c[1, 2], c[2, 2])}")
        lines += [f"LANDMARK {t} {o.landmark + offset} {numbers(*o.xy, o.cov[0, 0], o.cov[0, 1], o.cov[1, 1])}"
                  for o in step.observations]
    return "\n".join(lines) + "\n"


def test_the_run_command_restates_a_data_set_and_says_what_it_changed(tmp_path, capsys):
    from bench.cli.main import main

    path = tmp_path / "loop.txt"
    path.write_text(g2d_text(loop_world(3.0, laps=6, renamed_after=100)))
    assert main(["run", "--dataset", f"g2d:{path}", "--restate", "--estimator", "ekf", "--no-rerun",
                 "--progress", "never", "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    factor = float(re.search(r"odometry covariance x ([0-9.]+) \(its variance factor", err).group(1))
    assert 9 * 0.6 < factor < 9 / 0.6  # the odometry errs 3 times its stated sd
    assert re.search(r"ids naming one landmark twice .*: 10050 is 10005 \(0\.[0-9]+ m apart", err)
    assert "loop-restated" in (tmp_path / "out" / "table.md").read_text()
