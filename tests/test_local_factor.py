"""The SRCKF's factor kept around a local area (estimators/local_factor.py): the same results as
the dense SRCKF and the CKF to rounding on runs whose areas really switch (admissions and
shrinks counted, so no comparison passes vacuously), its two invariants after every step, the
store's operations keeping S S^T to rounding, a tiny area through the conformance suite, and the
dense store untouched."""

from __future__ import annotations

import numpy as np
import pytest
from test_local_area import assert_close_cov, assert_same_map, spread_world

from estimators.ckf import CKFSLAM
from estimators.local_area import GROWTH
from estimators.local_factor import LocalFactor
from estimators.srckf import SRCKFSLAM
from estimators.testing import check_estimator


def assert_invariants(store: LocalFactor) -> None:
    s = store.matrix
    assert np.all(s[3:, :3] == 0.0), "I1: the pose columns are zero outside the pose rows"
    assert np.all(s[store.in_area, store.d :] == 0.0), "I2: the area's rows are zero right of d"
    assert store.in_area[:3].all() and store.d <= store.n


@pytest.fixture(scope="module")
def world():
    return spread_world()


@pytest.mark.parametrize("k", [1, 2, 6])
def test_area_equals_dense_and_the_ckf_where_areas_switch(k, world):
    prior_pose, prior_cov, steps = world
    dense, ckf, local = SRCKFSLAM(local_landmarks=None), CKFSLAM(local_landmarks=None), SRCKFSLAM(local_landmarks=k)
    for est in (dense, ckf, local):
        est.reset(prior_pose, prior_cov)
    widths, owing = [], 0
    for step, (odometry, observations) in enumerate(steps):
        for est in (dense, ckf, local):
            est.predict(odometry)
            est.update(observations)
        assert_invariants(local._s)
        widths.append(local._s.d)
        owing += local._s._owed is not None  # the rows outside the area owe an update (`defer`)
        np.testing.assert_allclose(local.x, dense.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(local.x, ckf.x, rtol=0, atol=1e-9)
        assert_close_cov(local.pose()[1], dense.pose()[1])
        if step % 25 == 0 or step == len(steps) - 1:  # every row, over all columns
            want = dense.covariance()
            assert_close_cov(local.covariance(), want, f"step {step}")
            assert_close_cov(ckf.covariance(), want, f"step {step}")
    assert local.shrinks >= 20 and local.admissions >= 10, (local.shrinks, local.admissions)
    assert owing > len(steps) // 4, owing  # the comparisons above ran while rows were owing
    assert dense.shrinks == dense.admissions == 0 and dense._s.d == dense.n
    assert len(local.index) >= 100 and max(widths[100:]) < local.n / 4  # the area stays small
    np.testing.assert_allclose(local.trajectory(), ckf.trajectory(), rtol=0, atol=1e-9)
    assert_same_map(local, dense)


def test_conformance_with_a_tiny_area():
    check_estimator(SRCKFSLAM, local_landmarks=1)


def test_store_operations_keep_the_covariance():
    """Random focuses (admissions and shrinks) and new landmarks on a random factor: S S^T is
    unchanged to rounding (a new landmark only adds zero rows and columns), the focused indices
    end up in the area and both invariants hold throughout."""
    rng = np.random.default_rng(7)
    n, k = 3 + 2 * 40, 3
    s = rng.normal(size=(n, n))
    s[3:, :3] = 0.0
    store = LocalFactor(s, 4, k)
    p = s @ s.T
    for step in range(200):
        n = store.n
        x = rng.normal(scale=10.0, size=n)
        landmarks = rng.choice((n - 3) // 2, size=rng.integers(1, 5), replace=False)
        active = np.concatenate([np.arange(3), np.sort(3 + 2 * landmarks[:, None] + np.arange(2), axis=None)])
        store.focus(active, x)
        assert store.in_area[active].all()
        assert store.d <= GROWTH * (3 + 2 * k) + active.shape[0]
        if step % 7 == 0:
            c = store.append()
            assert c == store.d - 2 and np.all(store.matrix[:, c : c + 2] == 0.0)
            s = store.matrix  # the new rows: anything supported in the active columns
            s[n:, 3 : c + 2] = rng.normal(size=(2, c - 1))
            p = np.pad(p, ((0, 2), (0, 2)))
            p[n:, n:] = s[n:] @ s[n:].T
            p[n:, :n] = s[n:] @ s[:n].T
            p[:n, n:] = p[n:, :n].T
        assert_invariants(store)
        got = store.matrix @ store.matrix.T
        np.testing.assert_allclose(got, p, rtol=0, atol=1e-10 * np.abs(p).max())
    assert store.shrinks >= 20 and store.admissions >= 50, (store.shrinks, store.admissions)
    rows = np.flatnonzero(store.in_area)
    np.testing.assert_array_equal(store.rows(rows), store.matrix[rows, : store.d])


def test_dense_store_is_left_alone():
    rng = np.random.default_rng(1)
    s = np.tril(rng.normal(size=(23, 23)))
    for k in (None, 10):  # no area, or a map no larger than it
        store = LocalFactor(s, 4, k)
        store.focus(np.array([0, 1, 2, 13, 14]), rng.normal(size=23))
        assert store.d == 23 and store.in_area.all() and store.shrinks == store.admissions == 0
        np.testing.assert_array_equal(store.matrix, s)
