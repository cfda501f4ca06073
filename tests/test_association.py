"""Data association (issue 14, the first part): nearest neighbour and JCBB on what an estimator
predicts and what a frame detected. JCBB is held to a brute-force search of every one-to-one
pairing on small random problems; the incremental joint distance to one computed from scratch;
both associators to the case that tells them apart (an error of the pose shifts every
prediction by more than the landmarks' spacing)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from associators import Association, Detected, Predicted, jcbb, nearest_neighbour
from associators.gates import Joint, gate, individual, joint_nis
from associators.problem import NONE


def random_problem(rng: np.random.Generator, m: int, n: int, spread: float = 1.0, coherent: bool = False
                   ) -> tuple[Predicted, Detected]:
    """m landmarks' predictions with a random joint covariance (a common shift plus a random
    correlated part; `coherent`: almost only the common shift, so that pairs each inside their
    gate are often jointly incompatible), n detections: some of them landmarks seen under that
    covariance, the rest clutter near them."""
    z = rng.uniform(0.0, 3.0, (m, 2))
    a = rng.normal(0.0, (0.01 if coherent else 0.15) * spread, (2 * m, 2 * m))
    shift = np.kron(np.ones((m, m)), np.diag(rng.uniform(0.01, 0.1, 2) * spread * (10 if coherent else 1)))
    cov = a @ a.T + shift + 1e-3 * np.eye(2 * m)
    seen = rng.permutation(m)[: min(n, m)]
    if coherent:  # each off by the common shift's own size, but not by the same: jointly unlikely
        true = z[seen] + rng.normal(0.0, 1.0, (len(seen), 2)) * np.sqrt(np.diag(shift)[:2])
    else:
        true = z[seen] + rng.multivariate_normal(np.zeros(2 * m), cov).reshape(m, 2)[seen]
    clutter = z[rng.integers(0, m, n - len(seen))] + rng.normal(0.0, 0.5, (n - len(seen), 2))
    det_cov = np.stack([np.diag(rng.uniform(0.005, 0.05, 2)) for _ in range(n)]) if n else np.zeros((0, 2, 2))
    points = np.concatenate([true, clutter])[rng.permutation(n)] if n else np.zeros((0, 2))
    return Predicted(rng.choice(100, m, replace=False), z, cov), Detected(points, det_cov)


def brute_force(predicted: Predicted, detected: Detected, probability: float = 0.999) -> tuple[int, float, tuple]:
    """The most pairs, then the smallest joint distance, over every one-to-one pairing whose
    pairs are each individually compatible and jointly compatible together."""
    n, m = len(detected.z), len(predicted.ids)
    d2 = individual(predicted, detected)
    best = (0, 0.0, tuple([NONE] * n))
    for choice in itertools.product([None, *range(m)], repeat=n):
        chosen = [j for j in choice if j is not None]
        if len(set(chosen)) != len(chosen) or len(chosen) < best[0]:
            continue
        pairs = [(i, j) for i, j in enumerate(choice) if j is not None]
        if any(d2[i, j] > gate(2, probability) for i, j in pairs):
            continue
        nis = joint_nis(predicted, detected, pairs)
        if pairs and nis > gate(2 * len(pairs), probability):
            continue
        if len(pairs) > best[0] or nis < best[1]:
            best = (len(pairs), nis, tuple(NONE if j is None else int(predicted.ids[j]) for j in choice))
    return best


@pytest.mark.parametrize("coherent", [False, True])
@pytest.mark.parametrize("seed", range(80))
def test_jcbb_finds_what_a_search_of_every_pairing_finds(seed, coherent):
    rng = np.random.default_rng(seed)
    predicted, detected = random_problem(rng, m=int(rng.integers(1, 5)), n=int(rng.integers(0, 5)),
                                         spread=float(rng.choice([0.3, 1.0, 3.0])), coherent=coherent)
    pairs, nis, ids = brute_force(predicted, detected)
    found = jcbb(predicted, detected)
    assert (found.paired, found.ids) == (pairs, ids)
    assert found.joint_nis == pytest.approx(nis, rel=1e-9, abs=1e-12)
    assert not found.exhausted


def test_the_joint_distance_grown_a_pair_at_a_time_is_the_one_from_scratch():
    rng = np.random.default_rng(7)
    predicted, detected = random_problem(rng, m=6, n=6)
    joint = Joint(predicted, detected)
    pairs = list(zip(rng.permutation(6)[:5].tolist(), rng.permutation(6)[:5].tolist()))
    for k, (i, j) in enumerate(pairs, start=1):
        joint.push(i, j, joint.extended(i, j))
        assert joint.nis == pytest.approx(joint_nis(predicted, detected, pairs[:k]), rel=1e-10)
    joint.pop()
    assert joint.nis == pytest.approx(joint_nis(predicted, detected, pairs[:4]), rel=1e-10)


def shifted_row(noise: float = 0.01) -> tuple[Predicted, Detected, tuple[int, ...]]:
    """Five landmarks in a row at uneven spacing, predicted from a pose 0.6 m off along the row
    (the predictions' joint covariance says such a common shift is likely); each detection lies
    nearer to its neighbour's prediction than to its own."""
    x = np.array([2.0, 2.9, 4.3, 5.0, 6.6])
    z = np.column_stack([x, np.zeros(5)])
    cov = np.kron(np.ones((5, 5)), np.diag([0.5**2, 0.05**2])) + 0.01**2 * np.eye(10)
    rng = np.random.default_rng(3)
    seen = z + [0.6, 0.0] + rng.normal(0.0, noise, (5, 2))
    ids = (11, 12, 13, 14, 15)
    return Predicted(ids, z, cov), Detected(seen, np.tile(np.eye(2) * noise**2, (5, 1, 1))), ids


def test_jcbb_tells_a_shifted_pose_from_wrong_pairs_where_nearest_neighbour_cannot():
    predicted, detected, truth = shifted_row()
    assert jcbb(predicted, detected).ids == truth
    nearest = nearest_neighbour(predicted, detected)
    assert nearest.ids != truth
    assert sum(a == b for a, b in zip(nearest.ids, truth)) <= 2


def test_pairs_each_inside_its_gate_but_contradicting_each_other_are_not_taken_together():
    """Two predictions that move together (correlation 0.9999): one detection 0.4 m ahead of
    its landmark, the other 0.4 m behind. Each alone is well inside its gate; together they
    contradict the common shift, so JCBB keeps one, and nearest neighbour both."""
    z = np.array([[2.0, 0.0], [3.0, 0.0]])
    common = 0.5**2 * np.array([[1.0, 0.9999], [0.9999, 1.0]])
    cov = np.kron(common, np.diag([1.0, 0.01])) + 1e-6 * np.eye(4)
    detected = Detected(z + [[0.4, 0.0], [-0.4, 0.0]], np.tile(np.eye(2) * 0.01**2, (2, 1, 1)))
    predicted = Predicted([1, 2], z, cov)
    assert nearest_neighbour(predicted, detected).ids == (1, 2)
    found = jcbb(predicted, detected)
    assert found.paired == 1 and found.joint_nis <= gate(2)
    assert joint_nis(predicted, detected, [(0, 0), (1, 1)]) > gate(4)


def test_nearest_neighbour_pairs_each_detection_and_landmark_once_inside_the_gate():
    for seed in range(30):
        predicted, detected = random_problem(np.random.default_rng(seed), m=5, n=6)
        found = nearest_neighbour(predicted, detected)
        paired = [i for i in found.ids if i != NONE]
        assert len(paired) == len(set(paired))
        d2 = individual(predicted, detected)
        position = {int(k): j for j, k in enumerate(predicted.ids)}
        for i, lid in enumerate(found.ids):
            if lid != NONE:
                assert d2[i, position[lid]] <= gate(2)
            else:  # every landmark it could have taken was taken, or is outside its gate
                free = [j for j, k in enumerate(predicted.ids) if int(k) not in paired]
                assert all(d2[i, j] > gate(2) for j in free)


def test_well_separated_landmarks_are_found_by_both():
    z = np.array([[2.0, 0.0], [3.0, 1.0], [4.0, -1.0]])
    predicted = Predicted([5, 6, 7], z, 0.01**2 * np.eye(6))
    detected = Detected(z[[2, 0]] + 0.005, np.tile(np.eye(2) * 0.01**2, (2, 1, 1)))
    for associate in (nearest_neighbour, jcbb):
        assert associate(predicted, detected).ids == (7, 5)


def test_a_search_past_its_budget_says_so_and_still_answers_with_compatible_pairs():
    rng = np.random.default_rng(1)
    z = rng.uniform(0.0, 1.0, (12, 2))  # every detection compatible with every landmark
    predicted = Predicted(np.arange(12), z, np.eye(24) * 1.0)
    detected = Detected(z[rng.permutation(12)] + rng.normal(0, 0.05, (12, 2)), np.tile(np.eye(2), (12, 1, 1)))
    found = jcbb(predicted, detected, budget=50)
    assert found.exhausted and found.explored == 51
    position = {int(k): j for j, k in enumerate(predicted.ids)}
    pairs = [(i, position[k]) for i, k in enumerate(found.ids) if k != NONE]
    assert found.paired > 0
    assert joint_nis(predicted, detected, pairs) == pytest.approx(found.joint_nis)
    assert found.joint_nis <= gate(2 * found.paired)
    assert not jcbb(predicted, detected, budget=10**6).exhausted


def test_nothing_to_pair():
    none = Predicted(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 0)))
    one = Detected([[1.0, 2.0]], [np.eye(2)])
    for associate in (nearest_neighbour, jcbb):
        assert associate(none, one) == Association((NONE,), 0.0, 0 if associate is jcbb else 0)
        empty = associate(Predicted([1], [[1.0, 2.0]], np.eye(2)), Detected(np.zeros((0, 2)), np.zeros((0, 2, 2))))
        assert empty.ids == () and empty.paired == 0


@pytest.mark.parametrize("build, message", [
    (lambda: Predicted([1, 1], np.zeros((2, 2)), np.eye(4)), "Predicted.ids: expected distinct"),
    (lambda: Predicted([1.5], np.zeros((1, 2)), np.eye(2)), "Predicted.ids: expected m integer"),
    (lambda: Predicted([1], np.zeros((2, 2)), np.eye(2)), r"Predicted.z: expected shape 1x2, got \(2, 2\)"),
    (lambda: Predicted([1], np.zeros((1, 2)), -np.eye(2)), "Predicted.cov: not positive definite"),
    (lambda: Predicted([1], [[np.nan, 0.0]], np.eye(2)), "Predicted.z: contains a non-finite"),
    (lambda: Detected([[0.0, 0.0]], np.zeros((2, 2, 2))), r"Detected.cov: expected shape 1x2x2"),
    (lambda: Detected([[0.0, 0.0]], [[[1.0, 2.0], [0.0, 1.0]]]), "Detected.cov: not symmetric"),
    (lambda: jcbb(Predicted([1], [[0.0, 0.0]], np.eye(2)), Detected([[0.0, 0.0]], [np.eye(2)]), budget=0),
     "jcbb: budget must be >= 1"),
])
def test_bad_input_names_the_field(build, message):
    with pytest.raises(ValueError, match=message):
        build()


WORLD = {3: (2.0, -1.5), 8: (4.5, 1.0), 21: (3.0, 1.8), 40: (5.0, -0.5)}


def six_steps(name: str, **params):
    """`name` after six steps among WORLD's four landmarks (each seen at every step, 2 cm noise;
    the heading turns 0.9 rad), and the true pose."""
    import estimators
    from estimators.messages import Observation, Odometry
    from estimators.models import compose, observe_many

    rng = np.random.default_rng(5)
    f = estimators.create(name, **params)
    f.reset(np.zeros(3), np.diag([1e-4, 1e-4, 1e-5]))
    truth = np.zeros(3)
    for step in range(6):
        f.update([Observation(lid, observe_many(truth[None], np.array([xy]))[0] + rng.normal(0, 0.02, 2),
                              np.eye(2) * 0.02**2) for lid, xy in WORLD.items()])
        delta = np.array([0.3, 0.0, 0.15])  # forward noise six times the lateral: a pose
        sd = np.array([0.03, 0.005, 0.005])  # covariance that a wrong frame would turn
        f.predict(Odometry(delta + rng.normal(0.0, sd), np.diag(sd**2)))
        truth = compose(truth, delta)
    return f, truth


@pytest.mark.parametrize("name", ["ekf", "ekf-fej", "ckf", "srckf"])
def test_a_filter_predicts_its_landmarks_observations_with_their_joint_covariance(name):
    """The filters' `predicted` against the model applied by hand to their own state: the
    observation of each landmark from the pose, and J P J^T with the Jacobians of every
    landmark's observation in pose and landmark; then JCBB on it pairs fresh detections of
    those landmarks with their ids."""
    from estimators.models import observe_jacobians, observe_many

    f, truth = six_steps(name)
    world = {lid: np.array(xy) for lid, xy in WORLD.items()}
    ids = [21, 3, 40]
    z, cov = f.predicted(ids)
    pose, _ = f.pose()
    lms = f.landmarks()
    full = f.covariance()
    index = {lid: f.index[lid] for lid in ids}
    rows = []
    for lid in ids:
        jp, jl = observe_jacobians(pose, lms[lid][0])
        row = np.zeros((2, full.shape[0]))
        row[:, :3], row[:, index[lid]:index[lid] + 2] = jp, jl
        rows.append(row)
    jac = np.vstack(rows)
    expected = observe_many(np.broadcast_to(pose, (3, 3)), np.array([lms[lid][0] for lid in ids]))
    assert np.allclose(z, expected, atol=1e-12)
    if name != "ekf-fej":  # the first-estimates filter linearises elsewhere, by design
        assert np.allclose(cov, jac @ full @ jac.T, rtol=1e-9, atol=1e-15)
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
    detections = observe_many(np.broadcast_to(truth, (3, 3)), np.array([world[lid] for lid in (40, 21, 3)]))
    found = jcbb(Predicted(ids, z, cov), Detected(detections, np.tile(np.eye(2) * 0.02**2, (3, 1, 1))))
    assert found.ids == (40, 21, 3)
    with pytest.raises(KeyError, match=r"landmarks \[99\] are not in the state"):
        f.predicted([99])


@pytest.mark.parametrize("name", ["isam2", "batch", "fixed-lag"])
def test_a_smoother_predicts_as_the_ekf_does_on_the_same_steps(name):
    """iSAM2's `predicted` (its online answer's joint marginal, pending steps included), the
    batch optimum's (its joint marginal) and the fixed-lag window's (its iSAM2's) against the EKF's on the same six steps: the same expectation to a few mm and the same covariance
    to 15 %, cross terms included (a pose block left in GTSAM's tangent frame, or the cross
    terms dropped, differ by far more at a heading of 0.9 rad); and JCBB pairs on it."""
    from estimators.models import observe_many

    ekf, truth = six_steps("ekf")
    smoother, _ = six_steps(name)
    ids = [40, 8, 3]
    z_e, s_e = ekf.predicted(ids)
    z_i, s_i = smoother.predicted(ids)
    assert np.allclose(z_i, z_e, atol=0.005)
    assert np.linalg.norm(s_i - s_e) <= 0.15 * np.linalg.norm(s_e)
    off = ~np.kron(np.eye(3, dtype=bool), np.ones((2, 2), bool))
    assert np.linalg.norm(s_i[off] - s_e[off]) <= 0.15 * np.linalg.norm(s_e[off])
    detections = observe_many(np.broadcast_to(truth, (3, 3)), np.array([WORLD[lid] for lid in (3, 40, 8)]))
    found = jcbb(Predicted(ids, z_i, s_i), Detected(detections, np.tile(np.eye(2) * 0.02**2, (3, 1, 1))))
    assert found.ids == (3, 40, 8)
    with pytest.raises(KeyError, match=r"landmarks \[99\] are not in the graph"):
        smoother.predicted([99])


def test_the_fixed_lag_smoother_predicts_a_landmark_that_left_its_window_from_what_it_left_with():
    """Landmarks 3 and 21 seen at the first step only, 40 and 8 at every step, a window of three
    steps: 3 and 21 leave it. Predicted, a landmark inside is what the window alone says of it;
    one that left is observed from the pose at the estimate it left with, its covariance that of
    the pose and its own, uncorrelated (H_pose P_pose H_pose^T + H_l P_l H_l^T); the order asked
    for is kept."""
    import estimators
    from estimators.messages import Observation, Odometry
    from estimators.models import compose, observe_jacobians, observe_many

    rng = np.random.default_rng(2)
    f = estimators.create("fixed-lag", lag=0.5, step_seconds=0.16)
    f.reset(np.zeros(3), np.diag([1e-4, 1e-4, 1e-5]))
    truth = np.zeros(3)
    for step in range(6):
        seen = (3, 21, 40, 8) if step == 0 else (40, 8)
        f.update([Observation(lid, observe_many(truth[None], np.array([WORLD[lid]]))[0] + rng.normal(0, 0.02, 2),
                              np.eye(2) * 0.02**2) for lid in seen])
        delta = np.array([0.3, 0.0, 0.15])
        f.predict(Odometry(delta + rng.normal(0.0, 0.01, 3), np.eye(3) * 1e-4))
        truth = compose(truth, delta)
    assert set(f._left_landmarks) == {3, 21}
    z, s = f.predicted([40, 3])
    z_in, s_in = f.predicted([40])
    assert np.allclose(z[0], z_in[0]) and np.allclose(s[:2, :2], s_in)
    pose, pose_cov = f.pose()
    mean, cov = f.landmarks()[3]
    jp, jl = observe_jacobians(pose, mean)
    assert np.allclose(z[1], observe_many(pose[None], mean[None])[0], atol=1e-12)
    assert np.allclose(s[2:, 2:], jp @ pose_cov @ jp.T + jl @ cov @ jl.T, rtol=1e-6, atol=1e-12)
    z_swapped, s_swapped = f.predicted([3, 40])
    assert np.allclose(z_swapped, z[::-1]) and np.allclose(s_swapped, s[np.ix_([2, 3, 0, 1], [2, 3, 0, 1])])
    with pytest.raises(KeyError, match=r"landmarks \[99\] are not in the graph"):
        f.predicted([99])
