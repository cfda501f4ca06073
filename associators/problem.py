"""What an associator takes and returns: the landmarks' predicted observations with their joint
covariance, the frame's detections with theirs, and one landmark id (or none) per detection.
Built once, validated, frozen: an associator may trust every field."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NONE = -1  # the landmark id of a detection paired with no landmark (clutter, or a new landmark)


def _finite(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not numeric") from None
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        want = "x".join("n" if s is None else str(s) for s in shape)
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains a non-finite number")
    arr.setflags(write=False)
    return arr


def _positive_definite(name: str, cov: np.ndarray) -> None:
    scale = max(float(np.max(np.abs(cov), initial=0.0)), 1e-300)
    if not np.allclose(cov, np.swapaxes(cov, -1, -2), rtol=1e-9, atol=1e-12 * scale):
        raise ValueError(f"{name}: not symmetric")
    try:
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name}: not positive definite") from None


@dataclass(frozen=True, eq=False)
class Predicted:
    """What the estimator expects at the current pose for m landmarks: their ids (m,), the
    predicted observations z (m, 2) in the robot frame and the joint covariance cov (2m, 2m) of
    those predictions (H P H^T, the pose-landmark and landmark-landmark cross terms included;
    landmark k's block is cov[2k:2k+2, 2k:2k+2]). Without the cross terms joint compatibility
    cannot tell a coherent shift of every prediction (an error of the pose) from independent
    misfits."""

    ids: np.ndarray
    z: np.ndarray
    cov: np.ndarray

    def __post_init__(self) -> None:
        ids = np.array(self.ids)
        if ids.ndim != 1 or (ids.size and ids.dtype.kind not in "iu"):
            raise ValueError(f"Predicted.ids: expected m integer landmark ids, got {self.ids!r}")
        ids = ids.astype(np.int64)
        if len(set(ids.tolist())) != len(ids) or np.any(ids < 0):
            raise ValueError(f"Predicted.ids: expected distinct ids >= 0, got {ids.tolist()}")
        m = len(ids)
        ids.setflags(write=False)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "z", _finite("Predicted.z", self.z, (m, 2)))
        object.__setattr__(self, "cov", _finite("Predicted.cov", self.cov, (2 * m, 2 * m)))
        if m:
            _positive_definite("Predicted.cov", self.cov)

    def block(self, j: np.ndarray, k: np.ndarray) -> np.ndarray:
        """The covariance between the predictions of landmarks at positions j and k: (2|j|, 2|k|)."""
        rows = np.stack([2 * np.asarray(j), 2 * np.asarray(j) + 1], axis=1).ravel()
        cols = np.stack([2 * np.asarray(k), 2 * np.asarray(k) + 1], axis=1).ravel()
        return self.cov[np.ix_(rows, cols)]


@dataclass(frozen=True, eq=False)
class Detected:
    """A frame's n detections: positions z (n, 2) in the robot frame and covariances cov (n, 2, 2),
    independent of each other and of the predictions."""

    z: np.ndarray
    cov: np.ndarray

    def __post_init__(self) -> None:
        z = _finite("Detected.z", self.z, (None, 2))
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "cov", _finite("Detected.cov", self.cov, (len(z), 2, 2)))
        if len(z):
            _positive_definite("Detected.cov", self.cov)


@dataclass(frozen=True)
class Association:
    """One landmark id per detection (NONE: paired with none), the joint squared Mahalanobis
    distance of the pairings together (0 with none), how many hypotheses the search visited and
    whether it stopped at its budget before it was complete (its answer is then the best found)."""

    ids: tuple[int, ...]
    joint_nis: float
    explored: int
    exhausted: bool = False

    @property
    def paired(self) -> int:
        return sum(1 for i in self.ids if i != NONE)
