"""The conformance suite passes the EKF and fails deliberately broken estimators, naming the
check that catches each breakage (so every check is shown able to fail)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from estimators import Odometry
from estimators.ekf import EKFSLAM
from estimators.testing import CHECKS, ConformanceError, check_estimator


def test_ekf_passes_by_name():
    check_estimator("ekf")


def test_ekf_passes_as_a_class_with_params():
    check_estimator(EKFSLAM, initial_capacity=1)


def test_not_a_name_nor_a_factory_is_a_type_error():
    with pytest.raises(TypeError, match="name or a factory"):
        check_estimator(42)


# -- broken estimators: each breaks one promise ---------------------------------------------
class MissingTrajectory:
    """Has every method but trajectory()."""

    ignores_robust = True  # states its policy: the promise it breaks is another

    def __init__(self) -> None:
        self._inner = EKFSLAM()
        for name in ("reset", "predict", "update", "pose", "landmarks"):
            setattr(self, name, getattr(self._inner, name))


class ListPose(EKFSLAM):
    def pose(self):
        mean, cov = super().pose()
        return mean.tolist(), cov


class ShortTrajectory(EKFSLAM):
    def trajectory(self):
        return super().trajectory()[:-1]


_instances = itertools.count()


class Nondeterministic(EKFSLAM):
    """Each instance drifts by its own serial number."""

    ignores_robust = True  # its constructor takes no `robust`: it states it ignores the policy

    def __init__(self) -> None:
        self._serial = next(_instances)
        super().__init__()

    def pose(self):
        mean, cov = super().pose()
        return mean + 1e-6 * self._serial, cov


class IgnoresReset(EKFSLAM):
    def reset(self, pose, cov):
        if not hasattr(self, "x"):
            super().reset(pose, cov)


class EmptyUpdateInflates(EKFSLAM):
    def update(self, observations):
        if not observations:
            self._p.full()[:3, :3] *= 1.5
        super().update(observations)


class AcceptsNone(EKFSLAM):
    def predict(self, odometry):
        if odometry is not None:
            super().predict(odometry)


class NonSymmetricLandmarks(EKFSLAM):
    def landmarks(self):
        skew = np.array([[0.0, 1.0], [-1.0, 0.0]])
        return {lid: (m, c + 0.1 * np.trace(c) * skew) for lid, (m, c) in super().landmarks().items()}


class NeverCorrects(EKFSLAM):
    def _correct(self, st, lin, s):
        pass


class IgnoresTurns(EKFSLAM):
    def predict(self, odometry):
        if isinstance(odometry, Odometry):
            odometry = Odometry([*odometry.delta[:2], 0.0], odometry.cov)
        super().predict(odometry)


class UnwrappedHeadings(EKFSLAM):
    def trajectory(self):
        traj = super().trajectory()
        traj[:, 2] = np.unwrap(traj[:, 2])
        return traj


class StaleNis(EKFSLAM):
    def nis(self):
        value, dof = super().nis()
        if dof:
            self._kept = (value, dof)
        return getattr(self, "_kept", (value, dof))


BROKEN = [
    (MissingTrajectory, "check_protocol", "trajectory"),
    (ListPose, "check_output_shapes", "pose() mean: expected a numpy array"),
    (ShortTrajectory, "check_trajectory_length", "expected 2"),
    (Nondeterministic, "check_determinism", "pose mean differs"),
    (IgnoresReset, "check_reset", "right after reset"),
    (EmptyUpdateInflates, "check_empty_update", "pose cov differs"),
    (AcceptsNone, "check_invalid_input", "predict(None) did not raise"),
    (NonSymmetricLandmarks, "check_covariances_psd", "not symmetric"),
    (NeverCorrects, "check_reobservation", "did not shrink"),
    (IgnoresTurns, "check_accuracy", "RMSE"),
    (UnwrappedHeadings, "check_heading_wrap", "outside [-pi, pi)"),
    (StaleNis, "check_consistency_outputs", "after update([])"),
]


def test_every_check_has_a_broken_estimator():
    assert sorted(expected for _, expected, _ in BROKEN) == sorted(c.__name__ for c in CHECKS)


@pytest.mark.parametrize(("broken", "check", "reason"), BROKEN, ids=[b[0].__name__ for b in BROKEN])
def test_broken_estimator_fails_the_right_check(broken, check, reason):
    with pytest.raises(ConformanceError) as info:
        check_estimator(broken)
    failures = info.value.failures
    assert next(iter(failures)) == check, f"first failure should be {check}: {failures}"
    assert reason in failures[check]
    message = str(info.value)
    assert broken.__qualname__ in message and check in message


def test_a_crash_inside_a_check_is_reported_as_that_check():
    class Crashes(EKFSLAM):
        def landmarks(self):
            raise RuntimeError("boom")

    with pytest.raises(ConformanceError) as info:
        check_estimator(Crashes)
    assert info.value.failures["check_output_shapes"] == "raised RuntimeError: boom"
    assert "check_trajectory_length" not in info.value.failures
