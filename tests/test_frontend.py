"""The camera front-end: association with its gate, observations from rendered frames against
the true landmark positions, the covariance, the stream's cache and hash, and the Dataset it
becomes."""

from __future__ import annotations

import numpy as np
import pytest

from bench.frontend import pipeline
from bench.sim.camera import DEFAULT_CAMERA as CAM
from bench.core.errors import DataError
from bench.frontend.pipeline import StreamConfig, associate, process_frame
from bench.frontend.stream import build_stream, config_hash, to_dataset
from bench.experiments.frontend_eval import drive, match_pixels, odometry_of
from bench.sim.render import World, demo_world, render
from estimators.models import observe_many
from filters.detection import Detection

WORLD = demo_world(5)


def _world(points) -> World:
    pts = np.array(points, float)
    return World(landmarks=pts, polarity=np.zeros(len(pts), bool), walls=np.zeros((0, 2, 2)),
                 lamps=np.zeros((0, 2)), ids=np.arange(100, 100 + len(pts)))


def test_association_takes_the_nearest_landmark_within_the_gate():
    world = _world([[0.0, 0.0], [1.0, 0.0]])
    ids = associate(np.array([[0.1, 0.0], [0.9, 0.1], [0.5, 0.5], [np.nan, np.nan]]), world)
    assert ids.tolist() == [100, 101, -1, -1]


def test_two_detections_of_one_landmark_leave_the_farther_as_clutter():
    world = _world([[0.0, 0.0]])
    ids = associate(np.array([[0.2, 0.0], [0.05, 0.0]]), world)
    assert ids.tolist() == [-1, 100]


def test_pixel_matching_is_one_to_one_within_the_gate():
    found = np.array([[10.0, 10.0], [10.5, 10.0], [50.0, 50.0]])
    truth = np.array([[10.2, 10.0], [30.0, 30.0]])
    assert match_pixels(found, truth).tolist() == [0, -1, -1]


def test_observations_of_a_rendered_frame_lie_at_the_true_landmarks():
    pose = np.array([4.0, 0.2, 0.1])
    frame = render(WORLD, pose, 0.0, np.random.default_rng(1))
    result = process_frame(frame.image, pose, WORLD, frame.landmark_ids, StreamConfig(use_filter=False))
    assert len(result.observations) >= 5
    truth = {int(i): p for i, p in zip(WORLD.ids,
                                       observe_many(np.broadcast_to(pose, (len(WORLD.ids), 3)),
                                                    WORLD.landmarks))}
    for obs in result.observations:
        err = obs.xy - truth[obs.landmark]
        assert np.linalg.norm(err) < 0.3
        # the covariance reflects the real error: within 4 sigma
        assert err @ np.linalg.solve(obs.cov, err) < 16.0
    ranges = [np.hypot(*o.xy) for o in result.observations]
    spreads = [np.trace(o.cov) for o in result.observations]
    assert spreads[int(np.argmax(ranges))] > spreads[int(np.argmin(ranges))]
    assert result.missed >= 0
    assert len(result.detections) == len(result.ids) == len(result.floor_xy)


def _route(n=4):
    poses = drive(n, seed=3, length=6.0)
    return poses, odometry_of(poses)


def test_the_stream_is_cached_under_its_configuration_hash(tmp_path, capsys):
    poses, odo = _route()
    cfg = StreamConfig(light=0.5, use_filter=False, seed=2)
    first = build_stream(WORLD, poses, odo, cfg, cache_dir=tmp_path)
    err = capsys.readouterr().err
    assert first.config_hash[:16] in err and "built" in err
    assert len(first.observations) == len(poses)
    assert not first.cached and len(list(tmp_path.glob("*.npz"))) == 1
    second = build_stream(WORLD, poses, odo, cfg, cache_dir=tmp_path)
    assert second.cached and "cached" in capsys.readouterr().err
    assert second.config_hash == first.config_hash
    assert np.array_equal(second.counts, first.counts)
    for a, b in zip(first.observations, second.observations):
        assert a == b
    other = build_stream(WORLD, poses, odo, StreamConfig(light=1.0, use_filter=False, seed=2),
                         cache_dir=tmp_path, quiet=True)
    assert other.config_hash != first.config_hash


def test_counts_add_up():
    poses, odo = _route()
    stream = build_stream(WORLD, poses, odo, StreamConfig(use_filter=False), cache_dir=None,
                          quiet=True)
    det, matched, clutter, missed = stream.counts.T
    assert np.array_equal(det, matched + clutter)
    assert np.array_equal(matched, [len(o) for o in stream.observations])
    assert stream.totals()["matched"] == matched.sum() > 0


def test_the_light_filter_runs_in_the_stream_when_asked():
    poses, odo = _route(2)
    stream = build_stream(WORLD, poses, odo, StreamConfig(use_filter=True), cache_dir=None,
                          quiet=True)
    plain = build_stream(WORLD, poses, odo, StreamConfig(use_filter=False), cache_dir=None,
                         quiet=True)
    assert stream.config_hash != plain.config_hash
    assert len(stream.observations) == 2


def test_a_corrupt_cache_file_is_reported_with_its_path(tmp_path):
    poses, odo = _route(2)
    cfg = StreamConfig(use_filter=False)
    digest = config_hash(WORLD, poses, odo, cfg)
    bad = tmp_path / f"{digest[:32]}.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(DataError, match=str(bad)):
        build_stream(WORLD, poses, odo, cfg, cache_dir=tmp_path, quiet=True)


def test_the_stream_becomes_a_dataset_named_by_its_hash():
    poses, odo = _route()
    stream = build_stream(WORLD, poses, odo, StreamConfig(use_filter=False), cache_dir=None,
                          quiet=True)
    data = to_dataset(stream, poses, odo, WORLD, name="corridor")
    assert stream.config_hash[:16] in data.name
    assert len(data.steps) == len(poses) - 1
    assert data.initial_observations == stream.observations[0]
    assert data.steps[0].odometry is odo[0]
    assert np.array_equal(data.truth, poses)
    assert set(data.landmark_ids()) <= set(data.landmarks_truth)


def test_a_route_whose_odometry_does_not_fit_is_refused():
    poses, odo = _route()
    with pytest.raises(DataError, match="odometry"):
        build_stream(WORLD, poses, odo[:-1], cache_dir=None)
    with pytest.raises(DataError, match="shape"):
        build_stream(WORLD, poses[:, :2], odo, cache_dir=None)


def test_observation_covariance_is_positive_definite():
    xy = np.array([[1.0, 0.2], [3.0, -1.0], [5.0, 0.5]])
    cov = pipeline.observation_covariance(xy, CAM)
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_an_ellipse_above_the_horizon_has_no_floor_position():
    above = Detection(centre=np.array([160.0, 2.0]), axes=np.array([3.0, 2.0]), angle=0.0,
                      white=False, quality=1.0, area=18.0, contrast=100.0)
    assert np.isnan(pipeline.floor_positions([above], CAM)).all()
