"""The association stage (issue 14) on a simulated loop with clutter: the EKF fed through JCBB
and through nearest neighbour instead of the given ids, scored against the truth; the
tentative-landmark rule (clutter seen once never becomes map; clutter seen again at one place
does, and is counted as made from clutter); the score's arithmetic by hand."""

from __future__ import annotations

import numpy as np
import pytest

import estimators
from bench.core.association import Associated, Associating, Scoring
from estimators.messages import Observation, Odometry
from estimators.models import compose, observe_many


def loop(seed: int, steps: int = 160, clutter: float = 1.0, odometry_sd=(0.02, 0.02, 0.01)):
    """A robot driving a circle of radius 3 m among 40 landmarks at least 0.6 m apart: per step the true odometry
    delta, a noisy one, and the frame's detections (robot frame, 0.03 m noise, within 4 m)
    with their true ids, plus clutter (Poisson, `clutter` a frame) scattered within reach."""
    rng = np.random.default_rng(seed)
    world = np.zeros((0, 2))
    while len(world) < 40:  # at least 0.6 m apart, as the building's circles are
        p = rng.uniform(-5.0, 5.0, 2)
        if not len(world) or np.min(np.hypot(*(world - p).T)) >= 0.6:
            world = np.vstack([world, p])
    delta = np.array([2 * np.pi * 3.0 / steps, 0.0, 2 * np.pi / steps])
    pose = np.array([3.0, 0.0, np.pi / 2])
    frames = []
    for _ in range(steps):
        local = observe_many(np.broadcast_to(pose, (40, 3)), world)
        seen = np.flatnonzero((np.hypot(*local.T) < 4.0) & (local[:, 0] > 0.2))
        xy = local[seen] + rng.normal(0.0, 0.03, (len(seen), 2))
        k = rng.poisson(clutter)
        junk = rng.uniform([0.2, -3.0], [4.0, 3.0], (k, 2))
        order = rng.permutation(len(seen) + k)
        frames.append((np.concatenate([xy, junk])[order], np.concatenate([seen, -np.ones(k, int)])[order]))
        noisy = delta + rng.normal(0.0, odometry_sd)
        frames[-1] += (noisy, pose.copy())
        pose = compose(pose, delta)
    return world, frames, np.diag(np.square(odometry_sd))


def drive(frames, odometry_cov, associate=None, estimator="ekf"):
    """`estimator` over the frames, fed through the stage, or (associate None) the given ids,
    each landmark from its third sighting on, as the stage's tentative rule starts it; its final
    trajectory's RMSE against the truth, and the stage (None with given ids)."""
    f = estimators.create(estimator)
    f.reset(np.array([3.0, 0.0, np.pi / 2]), np.diag([1e-6, 1e-6, 1e-7]))
    stage = None if associate is None else Associating(f, associate)
    cov = np.eye(2) * 0.03**2
    seen = np.zeros(40, int)
    for xy, ids, noisy, _ in frames:
        if stage is None:
            seen[ids[ids >= 0]] += 1
            obs = [Observation(int(i), p, cov) for p, i in zip(xy, ids) if i >= 0 and seen[i] >= 3]
        else:
            obs = stage.observations(xy, np.tile(cov, (len(xy), 1, 1)), ids)
        f.update(obs)
        f.predict(Odometry(noisy, odometry_cov))
    truth = np.array([pose for *_, pose in frames])
    rmse = float(np.sqrt(np.mean(np.sum((f.trajectory()[:-1, :2] - truth[:, :2]) ** 2, axis=1))))
    return rmse, stage


@pytest.mark.parametrize("associate", ["jcbb", "nn"])
def test_the_ekf_through_the_stage_maps_the_loop_as_the_given_ids_do(associate):
    _, frames, odometry_cov = loop(seed=4, clutter=0.0)
    given, _ = drive(frames, odometry_cov)
    rmse, stage = drive(frames, odometry_cov, associate)
    score = stage.score
    sightings = np.bincount(np.concatenate([ids[ids >= 0] for _, ids, *_ in frames]), minlength=40)
    assert score.precision >= 0.995 and score.recall >= 0.99
    assert sorted(score.identities().values()) == np.flatnonzero(sightings >= 3).tolist()  # each once
    assert score.duplicated == 0 and score.merged == 0
    links = score.links()  # the pairs as a recording draws them: by frame, right ones flagged
    assert len(links) == score.paired and links[:, 5].sum() == score.correct and np.all(np.diff(links[:, 0]) >= 0)
    assert np.median(np.hypot(*(links[:, 1:3] - links[:, 3:5]).T)) < 0.1  # a detection lies near its landmark
    assert rmse <= 1.05 * given


def test_isam2_through_the_stage_maps_the_loop_as_the_given_ids_do():
    """The same loop with iSAM2: its online answer predicted (pending steps included) every frame."""
    _, frames, odometry_cov = loop(seed=4, clutter=0.0, steps=100)
    given, _ = drive(frames, odometry_cov, estimator="isam2")
    rmse, stage = drive(frames, odometry_cov, "jcbb", estimator="isam2")
    assert stage.score.precision >= 0.995 and stage.score.recall >= 0.99 and stage.score.merged == 0
    assert rmse <= 1.05 * given


@pytest.mark.parametrize("associate", ["jcbb", "nn"])
def test_clutter_costs_some_pairs_but_hardly_becomes_map(associate):
    """A clutter detection a frame, anywhere in view: those that fall inside a landmark's gate
    are paired with it (about one in eight here); three falling near one place within ten frames
    would become a landmark, which this clutter hardly ever does."""
    _, frames, odometry_cov = loop(seed=4, clutter=1.0)
    given, _ = drive(frames, odometry_cov)
    rmse, stage = drive(frames, odometry_cov, associate)
    score = stage.score
    assert score.precision >= 0.95 and score.recall >= 0.99
    clutter = sum(int((ids < 0).sum()) for _, ids, *_ in frames)
    assert score.from_clutter <= 0.01 * clutter and score.duplicated <= 2
    assert rmse <= 1.25 * given


def test_jcbb_keeps_its_pairs_right_where_a_drifting_pose_misleads_nearest_neighbour():
    """Dense landmarks, odometry ten times worse: the predictions drift by more than the
    landmarks' spacing between two sightings, and only joint compatibility keeps the pairs."""
    _, frames, odometry_cov = loop(seed=9, clutter=0.5, odometry_sd=(0.08, 0.08, 0.04))
    _, jc = drive(frames, odometry_cov, "jcbb")
    _, nn = drive(frames, odometry_cov, "nn")
    assert jc.score.precision >= 0.99 and jc.score.recall >= 0.99 and jc.score.merged == 0
    assert 1 - nn.score.precision > 20 * (1 - jc.score.precision) and nn.score.merged > 0


class _Still:
    """An estimator standing at the origin that predicts each landmark where it first saw it."""

    def __init__(self):
        self.known: dict[int, np.ndarray] = {}

    def update(self, observations):
        for o in observations:
            self.known.setdefault(o.landmark, o.xy)

    def pose(self):
        return np.zeros(3), np.eye(3) * 1e-6

    def predicted(self, ids):
        z = np.array([self.known[i] for i in ids]).reshape(-1, 2)
        return z, np.eye(2 * len(ids)) * 1e-4

    def landmarks(self):
        return {i: (xy, np.eye(2) * 1e-4) for i, xy in self.known.items()}


def test_clutter_seen_once_never_becomes_map_and_clutter_seen_again_does():
    est = _Still()
    stage = Associating(est, "jcbb", confirm=3)
    cov = np.tile(np.eye(2) * 0.01**2, (1, 1, 1))
    made = []
    for frame in range(6):  # a fleck at a new place every frame
        made += stage.observations([[1.0 + frame, 0.5]], cov, [-1])
    assert made == [] and stage.score.made == {}
    for frame in range(3):  # a reflection at one place, three frames running
        made += stage.observations([[2.0, -1.0 + 0.01 * frame]], cov, [-1])
        est.update(made)
    assert [o.landmark for o in made] == [0]
    assert stage.score.from_clutter == 1
    again = stage.observations([[2.0, -0.99]], cov, [-1])  # from now on it is paired, not made again
    assert [o.landmark for o in again] == [0] and stage.score.paired == 1


def test_made_at_once_a_landmark_is_fed_from_its_first_sighting_and_is_map_only_once_confirmed():
    est = _Still()
    stage = Associating(est, "jcbb", confirm=3, expire=4, at_once=True)
    cov = np.tile(np.eye(2) * 0.01**2, (1, 1, 1))
    first = stage.observations([[1.0, 0.5]], cov, [-1])  # a fleck, seen once: fed at once, with a new id
    est.update(first)
    assert [o.landmark for o in first] == [0] and stage.score.unconfirmed == {0}
    for _ in range(4):  # not seen again within `expire` frames: abandoned, never predicted again nor map
        stage.observations(np.zeros((0, 2)), np.zeros((0, 2, 2)), [])
    assert 0 not in stage.where and stage.score.summary()["landmarks"] == 0 and stage.score.from_clutter == 0
    fed = []
    for frame in range(3):  # a circle (true id 7), three frames running: map at its third sighting
        out = stage.observations([[2.0, -1.0 + 0.01 * frame]], cov, [7])
        est.update(out)
        fed += out
        assert stage.score.summary()["landmarks"] == (1 if frame == 2 else 0)
    assert [o.landmark for o in fed] == [1, 1, 1]  # every sighting went to the estimator, the first one too
    assert stage.score.unconfirmed == {0} and stage.score.paired == 2
    wrapped = Associated(est, "jcbb", at_once=True)
    wrapped.stage = stage
    assert set(wrapped.landmarks()) == {7}  # the abandoned fleck is no landmark of the map
    at_once = Associating(_Still(), "jcbb", confirm=1, at_once=True)
    assert [o.landmark for o in at_once.observations([[1.0, 0.5]], cov, [-1])] == [0]
    assert at_once.score.unconfirmed == set() and at_once.score.from_clutter == 1  # confirm=1: map at once


def test_the_score_by_hand():
    """Five landmarks, each made by three sightings at frame 2: 0 and 1 both of true landmark 7
    (a duplicate), 2 of clutter, 3 of 9 but paired with 7 three times as well (a merge), 4 made
    from a clutter sighting and two of 5, and paired with 5 after: it stands for 5."""
    made = {0: (2, [7, 7, 7]), 1: (2, [7, 7, 7]), 2: (2, [-1, -1, -1]), 3: (2, [9, 9, 9]), 4: (2, [-1, 5, 5])}
    pairs = [(0, 7), (0, 7), (1, 7), (2, -1), (3, 9), (3, 9), (3, 9), (3, 7), (3, 7), (3, 7), (4, 5), (4, -1)]
    sightings = [(1, 7), (3, 7), (3, 7), (3, 7), (4, 9), (4, 9), (4, 9), (5, 7), (5, 7), (5, 7), (6, 5), (9, 11)]
    s = Scoring(pairs=pairs, sightings=sightings, made=made)
    assert s.identities() == {0: 7, 1: 7, 2: -1, 3: 9, 4: 5}
    assert s.paired == 12 and s.correct == 3 + 3 + 1  # 0 and 1 twice and once, 3 thrice, 4 once
    assert s.findable == 10  # all but the sighting of 7 at frame 1 (before 0 and 1 were made) and of 11 (never made)
    assert (s.precision, s.recall) == (7 / 12, 7 / 10)
    assert (s.from_clutter, s.duplicated, s.merged) == (1, 1, 1)
    assert s.one_to_one == 1 / 5  # 4 only: 0 and 1 share 7, 2 is clutter's, 3 is merged
    stray = [p for p in pairs if p != (3, 7)] + [(3, 7)]
    alone = Scoring(pairs=stray, sightings=sightings, made=made)
    assert alone.merged == 0 and alone.one_to_one == 2 / 5  # 7 once: a stray pair; 3 matches 9 one to one
    assert Scoring().one_to_one is None  # no map


def test_an_unknown_associator_is_named():
    from associators.registry import UnknownAssociatorError

    with pytest.raises(UnknownAssociatorError, match="unknown associator 'hungarian'; known: nn, jcbb"):
        Associating(_Still(), "hungarian")


@pytest.mark.parametrize("name", ["ekf", "isam2"])
def test_a_run_through_the_stage_is_measured_against_the_truth_as_one_on_the_given_ids(name):
    """`Associated` in the benchmark runner: the run's map named after the true landmarks, so
    its RMSE and landmark RMSE come out of the same metrics as the given ids' run."""
    from bench.core.association import Associated
    from bench.core.runner import evaluate, run_one, truth_reference
    from test_runner import simulated

    data = simulated(seed=2, n_steps=80)
    reference = truth_reference(data)
    given = run_one(name, lambda: estimators.create(name), data, progress="never")
    through = run_one(name, lambda: Associated(estimators.create(name), "jcbb"), data, progress="never")
    assert through.ok, through.error
    assert set(through.landmarks) == set(given.landmarks)  # every landmark is seen 3 times or more
    m_given, m_through = evaluate(given, reference), evaluate(through, reference)
    assert m_through.rmse <= 1.1 * m_given.rmse + 0.01
    assert m_through.landmark_rmse <= 1.1 * m_given.landmark_rmse + 0.01


def test_the_runner_tells_the_stage_its_data_set_and_landmarks_are_made_at_once_where_the_score_set_clutter_aside():
    from dataclasses import replace

    from bench.core.association import Associated
    from bench.core.runner import run_one
    from test_runner import simulated

    data = simulated(seed=2, n_steps=40)
    scored = replace(data, meta={"circle score": {"min_score": 0.9, "circles set aside": 0, "clutter set aside": 0}})
    made = []

    def wrapped(**options):
        made.append(Associated(estimators.create("ekf"), "jcbb", **options))
        return made[-1]

    for given, options, at_once in ((data, {}, False), (scored, {}, True), (scored, {"at_once": False}, False),
                                    (replace(data, meta={"circle score": {"min_score": None}}), {}, False)):
        result = run_one("ekf+jcbb", lambda: wrapped(**options), given, progress="never")
        assert result.ok, result.error
        assert made[-1].stage.at_once is at_once and made[-1].stage.frame == len(given.steps) + 1

    class Failing:
        def bind(self, dataset):
            raise RuntimeError("no such stream")

    failed = run_one("failing", Failing, data, progress="never")
    assert not failed.ok and failed.error.startswith("bind(): ") and "no such stream" in failed.error


def test_the_score_counts_the_associators_time_and_its_frames_out_of_budget():
    import functools

    from associators import jcbb

    est = _Still()
    est.known = {k: np.array([1.0 + 0.1 * k, 0.0]) for k in range(8)}  # eight landmarks, all in every gate
    stage = Associating(est, functools.partial(jcbb, budget=3))
    stage.where = {k: v for k, v in est.known.items()}
    cov = np.tile(np.eye(2) * 0.5, (8, 1, 1))
    stage.observations(np.array(list(est.known.values())), cov, list(range(8)))
    stage.observations(np.zeros((0, 2)), np.zeros((0, 2, 2)))  # no detections: not timed
    summary = stage.score.summary()
    assert summary["frames"] == 1 and summary["exhausted"] == 1 and summary["median_ms"] > 0
    assert summary["p99_ms"] == pytest.approx(summary["median_ms"])


class _Asked(_Still):
    """`_Still`, noting which landmarks it is asked to predict."""

    def __init__(self):
        super().__init__()
        self.asked: list[list[int]] = []

    def predicted(self, ids):
        self.asked.append(list(ids))
        return super().predicted(ids)


def test_only_the_landmarks_within_the_reach_the_detections_have_shown_are_predicted():
    """Detections so far reach 4 m and 0.5 rad: a landmark 4.8 m ahead (inside the range margin)
    is asked for, one 6 m ahead, one behind and one 1 m to the side at 90 degrees are not."""
    est = _Asked()
    stage = Associating(est, "jcbb")
    cov = np.tile(np.eye(2) * 0.01**2, (2, 1, 1))
    stage.observations(np.array([[4.0, 0.0], [2.0, 2.0 * np.tan(0.5)]]), cov, [-1, -1])
    places = {0: [4.8, 0.0], 1: [6.0, 0.0], 2: [-2.0, 0.0], 3: [0.0, 1.0], 4: [3.0, 3.0 * np.tan(0.6)]}
    est.known = {k: np.array(v) for k, v in places.items()}
    stage.where = {k: np.array(v) for k, v in places.items()}
    stage.observations(np.array([[1.0, 0.0]]), cov[:1], [-1])
    assert sorted(est.asked[-1]) == [0, 4]  # 4 at 0.6 rad lies inside the 0.2 rad margin of 0.5
    stage.observations(np.array([[0.15, 1.2]]), cov[:1], [-1])  # a detection at 83 degrees widens the view,
    assert sorted(est.asked[-1]) == [0, 3, 4]  # in its own frame: the landmark at 90 degrees is asked for
    assert 6.0 > stage.seen_range + 1.0 and 2 not in est.asked[-1]  # never the one behind, nor the far one


@pytest.mark.parametrize("options, made, paired", [
    (dict(at_once=True), [0, 1], 1),  # not yet map: the second look pairs it
    (dict(at_once=True, second_look=False), [1], 0),  # ambiguous: neither paired nor new
    (dict(at_once=True, new_gate=None), [1, 2], 0),  # no wide gate: a new landmark
    (dict(at_once=True, confirm=1), [1], 0),  # map from its first sighting: ambiguous
    (dict(at_once=False, confirm=1), [1], 0),  # made by the tentative rule, map: ambiguous
], ids=["not yet map", "no second look", "no wide gate", "map at once", "tentative rule"])
def test_a_detection_inside_the_wide_gate_of_one_landmark_not_yet_map_is_paired_with_it_at_a_second_look(
        options, made, paired):
    """A landmark at (2, 0) predicted to 1 cm; a detection 20 cm beside it fails the pairing gate
    (a squared distance of 200) but lies inside its wide gate (new_gate 1000). One 1 m away is
    new in every case."""
    cov = np.eye(2)[None] * 0.01**2
    est = _Still()
    stage = Associating(est, "jcbb", **{"confirm": 3, "new_gate": 1000.0, **options})
    first = stage.observations(np.array([[2.0, 0.0]]), cov, [7])
    est.update(first)
    beside = stage.observations(np.array([[2.2, 0.0], [2.0, 1.0]]), np.tile(cov, (2, 1, 1)), [7, 8])
    assert [o.landmark for o in first] == [0] and [o.landmark for o in beside] == made
    assert stage.score.paired == paired and stage.score.precision == (1.0 if paired else None)


@pytest.mark.parametrize("landmarks, detections", [
    ([[2.0, 0.0], [2.0, 0.4]], [[2.0, 0.2]]),  # inside two landmarks' wide gates
    ([[2.0, 0.0]], [[2.2, 0.0], [1.8, 0.0]]),  # two detections inside one landmark's
    ([[2.0, 0.0]], [[2.0, 0.0], [2.2, 0.0]]),  # the landmark is paired already (with the first)
], ids=["two landmarks", "two detections", "landmark taken"])
def test_the_second_look_pairs_nothing_it_has_a_doubt_about(landmarks, detections):
    """Landmarks made at once, not yet map, predicted to 1 cm; detections 20 cm from them (a
    squared distance of 200, inside the wide gate of 1000): where the wide gate leaves a choice,
    the detections left unpaired are neither paired nor new."""
    cov = np.eye(2)[None] * 0.01**2
    est = _Still()
    stage = Associating(est, "jcbb", confirm=3, new_gate=1000.0, at_once=True)
    est.update(stage.observations(np.array(landmarks), np.tile(cov, (len(landmarks), 1, 1)), list(range(len(landmarks)))))
    fed = stage.observations(np.array(detections), np.tile(cov, (len(detections), 1, 1)), [-1] * len(detections))
    exact = [o for o in fed if np.allclose(o.xy, landmarks[0])]
    assert [o.landmark for o in fed] == [0] * len(exact)  # only the exact one, paired by JCBB itself
    assert stage.next_id == len(landmarks)  # nothing new


def test_synthetic_clutter_is_a_share_of_the_detections_within_their_reach_and_seeded():
    from test_runner import simulated

    from bench.core.association import with_clutter

    data = simulated(seed=2, n_steps=120)
    plain = [o for s in data.steps for o in s.observations]
    xy = np.array([o.xy for o in plain])
    cluttered = with_clutter(data, 0.3)
    mixed = [o for s in cluttered.steps for o in s.observations]
    junk = np.array([o.xy for o in mixed if o.landmark == -1])
    assert [o for o in mixed if o.landmark != -1] == plain  # every detection kept, in its order
    expected = 0.3 * len(plain)
    assert abs(len(junk) - expected) < 4 * np.sqrt(expected)
    ranges = np.hypot(*junk.T)
    assert ranges.min() >= np.hypot(*xy.T).min() and ranges.max() <= np.hypot(*xy.T).max()
    assert np.abs(np.arctan2(junk[:, 1], junk[:, 0])).max() <= np.abs(np.arctan2(xy[:, 1], xy[:, 0])).max()
    assert "+30% clutter" in cluttered.name and cluttered.stream_hash() == with_clutter(data, 0.3).stream_hash()
    assert with_clutter(data, 0.3, seed=1).stream_hash() != cluttered.stream_hash()
    assert with_clutter(data, 0.0).stream_hash() == data.stream_hash()
    some = next(i for i, s in enumerate(cluttered.steps) if any(o.landmark == -1 for o in s.observations))
    first = [o.landmark for o in cluttered.steps[some].observations]
    assert first[-1] != -1 or first[0] == -1 or len(set(first)) > 2  # mixed in, not only appended
    with pytest.raises(ValueError, match="clutter share must be >= 0"):
        with_clutter(data, -0.1)


def test_without_truth_the_reference_of_a_cluttered_data_set_is_the_batch_optimum_on_its_ids():
    """The batch reference is solved on the identified observations (`Dataset.identified`): the
    same trajectory as on the data set without clutter, where on the clutter it fails (GTSAM takes
    no id -1)."""
    from dataclasses import replace

    from test_runner import simulated

    from bench.core.association import fed_through, with_clutter
    from bench.core.jobs import Built, run_all
    from bench.core.runner import run_estimators

    plain = replace(simulated(seed=2, n_steps=60), truth=None)
    cluttered = with_clutter(plain, 0.3)
    assert cluttered.identified().stream_hash() == plain.stream_hash() and plain.identified() is plain
    inline = run_estimators(cluttered, fed_through(["ekf"], "jcbb", None), progress="never")
    alone = run_estimators(plain, ["ekf"], progress="never")
    (jobs,) = run_all([Built(cluttered)], fed_through(["ekf"], "jcbb", None), workers=1).benchmarks
    for benchmark in (inline, jobs):
        assert benchmark.reference is not None, benchmark.reference_error
        assert np.array_equal(benchmark.reference.trajectory, alone.reference.trajectory)
