"""The g2o reader and writer (`bench.data.g2o`): gtsam's two g2o graphs, files GTSAM wrote read
as GTSAM reads them, files we write read back by us and by GTSAM's readG2o."""

from __future__ import annotations

from pathlib import Path

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import L

from bench.core.dataset import Dataset, Step
from bench.data import GTSAM_GRAPHS, load
from bench.data.g2o import read_g2o, write_g2o
from bench.data.victoria import gtsam_data
from estimators import Observation, Odometry
from estimators.factors import odometry_factor, pose_array, pose_cov_to_gtsam
from estimators.models import compose, inverse_observe


def spd(rng: np.random.Generator, size: int, scale: float) -> np.ndarray:
    """A random symmetric positive definite matrix with correlations."""
    a = rng.normal(size=(size, size)) * scale
    return a @ a.T + np.eye(size) * scale**2


def small_dataset(seed: int = 3) -> Dataset:
    """Eight steps with turns and correlated covariances among landmarks 4, 9 and 30, some seen
    before the first step; a prior pose off the origin."""
    rng = np.random.default_rng(seed)
    steps = []
    for k in range(8):
        odometry = Odometry([1.0 + 0.1 * k, rng.normal(0, 0.05), rng.normal(0.3, 0.2)], spd(rng, 3, 0.05))
        seen = tuple(Observation(int(lid), rng.normal(0, 3, 2), spd(rng, 2, 0.1)) for lid in rng.choice([4, 9, 30], 2))
        steps.append(Step(odometry, seen))
    initial = (Observation(9, [2.0, -1.0], spd(rng, 2, 0.1)),)
    return Dataset("small", tuple(steps), prior_pose=np.array([1.0, -2.0, 0.5]), initial_observations=initial)


def assert_same_stream(back: Dataset, original: Dataset) -> None:
    """The same prior pose, odometry and sightings (ids in order, positions to the bit), the
    covariances to a tight tolerance (the file holds their inverses)."""
    np.testing.assert_array_equal(back.prior_pose, original.prior_pose)
    assert len(back.steps) == len(original.steps)
    pairs = [(back.initial_observations, original.initial_observations)]
    for ours, theirs in zip(back.steps, original.steps):
        np.testing.assert_array_equal(ours.odometry.delta, theirs.odometry.delta)
        np.testing.assert_allclose(ours.odometry.cov, theirs.odometry.cov, rtol=1e-12, atol=1e-16)
        pairs.append((ours.observations, theirs.observations))
    for ours, theirs in pairs:
        assert [o.landmark for o in ours] == [o.landmark for o in theirs]
        for a, b in zip(ours, theirs):
            np.testing.assert_array_equal(a.xy, b.xy)
            np.testing.assert_allclose(a.cov, b.cov, rtol=1e-12, atol=1e-16)


def gtsam_between(graph: gtsam.NonlinearFactorGraph) -> list[gtsam.BetweenFactorPose2]:
    return [graph.at(i) for i in range(graph.size()) if isinstance(graph.at(i), gtsam.BetweenFactorPose2)]


def assert_pose(got: np.ndarray, expected: np.ndarray) -> None:
    """Equal to what a GTSAM Pose2 keeps: its heading as a cosine and a sine."""
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def covariance_of(factor) -> np.ndarray:
    r = factor.noiseModel().R()
    return np.linalg.inv(r.T @ r)


@pytest.mark.parametrize("name, sightings, landmarks", [("city-trees-1k", 406, 66), ("victoria-park-1k", 606, 48)])
def test_gtsams_two_graphs_read_as_gtsam_keys_them(name: str, sightings: int, landmarks: int) -> None:
    """999 steps each; a LANDMARK2's landmark id is a landmark's even where a pose has the same
    id (GTSAM keys it Symbol('l', id)); each edge is readG2o's BetweenFactor of that line."""
    data = load(name)
    assert (data.name, len(data.steps), data.n_observations, len(data.landmark_ids())) == (
        name, 999, sightings, landmarks)
    rows = [line.split() for line in gtsam_data(GTSAM_GRAPHS[name]).read_text().splitlines() if line.strip()]
    pose_ids = data.meta["pose_ids"]
    index = {pid: k for k, pid in enumerate(pose_ids)}
    first = next(r for r in rows if r[0] == "LANDMARK2")
    (obs,) = [o for o in data.steps[index[int(first[1])] - 1].observations if o.landmark == int(first[2])][:1]
    np.testing.assert_array_equal(obs.xy, [float(first[3]), float(first[4])])
    np.testing.assert_allclose(obs.cov, np.linalg.inv([[float(first[5]), float(first[6])],
                                                      [float(first[6]), float(first[7])]]), rtol=1e-14)
    if name == "city-trees-1k":
        assert data.landmark_ids() & set(pose_ids)  # the overlap GTSAM's keys allow
    graph, _ = gtsam.readG2o(str(gtsam_data(GTSAM_GRAPHS[name])), False)
    between = gtsam_between(graph)
    assert len(between) == len(data.steps)
    for k, (factor, step) in enumerate(zip(between, data.steps)):
        assert (factor.keys()[0], factor.keys()[1]) == (pose_ids[k], pose_ids[k + 1])
        assert_pose(pose_array(factor.measured()), step.odometry.delta)
        ours = odometry_factor(k + 1, step.odometry)  # the factor iSAM2 and the batch optimum build
        np.testing.assert_allclose(covariance_of(ours), covariance_of(factor), rtol=1e-12, atol=1e-15)


def gtsam_written(tmp_path: Path) -> tuple[Path, gtsam.Values]:
    """A graph built in GTSAM (poses 0..5, landmarks L(100), L(101)), written by gtsam.writeG2o."""
    rng = np.random.default_rng(1)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    pose = gtsam.Pose2(0.5, -1.0, 0.2)
    values.insert(0, pose)
    for k in range(5):
        delta = gtsam.Pose2(1.0, rng.normal(0, 0.1), rng.normal(0.2, 0.1))
        graph.add(gtsam.BetweenFactorPose2(k, k + 1, delta, gtsam.noiseModel.Gaussian.Information(spd(rng, 3, 3.0))))
        pose = pose.compose(delta)
        values.insert(k + 1, pose)
    points = tmp_path / "points.g2o"  # Values.insert from Python makes a Vector; GTSAM's reader makes Point2s
    points.write_text("VERTEX_XY 100 2.5 1.25\nVERTEX_XY 101 -1 3\n")
    values.insert(gtsam.readG2o(str(points), False)[1])
    path = tmp_path / "gtsam.g2o"
    gtsam.writeG2o(graph, values, str(path))
    return path, values


def test_a_file_gtsam_wrote_reads_as_gtsam_reads_it(tmp_path: Path) -> None:
    path, _ = gtsam_written(tmp_path)
    assert "VERTEX_XY 100" in path.read_text()
    graph, values = gtsam.readG2o(str(path), False)
    data = read_g2o(path)
    assert data.meta["pose_ids"] == (0, 1, 2, 3, 4, 5) and data.n_observations == 0
    assert_pose(data.prior_pose, pose_array(values.atPose2(0)))
    for pid, pose in data.meta["vertices"].items():
        assert_pose(pose, pose_array(values.atPose2(pid)))
    assert set(data.meta["landmark_vertices"]) == {100, 101}
    for lid, xy in data.meta["landmark_vertices"].items():
        np.testing.assert_array_equal(xy, values.atPoint2(L(lid)))
    for k, (factor, step) in enumerate(zip(gtsam_between(graph), data.steps, strict=True)):
        assert_pose(pose_array(factor.measured()), step.odometry.delta)
        np.testing.assert_allclose(covariance_of(odometry_factor(k + 1, step.odometry)), covariance_of(factor),
                                   rtol=1e-12)


def test_what_we_write_reads_back_and_gtsam_reads_the_factors_we_expect(tmp_path: Path) -> None:
    original = small_dataset()
    path = tmp_path / "small.g2o"
    write_g2o(original, path)
    back = read_g2o(path)
    assert_same_stream(back, original)
    assert back.landmark_ids() == {4, 9, 30} and [o.landmark for o in back.initial_observations] == [9]
    # poses numbered on from the largest landmark id: one id space
    assert back.meta["pose_ids"] == tuple(range(31, 40))
    graph, values = gtsam.readG2o(str(path), False)
    pose = original.prior_pose
    for k, (factor, step) in enumerate(zip(gtsam_between(graph), original.steps, strict=True)):
        assert (factor.keys()[0], factor.keys()[1]) == (31 + k, 32 + k)
        assert_pose(pose_array(factor.measured()), step.odometry.delta)
        np.testing.assert_allclose(covariance_of(factor), pose_cov_to_gtsam(step.odometry.delta, step.odometry.cov),
                                   rtol=1e-12)
        assert_pose(pose_array(values.atPose2(31 + k)), pose)
        pose = compose(pose, step.odometry.delta)
    # a landmark's initial value: where its first sighting puts it (landmark 9: before the first step)
    np.testing.assert_array_equal(values.atPoint2(L(9)), inverse_observe(original.prior_pose, [2.0, -1.0]))


def write(tmp_path: Path, *lines: str) -> Path:
    path = tmp_path / "bad.g2o"
    path.write_text("\n".join(lines) + "\n")
    return path


EDGE = "EDGE_SE2 0 1 1 0 0 100 0 0 100 0 400"


def test_the_first_vertex_is_the_prior_pose(tmp_path: Path) -> None:
    data = read_g2o(write(tmp_path, "VERTEX_SE2 1 9 9 9", "VERTEX_SE2 0 1.5 -2 0.25", EDGE))
    np.testing.assert_array_equal(data.prior_pose, [1.5, -2.0, 0.25])
