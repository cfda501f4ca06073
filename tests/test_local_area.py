"""The compressed ("local area") covariance of the EKF and CKF (estimators/local_area.py): the
same results as the dense filter to rounding, on runs whose areas really switch (flushes and
admissions counted so no comparison passes vacuously), an exactly symmetric PSD covariance,
writes into the store honoured, the store's algebra against a dense reference, and the
parameter's validation."""

from __future__ import annotations

import numpy as np
import pytest
from test_ekf import _assert_exactly_symmetric_psd

from estimators import Observation, Odometry, create
from estimators.ckf import CKFSLAM
from estimators.ekf import EKFSLAM
from estimators.feeding import drive
from estimators.gaussian import whiten
from estimators.local_area import LocalCovariance
from estimators.models import compose, observe_many
from estimators.square_buffer import subtract_gram
from estimators.testing import check_estimator

FILTERS = [EKFSLAM, CKFSLAM]


def spread_world(steps=400, landmarks=400, seed=3, half_width=35.0):
    """(prior pose, prior cov, steps) of a long curving drive among landmarks spread far wider
    than the 8 m sensor range, so a small area must move with the robot."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-half_width, half_width, (landmarks, 2))
    moves = np.column_stack([np.full(steps, 0.6), np.zeros(steps), rng.normal(0.03, 0.15, steps)])
    odo_sigma, obs_sigma = np.array([0.02, 0.02, 0.005]), 0.1
    pose, out = np.array([0.0, -15.0, 0.0]), []
    for move in moves:
        pose = compose(pose, move)
        z = observe_many(np.broadcast_to(pose, (landmarks, 3)), points)
        seen = np.flatnonzero((np.hypot(z[:, 0], z[:, 1]) <= 8.0) & (np.abs(np.arctan2(z[:, 1], z[:, 0])) <= 1.3))
        z = z[seen] + obs_sigma * rng.standard_normal((seen.size, 2))
        obs = [Observation(int(i) + 10, zi, obs_sigma**2 * np.eye(2)) for i, zi in zip(seen, z)]
        out.append((Odometry(move + odo_sigma * rng.standard_normal(3), np.diag(odo_sigma**2)), obs))
    return np.array([0.0, -15.0, 0.0]), np.diag([1e-4, 1e-4, 1e-5]), out


def assert_close_cov(got: np.ndarray, want: np.ndarray, what: str = "") -> None:
    """Equal to rounding relative to the matrix's scale."""
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max(), err_msg=what)


def assert_same_map(local, dense) -> None:
    """The two filters' landmarks: the same ids, means to 1e-9 m, covariances to rounding."""
    lms, want = local.landmarks(), dense.landmarks()
    assert lms.keys() == want.keys()
    for lid, (mean, cov) in lms.items():
        np.testing.assert_allclose(mean, want[lid][0], rtol=0, atol=1e-9)
        assert_close_cov(cov, want[lid][1], f"landmark {lid}")


def full_covariance(est) -> np.ndarray:
    return est.covariance()


@pytest.fixture(scope="module")
def world():
    return spread_world()


@pytest.mark.parametrize("cls", FILTERS)
@pytest.mark.parametrize("k", [4, 8])
def test_compressed_equals_dense_where_areas_switch(cls, k, world):
    prior_pose, prior_cov, steps = world
    dense, local = cls(local_landmarks=None), cls(local_landmarks=k)
    dense.reset(prior_pose, prior_cov)
    local.reset(prior_pose, prior_cov)
    for odometry, observations in steps:
        for est in (dense, local):
            est.predict(odometry)
            est.update(observations)
        np.testing.assert_allclose(local.x, dense.x, rtol=0, atol=1e-9)  # reading x needs no flush
        assert_close_cov(local.pose()[1], dense.pose()[1])
    assert local.flushes >= 10 and local._p.admissions >= 4, (local.flushes, local._p.admissions)
    assert dense.flushes == 0 and len(local.index) >= 100
    np.testing.assert_allclose(local.trajectory(), dense.trajectory(), rtol=0, atol=1e-9)
    assert_same_map(local, dense)
    assert_close_cov(full_covariance(local), full_covariance(dense))


def test_victoria_park_compressed_equals_dense():
    from bench.data import load

    data = load("victoria-park")
    out = []
    for k in (None, 8):
        est = data.drive(EKFSLAM(local_landmarks=k))
        out.append((est.trajectory(), est.landmarks(), est.flushes))
    (traj, lms, flushes), (local_traj, local_lms, local_flushes) = out
    assert flushes == 0 and local_flushes >= 10, local_flushes
    # to 1e-11 of their size: the rounding of 6,969 steps on a map some 250 m across
    np.testing.assert_allclose(local_traj, traj, rtol=1e-11, atol=1e-9)
    assert local_lms.keys() == lms.keys() and len(lms) == 151
    for lid, (mean, cov) in local_lms.items():
        np.testing.assert_allclose(mean, lms[lid][0], rtol=1e-11, atol=1e-9)
        assert_close_cov(cov, lms[lid][1], f"landmark {lid}")


@pytest.mark.parametrize("cls", FILTERS)
def test_long_compressed_run_keeps_p_exactly_symmetric_psd(cls):
    prior_pose, prior_cov, steps = spread_world(steps=1000, landmarks=300, seed=5, half_width=30.0)
    est = drive(cls(local_landmarks=6), prior_pose, prior_cov, (), steps)
    assert est.flushes >= 50 and est._p.compressed  # the run ends with an area open
    _assert_exactly_symmetric_psd(full_covariance(est), "after 1000 compressed steps")
    assert not est._p.compressed  # reading P wrote the area back


def test_a_write_through_p_is_honoured():
    prior_pose, prior_cov, steps = spread_world(steps=150)
    head, tail = steps[:100], steps[100:]
    runs = {}
    for name, k, write in (("dense", None, True), ("local", 4, True), ("unwritten", 4, False)):
        est = drive(EKFSLAM(local_landmarks=k), prior_pose, prior_cov, (), head)
        if write:
            est._p.full()[:3, :3] *= 1.5  # the store's own view: a write is honoured
            est._p.full()[3:5, 3:5] *= 2.0
        for odometry, observations in tail:
            est.predict(odometry)
            est.update(observations)
        runs[name] = est
    assert runs["local"].flushes >= 5
    np.testing.assert_allclose(runs["local"].x, runs["dense"].x, rtol=0, atol=1e-9)
    assert_close_cov(runs["local"].covariance(), runs["dense"].covariance())
    assert np.abs(runs["unwritten"].covariance() - runs["dense"].covariance()).max() > 1e-6  # the write mattered


@pytest.mark.parametrize("cls", FILTERS)
def test_conformance_with_a_tiny_area(cls):
    """The suite's scenarios hold a handful of landmarks: one-landmark areas switch there."""
    check_estimator(cls, local_landmarks=1)


# -- the store on its own, against plain dense algebra ----------------------------------------
def test_store_operations_equal_the_dense_algebra():
    """Random predictions, downdates (each preceded by a focus on its active states), new
    landmarks and reads: the compressed store equals a plain dense P and x throughout."""
    rng = np.random.default_rng(12)
    n0 = 3 + 2 * 30
    a = rng.normal(size=(n0, n0))
    p = a @ a.T / n0 + np.eye(n0)
    x = rng.normal(size=n0)
    want_x = x.copy()
    store = LocalCovariance(p, 4, 3)
    for step in range(120):
        n = want_x.shape[0]
        f = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
        p_pp = f @ p[:3, :3] @ f.T + 0.01 * np.eye(3)
        store.transform_pose(f, p_pp)
        p[:3, :3], p[:3, 3:] = p_pp, f @ p[:3, 3:]
        p[3:, :3] = p[:3, 3:].T
        landmarks = np.sort(rng.choice((n - 3) // 2, size=rng.integers(1, 4), replace=False))
        active = np.concatenate([np.arange(3), (3 + 2 * landmarks[:, None] + np.arange(2)).ravel()])
        store.focus(active, want_x)
        h = rng.normal(size=(4, active.size))
        c, w = whiten(h, h @ p[np.ix_(active, active)] @ h.T + 0.1 * np.eye(4), rng.normal(size=4), "S")
        m = p[:, active] @ c
        store.downdate(active, c, w, x)
        want_x += m @ w
        subtract_gram(p, m)
        if step % 10 == 0:  # a new landmark
            g = rng.normal(size=(2, 3))
            p_ll = g @ p[:3, :3] @ g.T + 0.5 * np.eye(2)
            store.append(g, p_ll)
            p = np.block([[p, (g @ p[:3]).T], [g @ p[:3], p_ll]])
            x, want_x = np.r_[x, 0.0, 0.0], np.r_[want_x, 0.0, 0.0]
        np.testing.assert_allclose(x, want_x, rtol=0, atol=1e-10)
        np.testing.assert_allclose(store.block(active), p[np.ix_(active, active)], rtol=0, atol=1e-10)
    assert store.flushes >= 10 and store.admissions >= 10, (store.flushes, store.admissions)
    np.testing.assert_allclose(store.full(), p, rtol=0, atol=1e-10)
    assert np.array_equal(store.full(), store.full().T)


def test_a_read_outside_the_area_writes_it_back_and_is_exact():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(23, 23))
    p = a @ a.T
    store = LocalCovariance(p, 4, 2)
    store.focus(np.arange(5), np.r_[np.zeros(3), 10.0 * rng.normal(size=20)])
    assert store.compressed and store.flushes == 0
    np.testing.assert_array_equal(store.block(np.arange(3)), p[:3, :3])  # inside: no flush
    assert store.compressed
    outside = np.setdiff1d(np.arange(3, 23), store._area)[:2]
    np.testing.assert_allclose(store.block(outside), p[np.ix_(outside, outside)], rtol=0, atol=1e-12)
    assert not store.compressed and store.flushes == 1


# -- the parameter ------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "8"])
@pytest.mark.parametrize("name", ["ekf", "ckf", "srckf"])
def test_local_landmarks_is_validated(name, bad):
    owner = {"ekf": "EKFSLAM", "ckf": "CKFSLAM", "srckf": "SRCKFSLAM"}[name]
    with pytest.raises(ValueError, match=f"{owner} local_landmarks: expected a positive int or None, got {bad!r}"):
        create(name, local_landmarks=bad)

