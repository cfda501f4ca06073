"""The Huber policy in every Kalman-type filter: an outlier's pull is bounded and counted, a
consistent observation is fused as given, the three filters decide alike, and robust=None fuses
everything as given."""

from __future__ import annotations

import numpy as np
import pytest

from estimators import Observation, Odometry, create
from estimators.robust import Robust
from estimators.models import observe, observe_jacobians

FILTERS = ("ekf", "ckf", "srckf")
LANDMARK = np.array([3.0, 1.0])
COV = np.diag([0.01, 0.01])
POSE = np.array([0.5, 0.0, 0.0])
HUBER = Robust("huber")


def _seeded(name: str, **params):
    est = create(name, **{"robust": HUBER, **params})
    est.reset(np.zeros(3), np.diag([1e-4, 1e-4, 1e-4]))
    est.update([Observation(7, observe(np.zeros(3), LANDMARK), COV)])
    est.predict(Odometry(POSE, np.diag([1e-4, 1e-4, 1e-5])))
    return est


def _pose_shift(est, z) -> float:
    before = est.pose()[0]
    est.update([Observation(7, z, COV)])
    return float(np.linalg.norm(est.pose()[0][:2] - before[:2]))


@pytest.mark.parametrize("name", FILTERS)
def test_an_outlier_pulls_less_than_without_the_kernel_and_is_counted(name):
    z = observe(POSE, LANDMARK) + [1.5, -1.0]  # ~15 sigma off
    robust, plain = _seeded(name), _seeded(name, robust=None)
    shift_robust, shift_plain = _pose_shift(robust, z), _pose_shift(plain, z)
    assert robust.downweighted == 1 and plain.downweighted == 0
    assert 0 < shift_robust < 0.5 * shift_plain


@pytest.mark.parametrize("name", FILTERS)
def test_a_consistent_observation_is_fused_as_given(name):
    z = observe(POSE, LANDMARK) + [0.05, -0.02]
    robust, plain = _seeded(name), _seeded(name, robust=None)
    robust.update([Observation(7, z, COV)])
    plain.update([Observation(7, z, COV)])
    assert robust.downweighted == 0
    np.testing.assert_array_equal(robust.pose()[0], plain.pose()[0])
    np.testing.assert_array_equal(robust.pose()[1], plain.pose()[1])


def test_the_filters_decide_alike_at_the_threshold():
    est = _seeded("ekf")
    pose, _ = est.pose()
    (lm, _), = est.landmarks().values()
    h = np.hstack(observe_jacobians(pose, lm))
    idx = np.r_[0:3, 3:5]
    s = h @ est.covariance()[np.ix_(idx, idx)] @ h.T + COV
    direction = np.array([1.0, 0.3])
    unit = direction / np.sqrt(direction @ np.linalg.solve(s, direction))
    for factor, inflated in ((0.99, 0), (1.01, 1)):
        z = observe(pose, lm) + factor * HUBER.threshold * unit
        for name in FILTERS:
            f = _seeded(name)
            f.update([Observation(7, z, COV)])
            assert f.downweighted == inflated, (name, factor)


def test_reset_clears_the_count_and_bad_thresholds_are_refused():
    est = _seeded("ekf")
    est.update([Observation(7, [9.0, 9.0], COV)])
    assert est.downweighted == 1
    est.reset(np.zeros(3), np.eye(3) * 1e-4)
    assert est.downweighted == 0
    for bad in (0, -1.0, "13"):
        with pytest.raises(ValueError, match="robust"):
            create("ckf", robust=bad)
