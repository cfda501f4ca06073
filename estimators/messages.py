"""The two messages every estimator consumes: an odometry step and a landmark observation.

Both real data sets (DLR, Victoria Park) speak exactly this language, so no estimator converts
the data differently from another. Messages are frozen and validated when built: an estimator
may trust every field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.models import wrap_angle


def _array(name: str, value) -> np.ndarray:
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not numeric: {value!r}") from None


def _vector(name: str, value, size: int) -> np.ndarray:
    arr = _array(name, value)
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected {size} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains a non-finite number {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _covariance(name: str, value, size: int) -> np.ndarray:
    arr = _array(name, value)
    if arr.shape != (size, size):
        raise ValueError(f"{name}: expected a {size}x{size} matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains a non-finite number")
    scale = max(float(np.max(np.abs(arr))), 1e-300)
    if not np.allclose(arr, arr.T, rtol=1e-9, atol=1e-12 * scale):
        raise ValueError(f"{name}: not symmetric: {arr.tolist()}")
    arr = 0.5 * (arr + arr.T)
    try:
        np.linalg.cholesky(arr)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"{name}: not positive definite (eigenvalues {np.linalg.eigvalsh(arr).tolist()})"
        ) from None
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Odometry:
    """The pose after a step expressed in the frame of the pose before it.

    delta: (dx, dy, dtheta) in m, m, rad (x forward, y left, yaw counter-clockwise);
    cov: its 3x3 covariance.
    """

    delta: np.ndarray
    cov: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta", _vector("Odometry.delta", self.delta, 3))
        object.__setattr__(self, "cov", _covariance("Odometry.cov", self.cov, 3))

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Odometry)
            and np.array_equal(self.delta, other.delta)
            and np.array_equal(self.cov, other.cov)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class Observation:
    """A landmark's position in the current robot frame.

    landmark: its integer id (data association is given); xy: (x, y) in m; cov: 2x2 covariance.
    """

    landmark: int
    xy: np.ndarray
    cov: np.ndarray

    def __post_init__(self) -> None:
        lid = self.landmark
        if isinstance(lid, bool) or not isinstance(lid, (int, np.integer)):
            raise ValueError(f"Observation.landmark: expected an int id, got {lid!r}")
        object.__setattr__(self, "landmark", int(lid))
        object.__setattr__(self, "xy", _vector("Observation.xy", self.xy, 2))
        object.__setattr__(self, "cov", _covariance("Observation.cov", self.cov, 2))

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Observation)
            and self.landmark == other.landmark
            and np.array_equal(self.xy, other.xy)
            and np.array_equal(self.cov, other.cov)
        )

    __hash__ = None  # type: ignore[assignment]


# The prior of a start pose known to within a millimetre and a hundredth of a degree: what an
# estimator resets to before it is told otherwise, and the data sets' default.
PRIOR_COV = np.diag([1e-6, 1e-6, 1e-8])
PRIOR_COV.setflags(write=False)


def prior(pose, cov) -> tuple[np.ndarray, np.ndarray]:
    """A reset's arguments checked (pose (3,), cov 3x3, finite, symmetric positive definite) and
    copied, the heading wrapped into [-pi, pi)."""
    pose = np.array(_vector("reset pose", pose, 3))
    cov = np.array(_covariance("reset cov", cov, 3))
    pose[2] = wrap_angle(pose[2])
    return pose, cov

