"""Accuracy and consistency of an estimate against a reference: pure functions of arrays.

- `position_rmse`: the paper's eq. 9, sqrt(1/N sum_t (x_t - x^_t)^2 + (y_t - y^_t)^2), taken
  over all N = T + 1 poses (the start included), which is exactly evo's APE (translation part,
  no alignment) on the same two TUM files. `compute_metrics` takes it, the maxima below and the
  landmark RMSE after the `Evaluation`'s alignment (`bench.core.alignment`; default none), and
  the relative pose error over its distances (`bench.core.relative_error`, which no alignment
  changes).
- `squared_errors`: eq. 10/11, the squared error per axis over the poses; the paper's maxima
  (0.168 m in X, 0.494 m in Y) are read as the largest *absolute* error in metres,
  `max |x_t - x^_t|` and `max |y_t - y^_t|` (the square root of the largest squared error).
- `landmark_rmse`: sqrt of the mean squared distance over landmarks present in both maps
  (matched by id).
- `nees`: the pose normalised estimation error squared, e^T P^-1 e with the heading difference
  wrapped; its average over N poses of a consistent filter lies inside `nees_bounds` (95%).
- `nis_per_dof`: the normalised innovation squared summed over a run's updates, divided by its
  degrees of freedom D; for a consistent filter it lies inside `nis_bounds(D)` (95%).
Presentation (tables, JSON) lives in `bench.reports.run`; these know nothing of it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from bench.core.alignment import DEFAULT_ALIGNMENT, align, move_points
from bench.core.relative_error import RelativeError, relative_pose_error
from estimators.models import wrap_angle


def pose_errors(estimate: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """estimate - reference, (N, 3), the heading difference wrapped to [-pi, pi)."""
    estimate = np.asarray(estimate, float)
    reference = np.asarray(reference, float)
    if estimate.shape != reference.shape or estimate.ndim != 2 or estimate.shape[1] != 3:
        raise ValueError(f"estimate {estimate.shape} and reference {reference.shape} must both be (N, 3)")
    error = estimate - reference
    error[:, 2] = wrap_angle(error[:, 2])
    return error


def position_rmse(estimate: np.ndarray, reference: np.ndarray) -> float:
    """Eq. 9 over all N poses."""
    e = pose_errors(estimate, reference)[:, :2]
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def squared_errors(estimate: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Eq. 10/11: (N, 2) squared error in x and in y at each pose (m^2)."""
    return pose_errors(estimate, reference)[:, :2] ** 2


def max_abs_errors(estimate: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """max_t |x_t - x^_t| and max_t |y_t - y^_t| in metres."""
    m = np.sqrt(np.max(squared_errors(estimate, reference), axis=0))
    return float(m[0]), float(m[1])


def landmark_rmse(estimate: Mapping[int, np.ndarray], reference: Mapping[int, np.ndarray]) -> float | None:
    """RMSE of landmark positions over the ids in both maps; None when they share none."""
    common = sorted(set(estimate) & set(reference))
    if not common:
        return None
    d = np.array([np.asarray(estimate[i], float)[:2] - np.asarray(reference[i], float)[:2] for i in common])
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def nees(estimate: np.ndarray, covariances: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(N,) pose NEES e_t^T P_t^-1 e_t for estimate (N, 3), covariances (N, 3, 3), truth (N, 3)."""
    e = pose_errors(estimate, truth)
    covariances = np.asarray(covariances, float)
    if covariances.shape != (len(e), 3, 3):
        raise ValueError(f"covariances have shape {covariances.shape}, expected ({len(e)}, 3, 3)")
    return np.einsum("ni,ni->n", e, np.linalg.solve(covariances, e[:, :, None])[:, :, 0])


def chi2_quantile(p: float, dof: float) -> float:
    """The p-quantile of the chi-square distribution with `dof` degrees of freedom, by the
    Wilson-Hilferty cube-root normal approximation; keeps scipy out of the runtime. For p in
    [0.025, 0.975] its relative error is below 1e-2 from dof = 10 and below 1e-4 from dof = 100
    (the average NEES over N poses uses dof = 3 N); it is poor in the lower tail for dof < 10."""
    if not 0.0 < p < 1.0 or dof <= 0:
        raise ValueError(f"chi2_quantile needs 0 < p < 1 and dof > 0, got p={p}, dof={dof}")
    z = NormalDist().inv_cdf(p)
    a = 2.0 / (9.0 * dof)
    return dof * max(1.0 - a + z * math.sqrt(a), 0.0) ** 3


def nees_bounds(n_poses: int, dof: int = 3, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided `confidence` bounds for the average NEES over `n_poses` of a consistent
    estimator: chi2(n_poses * dof) quantiles divided by n_poses."""
    if n_poses < 1:
        raise ValueError(f"nees_bounds needs at least one pose, got {n_poses}")
    tail = (1.0 - confidence) / 2.0
    k = n_poses * dof
    return chi2_quantile(tail, k) / n_poses, chi2_quantile(1.0 - tail, k) / n_poses


def nis_bounds(dof: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided `confidence` bounds of the NIS per degree of freedom of a consistent filter
    over `dof` degrees of freedom in all: chi2(dof) quantiles divided by dof (`nees_bounds` of
    dof one-dimensional terms)."""
    if dof < 1:
        raise ValueError(f"nis_bounds needs at least one degree of freedom, got {dof}")
    return nees_bounds(dof, dof=1, confidence=confidence)


def nis_per_dof(nis: np.ndarray) -> tuple[float, int] | None:
    """(sum of NIS / sum of dof, sum of dof) of a run's (T + 1, 2) [NIS, dof] per update; None
    without a degree of freedom."""
    dof = int(np.sum(nis[:, 1]))
    return None if dof == 0 else (float(np.sum(nis[:, 0])) / dof, dof)


@dataclass(frozen=True)
class Evaluation:
    """How estimates are measured, chosen on the command line and applied to runs already made
    (never part of a run's cache key): `alignment` (one of `bench.core.alignment.ALIGNMENTS`)
    before the absolute errors, and the distances (m) of the relative pose error (none: no RPE)."""

    alignment: str = DEFAULT_ALIGNMENT
    rpe_distances: tuple[float, ...] = ()


@dataclass(frozen=True)
class Metrics:
    """Everything measured for one estimator on one run; None where it does not apply
    (no reference, no common landmark, no covariance or no truth for NEES).

    nees: the average pose NEES of the estimate the row reports (the trajectory: a smoother's
    final marginals where it gives them, else the pose() recorded online, which is a filter's
    trajectory); online_nees: that of the pose() recorded online (a filter's equals nees;
    iSAM2's is every k steps); nis: the NIS per degree of freedom (the filters). rmse, the maxima
    and landmark_rmse are of the estimate (its map moved with it) after `alignment`; the NEES are
    of the estimate as made, in the frame its covariances live in; rpe: one `RelativeError` per
    distance asked for (translation and rotation None without a trajectory or a pair)."""

    rmse: float | None
    max_error_x: float | None
    max_error_y: float | None
    landmark_rmse: float | None
    nees: float | None
    nees_bounds: tuple[float, float] | None
    seconds: float | None
    seconds_per_step: float | None
    online_nees: float | None = None
    online_nees_bounds: tuple[float, float] | None = None
    nis: float | None = None
    nis_bounds: tuple[float, float] | None = None
    alignment: str = DEFAULT_ALIGNMENT
    rpe: tuple[RelativeError, ...] = ()


def recorded_nees(pose_means: np.ndarray | None, pose_covariances: np.ndarray | None, pose_steps: np.ndarray | None,
                  truth: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, NEES at each) of the pose() recorded online at `pose_steps` (every step if None);
    None without a record."""
    if pose_means is None or pose_covariances is None:
        return None
    steps = np.arange(len(truth)) if pose_steps is None else pose_steps
    return steps, nees(pose_means, pose_covariances, truth[steps])


def reported_nees(trajectory: np.ndarray | None, final_covariances: np.ndarray | None,
                  pose_means: np.ndarray | None, pose_covariances: np.ndarray | None, pose_steps: np.ndarray | None,
                  truth: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, NEES at each) of the estimate a row reports: the trajectory with its final
    covariances where there are some (a smoother's marginals), else the pose() recorded online
    (a filter's trajectory); None without either."""
    if trajectory is not None and final_covariances is not None:
        return np.arange(len(truth)), nees(trajectory, final_covariances, truth)
    return recorded_nees(pose_means, pose_covariances, pose_steps, truth)


def _average(found: tuple[np.ndarray, np.ndarray] | None) -> tuple[float | None, tuple[float, float] | None]:
    """The average of a (steps, NEES) and its 95% bounds, (None, None) without one."""
    return (None, None) if found is None else (float(np.mean(found[1])), nees_bounds(len(found[1])))


def compute_metrics(
    trajectory: np.ndarray | None,
    landmarks: Mapping[int, np.ndarray] | None,
    *,
    reference: np.ndarray | None,
    reference_landmarks: Mapping[int, np.ndarray] | None,
    pose_means: np.ndarray | None = None,
    pose_covariances: np.ndarray | None = None,
    pose_steps: np.ndarray | None = None,
    final_covariances: np.ndarray | None = None,
    nis: np.ndarray | None = None,
    truth: np.ndarray | None = None,
    seconds: float | None = None,
    n_steps: int = 0,
    evaluation: Evaluation = Evaluation(),
) -> Metrics:
    """The `Metrics` of one estimate under `evaluation`; NEES uses the recorded (pose_means,
    pose_covariances) at `pose_steps` (every step if None) and the trajectory's
    `final_covariances` against `truth` (never against a reference that is itself an estimate)."""
    on_path = trajectory is not None and reference is not None
    aligned = align(trajectory, reference, evaluation.alignment) if on_path else None
    moved = None if aligned is None else aligned.poses
    if aligned is not None and landmarks is not None and evaluation.alignment != DEFAULT_ALIGNMENT:
        landmarks = moved_landmarks(landmarks, aligned.rotation, aligned.translation)
    max_x, max_y = max_abs_errors(moved, reference) if on_path else (None, None)
    shown = online = (None, None)
    if truth is not None:
        shown = _average(reported_nees(trajectory, final_covariances, pose_means, pose_covariances, pose_steps, truth))
        online = _average(recorded_nees(pose_means, pose_covariances, pose_steps, truth))
    innovations = None if nis is None else nis_per_dof(nis)
    return Metrics(
        rmse=position_rmse(moved, reference) if on_path else None,
        max_error_x=max_x,
        max_error_y=max_y,
        landmark_rmse=(
            landmark_rmse(landmarks, reference_landmarks)
            if landmarks is not None and reference_landmarks is not None
            else None
        ),
        nees=shown[0],
        nees_bounds=shown[1],
        seconds=seconds,
        seconds_per_step=seconds / n_steps if seconds is not None and n_steps else None,
        online_nees=online[0],
        online_nees_bounds=online[1],
        nis=None if innovations is None else innovations[0],
        nis_bounds=None if innovations is None else nis_bounds(innovations[1]),
        alignment=evaluation.alignment,
        rpe=tuple(relative_pose_error(trajectory, reference, d) if on_path else RelativeError(d, None, None, 0)
                  for d in evaluation.rpe_distances),
    )


def moved_landmarks(landmarks: Mapping[int, np.ndarray], rotation: float, translation: tuple[float, float]
                    ) -> dict[int, np.ndarray]:
    """Each landmark position moved by the rigid transform an alignment chose."""
    ids = list(landmarks)
    points = move_points(np.array([np.asarray(landmarks[i], float)[:2] for i in ids]).reshape(-1, 2), rotation,
                         translation)
    return dict(zip(ids, points))
