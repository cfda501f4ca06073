"""The innovation gate every Kalman-type filter shares: an outlier is kept out and counted, a
consistent observation passes, the three filters decide alike, and gate=None fuses everything."""

from __future__ import annotations

import numpy as np
import pytest

from estimators import Observation, Odometry, create
from estimators.gaussian import GATE
from estimators.models import observe

FILTERS = ("ekf", "ckf", "srckf")
LANDMARK = np.array([3.0, 1.0])
COV = np.diag([0.01, 0.01])


def _seeded(name: str, **params):
    est = create(name, **params)
    est.reset(np.zeros(3), np.diag([1e-4, 1e-4, 1e-4]))
    est.update([Observation(7, observe(np.zeros(3), LANDMARK), COV)])
    est.predict(Odometry([0.5, 0.0, 0.0], np.diag([1e-4, 1e-4, 1e-5])))
    return est


def _state(est):
    mean, cov = est.pose()
    (lm, lm_cov), = est.landmarks().values()
    return np.concatenate([mean, cov.ravel(), lm, lm_cov.ravel()])


@pytest.mark.parametrize("name", FILTERS)
def test_an_outlier_is_kept_out_and_counted(name):
    est = _seeded(name)
    before = _state(est)
    z = observe(np.array([0.5, 0.0, 0.0]), LANDMARK) + [1.5, -1.0]  # ~15 sigma off
    est.update([Observation(7, z, COV)])
    assert est.rejected == 1
    np.testing.assert_array_equal(_state(est), before)


@pytest.mark.parametrize("name", FILTERS)
def test_a_consistent_observation_passes_and_without_a_gate_the_outlier_is_fused(name):
    est = _seeded(name)
    z = observe(np.array([0.5, 0.0, 0.0]), LANDMARK) + [0.05, -0.02]
    est.update([Observation(7, z, COV)])
    assert est.rejected == 0
    open_gate = _seeded(name, gate=None)
    before = _state(open_gate)
    open_gate.update([Observation(7, z + [1.5, -1.0], COV)])
    assert open_gate.rejected == 0 and not np.allclose(_state(open_gate), before)


def test_the_filters_decide_alike_at_the_edge_of_the_gate():
    # scale an innovation so its NIS sits just inside / just outside the gate (EKF moments)
    est = _seeded("ekf")
    pose, _ = est.pose()
    (lm, _), = est.landmarks().values()
    from estimators.models import observe_jacobians

    h = np.hstack(observe_jacobians(pose, lm))
    idx = np.r_[0:3, 3:5]
    s = h @ est.P[np.ix_(idx, idx)] @ h.T + COV
    direction = np.array([1.0, 0.3])
    unit = direction / np.sqrt(direction @ np.linalg.solve(s, direction))
    for factor, rejected in ((0.99, 0), (1.01, 1)):
        z = observe(pose, lm) + factor * np.sqrt(GATE) * unit
        for name in FILTERS:
            f = _seeded(name)
            f.update([Observation(7, z, COV)])
            assert f.rejected == rejected, (name, factor)


def test_reset_clears_the_count_and_bad_gates_are_refused():
    est = _seeded("ekf")
    est.update([Observation(7, [9.0, 9.0], COV)])
    assert est.rejected == 1
    est.reset(np.zeros(3), np.eye(3) * 1e-4)
    assert est.rejected == 0
    for bad in (0, -1.0, "13"):
        with pytest.raises(ValueError, match="gate"):
            create("ckf", gate=bad)
