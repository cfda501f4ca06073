"""Odometry and Observation validate every field when built and cannot be changed afterwards."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from estimators import Observation, Odometry

I3, I2 = np.eye(3), np.eye(2)


def test_valid_messages_hold_float_copies():
    delta = [1, 2, 3]
    odo = Odometry(delta, I3 * 0.1)
    delta[0] = 7
    assert odo.delta.dtype == float and odo.delta.tolist() == [1.0, 2.0, 3.0]
    obs = Observation(np.int64(4), (1.0, -2.0), [[0.5, 0.1], [0.1, 0.3]])
    assert type(obs.landmark) is int and obs.landmark == 4
    assert obs.xy.shape == (2,) and obs.cov.shape == (2, 2)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Odometry([1.0, 2.0], I3), r"Odometry.delta: expected 3 numbers, got shape \(2,\)"),
        (lambda: Odometry([[1.0, 2.0, 3.0]], I3), r"Odometry.delta: expected 3 numbers"),
        (lambda: Odometry([1.0, 2.0, 3.0], I2), r"Odometry.cov: expected a 3x3 matrix, got shape \(2, 2\)"),
        (lambda: Observation(1, [1.0, 2.0, 3.0], I2), r"Observation.xy: expected 2 numbers"),
        (lambda: Observation(1, [1.0, 2.0], np.ones(4)), r"Observation.cov: expected a 2x2 matrix"),
    ],
)
def test_wrong_shapes_are_rejected(build, match):
    with pytest.raises(ValueError, match=match):
        build()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_numbers_are_rejected(bad):
    with pytest.raises(ValueError, match="Odometry.delta: contains a non-finite"):
        Odometry([0.0, bad, 0.0], I3)
    cov = I2.copy()
    cov[1, 1] = bad
    with pytest.raises(ValueError, match="Observation.cov: contains a non-finite"):
        Observation(1, [0.0, 0.0], cov)


def test_non_numeric_fields_are_rejected():
    with pytest.raises(ValueError, match="Odometry.delta: not numeric"):
        Odometry(["a", "b", "c"], I3)
    with pytest.raises(ValueError, match="Observation.xy: not numeric"):
        Observation(1, [None, object()], I2)


def test_non_symmetric_covariance_is_rejected():
    cov = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="Odometry.cov: not symmetric"):
        Odometry([0.0, 0.0, 0.0], cov)


def test_symmetric_up_to_rounding_is_accepted_and_symmetrised():
    cov = np.array([[1.0, 0.2 + 1e-13], [0.2, 1.0]])
    obs = Observation(1, [0.0, 0.0], cov)
    assert np.array_equal(obs.cov, obs.cov.T)


@pytest.mark.parametrize(
    "cov",
    [np.array([[1.0, 2.0], [2.0, 1.0]]), np.zeros((2, 2)), np.diag([1.0, -1e-3]), np.diag([1.0, 0.0])],
    ids=["indefinite", "zero", "negative", "singular"],
)
def test_covariance_not_positive_definite_is_rejected(cov):
    with pytest.raises(ValueError, match="Observation.cov: not positive definite"):
        Observation(1, [0.0, 0.0], cov)


@pytest.mark.parametrize("lid", [1.0, 1.5, "3", True, None, np.float64(2.0)])
def test_non_integer_landmark_id_is_rejected(lid):
    with pytest.raises(ValueError, match="Observation.landmark: expected an int id"):
        Observation(lid, [0.0, 0.0], I2)


def test_messages_are_frozen_and_their_arrays_read_only():
    odo = Odometry([1.0, 0.0, 0.0], I3)
    obs = Observation(2, [1.0, 0.0], I2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        odo.delta = np.zeros(3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        obs.landmark = 3
    for array in (odo.delta, odo.cov, obs.xy, obs.cov):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 5.0


def test_equality_is_by_value_and_messages_are_unhashable():
    assert Odometry([1, 0, 0], I3) == Odometry([1.0, 0.0, 0.0], I3)
    assert Odometry([1, 0, 0], I3) != Odometry([1, 0, 1e-9], I3)
    assert Observation(1, [1, 2], I2) == Observation(1, [1.0, 2.0], I2)
    assert Observation(1, [1, 2], I2) != Observation(2, [1, 2], I2)
    assert Observation(1, [1, 2], I2) != "not a message"
    with pytest.raises(TypeError):
        hash(Observation(1, [1, 2], I2))
