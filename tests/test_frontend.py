"""The camera front-end: ground-truth association in the image (against a brute-force
projection), the floor centre from the circles' known radius, observations from rendered frames
against the true landmark positions, the covariance, the stream's cache and hash, and the
Dataset it becomes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bench.frontend import pipeline
from bench.sim.camera import DEFAULT_CAMERA as CAM
from bench.core.errors import DataError
from bench.frontend.pipeline import StreamConfig, process_frame
from bench.sim.building import CIRCLE_RADIUS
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


def _detection(uv, axes=(2.0, 1.0), angle=0.0) -> Detection:
    return Detection(centre=np.asarray(uv, float), axes=np.asarray(axes, float), angle=angle, white=False,
                     quality=0.5, area=6.0, contrast=100.0)


def _brute_force_ids(detections, pose, world, visible, radius=CIRCLE_RADIUS):
    """The truth by brute force: project each visible circle's rim (720 points) into the image
    and test whether the detection's centre lies inside that polygon; the nearest in the image
    (floor centre's pixel to the circle centre's pixel) keeps a circle claimed twice."""
    local = observe_many(np.broadcast_to(pose, (len(world.landmarks), 3)), world.landmarks)
    index = {int(i): k for k, i in enumerate(world.ids)}
    ring = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    claims = []
    for i, d in enumerate(detections):
        floor = pipeline.floor_positions([d], CAM, radius)[0]
        px = CAM.project(floor)[0][0] if np.all(np.isfinite(floor)) else d.centre
        for lid in visible:
            centre = local[index[int(lid)]]
            rim = CAM.project(centre + radius * np.column_stack([np.cos(ring), np.sin(ring)]))[0]
            if cv2.pointPolygonTest(rim.astype(np.float32), (float(d.centre[0]), float(d.centre[1])), False) >= 0:
                claims.append((float(np.linalg.norm(px - CAM.project(centre)[0][0])), i, int(lid)))
    ids, taken = [-1] * len(detections), set()
    for _, i, lid in sorted(claims):
        if ids[i] < 0 and lid not in taken:
            ids[i], taken = lid, taken | {lid}
    return ids


@pytest.mark.parametrize("seed", range(6))
def test_association_is_the_image_of_the_circle_as_brute_force_projection_finds_it(seed):
    rng = np.random.default_rng(seed)
    world = demo_world(seed)
    pose = np.array([rng.uniform(2.0, 20.0), rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3)])
    frame = render(world, pose, 0.0, np.random.default_rng(seed))
    visible, px = frame.landmark_ids, frame.landmark_px
    assert len(visible) >= 4
    local = observe_many(np.broadcast_to(pose, (len(world.landmarks), 3)), world.landmarks)
    index = {int(i): k for k, i in enumerate(world.ids)}
    centres, axes, angles = CAM.circle_images(local[[index[int(i)] for i in visible]], CIRCLE_RADIUS)
    detections = []
    for c, ax, ang in zip(centres, axes, angles):  # near each circle's image: inside, at its rim, beyond
        for scale in (0.0, 0.6, 1.1, 2.5):
            offset = scale * ax[0] * np.array([np.cos(ang), np.sin(ang)]) * rng.choice([-1, 1])
            detections.append(_detection(c + offset + rng.normal(0, 0.05, 2), ax, ang))
    detections.append(_detection((5.0, 200.0)))  # nowhere near a circle
    detections = [detections[k] for k in rng.permutation(len(detections))]
    floor = pipeline.floor_positions(detections, CAM)
    ids = pipeline.associate(detections, floor, pose, world, visible, px, CAM)
    assert ids.tolist() == _brute_force_ids(detections, pose, world, visible)
    assert (ids >= 0).sum() >= len(visible) // 2 and (ids < 0).sum() >= len(visible)  # both kinds occur
    assert len(set(ids[ids >= 0].tolist())) == (ids >= 0).sum()  # one detection per circle


def test_two_detections_in_one_circle_leave_the_farther_in_the_image_as_clutter():
    world = _world([[3.0, 0.0]])
    pose = np.zeros(3)
    centre, axes, angle = CAM.circle_images(np.array([[3.0, 0.0]]), CIRCLE_RADIUS)
    px = CAM.project(np.array([[3.0, 0.0]]))[0]
    near, far = _detection(centre[0] + [0.1, 0.0], axes[0]), _detection(centre[0] + [0.6 * axes[0][0], 0.0], axes[0])
    dets = [far, near]
    ids = pipeline.associate(dets, pipeline.floor_positions(dets, CAM), pose, world, np.array([100]), px, CAM)
    assert ids.tolist() == [-1, 100]


def test_a_detection_of_a_circle_out_of_view_is_clutter():
    world = _world([[3.0, 0.0]])
    centre, axes, _ = CAM.circle_images(np.array([[3.0, 0.0]]), CIRCLE_RADIUS)
    det = [_detection(centre[0], axes[0])]
    ids = pipeline.associate(det, pipeline.floor_positions(det, CAM), np.zeros(3), world, np.zeros(0, int),
                             np.zeros((0, 2)), CAM)
    assert ids.tolist() == [-1]


def test_pixel_matching_is_one_to_one_within_the_gate():
    found = np.array([[10.0, 10.0], [10.5, 10.0], [50.0, 50.0]])
    truth = np.array([[10.2, 10.0], [30.0, 30.0]])
    assert match_pixels(found, truth).tolist() == [0, -1, -1]


def test_observations_of_a_rendered_frame_lie_at_the_true_landmarks():
    pose = np.array([4.0, 0.2, 0.1])
    frame = render(WORLD, pose, 0.0, np.random.default_rng(1))
    result = process_frame(frame.image, pose, WORLD, frame.landmark_ids, frame.landmark_px,
                           StreamConfig(use_filter=False))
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


def test_a_corrupt_cache_file_is_reported_with_its_path_and_rebuilt(tmp_path, capsys):
    poses, odo = _route(2)
    cfg = StreamConfig(use_filter=False)
    digest = config_hash(WORLD, poses, odo, cfg)
    bad = tmp_path / f"{digest[:32]}.npz"
    bad.write_bytes(b"not a zip file")
    stream = build_stream(WORLD, poses, odo, cfg, cache_dir=tmp_path, quiet=True)
    err = capsys.readouterr().err
    assert f"{bad}: ValueError: not an .npz archive; removed, it is made again" in err, err
    fresh = build_stream(WORLD, poses, odo, cfg, cache_dir=None, quiet=True)
    assert stream.observations == fresh.observations and bad.read_bytes()[:2] == b"PK"


def test_the_stream_becomes_a_dataset_named_by_its_hash():
    poses, odo = _route()
    stream = build_stream(WORLD, poses, odo, StreamConfig(use_filter=False), cache_dir=None,
                          quiet=True)
    data = to_dataset(stream, poses, np.array([o.delta for o in odo]), odo[0].cov, WORLD, name="corridor")
    assert stream.config_hash[:16] in data.name
    assert len(data.steps) == len(poses) - 1
    assert data.initial_observations == stream.observations[0]
    assert [s.odometry for s in data.steps] == odo
    assert [s.observations for s in data.steps] == list(stream.observations[1:])
    assert np.array_equal(data.truth, poses)
    assert set(data.landmark_ids()) <= set(data.landmarks_truth)


def test_a_route_whose_odometry_does_not_fit_is_refused():
    poses, odo = _route()
    with pytest.raises(DataError, match="odometry"):
        build_stream(WORLD, poses, odo[:-1], cache_dir=None)
    with pytest.raises(DataError, match="shape"):
        build_stream(WORLD, poses[:, :2], odo, cache_dir=None)


def test_observation_covariance_is_positive_definite_and_grows_with_range():
    xy = np.array([[1.5, 0.2], [3.0, -1.0], [6.0, 0.5]])
    centre, axes, angle = CAM.circle_images(xy, CIRCLE_RADIUS)
    dets = [_detection(c, a, g) for c, a, g in zip(centre, axes, angle)]
    cov = pipeline.observation_covariance(dets, pipeline.floor_positions(dets, CAM), CAM)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    assert np.trace(cov[0]) < np.trace(cov[1]) < np.trace(cov[2])


def test_the_floor_centre_from_the_known_radius_is_exact_for_a_true_ellipse():
    rng = np.random.default_rng(4)
    xy = np.column_stack([rng.uniform(1.0, 9.0, 200), rng.uniform(-3.0, 3.0, 200)])
    centre, axes, angle = CAM.circle_images(xy, CIRCLE_RADIUS)
    ok = np.all(np.isfinite(centre), axis=1) & CAM.project(xy)[1]
    dets = [_detection(c, 3.0 * a, g) for c, a, g in zip(centre[ok], axes[ok], angle[ok])]  # axes do not matter
    np.testing.assert_allclose(pipeline.floor_positions(dets, CAM), xy[ok], atol=1e-9)


def test_an_ellipse_above_the_horizon_has_no_floor_position():
    above = Detection(centre=np.array([160.0, 2.0]), axes=np.array([3.0, 2.0]), angle=0.0,
                      white=False, quality=1.0, area=18.0, contrast=100.0)
    assert np.isnan(pipeline.floor_positions([above], CAM)).all()


def test_the_stream_keeps_its_clutter_as_sightings_of_id_minus_one_and_the_given_ids_leave_it_out(tmp_path):
    poses, odo = _route(8)
    cfg = StreamConfig(light=1.5, use_filter=False)
    stream = build_stream(WORLD, poses, odo, cfg, cache_dir=tmp_path, quiet=True)
    for seen, given, (_, matched, clutter, _) in zip(stream.sightings, stream.observations, stream.counts):
        assert tuple(o for o in seen if o.landmark >= 0) == given and len(given) == matched
        assert all(o.landmark == -1 for o in seen if o.landmark < 0) and len(seen) - matched <= clutter
    assert sum(o.landmark < 0 for seen in stream.sightings for o in seen) > 0
    again = build_stream(WORLD, poses, odo, cfg, cache_dir=tmp_path, quiet=True)
    assert again.cached and again.sightings == stream.sightings
    assert stream.features.shape == (sum(map(len, stream.sightings)), len(pipeline.FEATURES))
    np.testing.assert_array_equal(again.features, stream.features)  # the detector's features, kept by the cache
    deltas = np.array([o.delta for o in odo])
    everything = to_dataset(stream, poses, deltas, odo[0].cov, WORLD, name="corridor", clutter=True, min_score=None)
    given = to_dataset(stream, poses, deltas, odo[0].cov, WORLD, name="corridor")
    assert everything.initial_observations == stream.sightings[0]
    assert [s.observations for s in everything.steps] == list(stream.sightings[1:])
    assert -1 in everything.landmark_ids() and -1 not in given.landmark_ids()
    assert everything.name != given.name and "+clutter" in everything.name
    # an association stage is handed what the circle score passes, the unrefined detections beyond
    # its range set aside whatever their score; the meta counts what it set aside
    score = pipeline.CircleScore(unrefined_range=2.0)
    reach = np.exp(stream.features[:, pipeline.FEATURES.index("log range")])
    doubt = (stream.features[:, pipeline.FEATURES.index("not refined")] == 1.0) & (reach > 2.0)
    likely = score.probability(stream.features) >= 0.5
    assert np.sum(likely & doubt) > 0  # the rule has something to set aside
    passed = iter((likely & ~doubt).tolist())
    wanted = [tuple(o for o in seen if next(passed)) for seen in stream.sightings]
    scored = to_dataset(stream, poses, deltas, odo[0].cov, WORLD, name="corridor", clutter=True, min_score=0.5,
                        score=score)
    assert scored.initial_observations == wanted[0] and [s.observations for s in scored.steps] == wanted[1:]
    aside = scored.meta["circle score"]
    assert aside["min_score"] == 0.5 and aside["unrefined_range"] == 2.0
    everyone = [o.landmark >= 0 for seen in stream.sightings for o in seen]
    kept = [o.landmark >= 0 for seen in wanted for o in seen]
    assert (aside["circles set aside"], aside["clutter set aside"]) == (
        sum(everyone) - sum(kept), everyone.count(False) - kept.count(False)) and len(kept) < len(everyone)


def test_a_frames_clutter_sightings_are_its_unidentified_detections_on_the_floor():
    pose = np.array([4.0, 0.2, 0.1])
    frame = render(WORLD, pose, 1.5, np.random.default_rng(1))
    result = process_frame(frame.image, pose, WORLD, frame.landmark_ids, frame.landmark_px,
                           StreamConfig(use_filter=False))
    on_floor = np.all(np.isfinite(result.floor_xy), axis=1)
    assert [o.landmark for o in result.sightings] == result.ids[on_floor].tolist()
    assert np.array_equal([o.xy for o in result.sightings], result.floor_xy[on_floor])
    assert tuple(o for o in result.sightings if o.landmark >= 0) == result.observations
