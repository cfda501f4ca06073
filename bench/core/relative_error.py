"""The relative pose error (RPE) over distances travelled: how far an estimate's motion between
two poses is from the reference's, the drift measure of evo, rpg_trajectory_evaluation and
ov_eval, as pure functions of (N, 3) planar poses.

Pairs, for a distance d (metres): i_0 = 0; j is the first pose after i whose path length along
the reference from i (the sum of the lengths of the reference's steps i..j) reaches d; the pair
is (i, j) and the next pair starts at j; none is left once the path from the last j stays short
of d. These are evo's consecutive pairs of `evo_rpe --delta d --delta_unit m
--pairs_from_reference` (`evo.core.filters.filter_pairs_by_path`, the same running sum); evo
without `--pairs_from_reference` measures the path along the estimate instead.

Error of a pair, in SE(2): E = (ref_i^-1 ref_j)^-1 (est_i^-1 est_j); its translation error is
|t(E)| (m) and its rotation error |theta(E)| (wrapped, in degrees), as evo's
`translation_part` and `rotation_angle_deg` of the same poses in 3-D. Each is reported as its
root mean square over the pairs.

The RPE needs no alignment: est_i^-1 est_j is the same for the estimate moved by any rigid
transform, so every alignment of `bench.core.alignment` leaves it as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from estimators.models import between_many


@dataclass(frozen=True)
class RelativeError:
    """The RPE over `distance` metres: the RMS translation (m) and rotation (deg) errors over its
    `pairs` pose pairs; both None where no pair exists (the reference's path is shorter)."""

    distance: float
    translation: float | None
    rotation: float | None
    pairs: int


def pairs_by_path(reference: np.ndarray, distance: float) -> list[tuple[int, int]]:
    """The consecutive pose pairs (i, j) `distance` metres apart along the reference's path
    (the module docstring's rule)."""
    if not distance > 0:
        raise ValueError(f"an RPE distance must be > 0 m, got {distance}")
    steps = np.linalg.norm(np.diff(np.asarray(reference, float)[:, :2], axis=0), axis=1).tolist()
    pairs, start, travelled = [], 0, 0.0
    for j, step in enumerate(steps, start=1):
        travelled += step
        if travelled >= distance:
            pairs.append((start, j))
            start, travelled = j, 0.0
    return pairs


def pair_errors(estimate: np.ndarray, reference: np.ndarray, pairs: Sequence[tuple[int, int]]
                ) -> tuple[np.ndarray, np.ndarray]:
    """(translation errors m, rotation errors deg) of each pair: |t(E)| and |theta(E)| of
    E = (ref_i^-1 ref_j)^-1 (est_i^-1 est_j)."""
    index = np.asarray(pairs, int).reshape(-1, 2)
    i, j = index[:, 0], index[:, 1]
    error = between_many(between_many(reference[i], reference[j]), between_many(estimate[i], estimate[j]))
    return np.hypot(error[:, 0], error[:, 1]), np.degrees(np.abs(error[:, 2]))


def relative_pose_error(estimate: np.ndarray, reference: np.ndarray, distance: float) -> RelativeError:
    """The `RelativeError` of `estimate` against `reference` (both (N, 3)) over `distance` m."""
    estimate = np.asarray(estimate, float)
    reference = np.asarray(reference, float)
    if estimate.shape != reference.shape or estimate.ndim != 2 or estimate.shape[1] != 3:
        raise ValueError(f"estimate {estimate.shape} and reference {reference.shape} must both be (N, 3)")
    pairs = pairs_by_path(reference, distance)
    if not pairs:
        return RelativeError(distance, None, None, 0)
    translation, rotation = pair_errors(estimate, reference, pairs)
    return RelativeError(distance, float(np.sqrt(np.mean(translation**2))), float(np.sqrt(np.mean(rotation**2))),
                         len(pairs))
