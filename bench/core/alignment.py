"""Aligning a planar estimate to its reference before its absolute error is taken: a pure
function of arrays.

Three alignments (`ALIGNMENTS`), each a rigid transform of the plane (rotation phi, then
translation t) applied to every pose of the estimate, its heading turned by phi too:

- `none`: the identity; the estimate is measured in the frame it was made in (the paper's eq. 9,
  and every default table).
- `first`: the transform that puts the estimate's first pose (position and heading) on the
  reference's first pose.
- `se2`: the least-squares rigid fit of the positions, argmin over (phi, t) of
  sum_k |R(phi) p_k + t - q_k|^2 for estimate positions p_k and reference positions q_k:
  Umeyama's (Kabsch's) method in two dimensions without scale. In 2-D its rotation has a closed
  form, phi = atan2(sum_k p'_k x q'_k, sum_k p'_k . q'_k) over the centred positions, which is
  always a proper rotation, never a reflection. evo (`--align`) fits in 3-D instead and projects
  to the plane afterwards; on a planar path its 3-D rotation may turn the plane over (a rotation
  by pi about an axis in the plane), which seen in the plane is a reflection: a fit no rigid
  motion of the robot's plane can make, so its 2-D numbers are not those of an SE(2) fit.

Headings are not used by `se2` (as in evo and rpg_trajectory_evaluation, the fit is of positions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from estimators.models import rotation as rotation_matrix, wrap_angle

ALIGNMENTS = ("none", "first", "se2")
DEFAULT_ALIGNMENT = "none"


@dataclass(frozen=True)
class Alignment:
    """The rigid transform of the plane an alignment chose (`how`): every estimated pose
    (x, y, theta) becomes (R(rotation) (x, y) + translation, theta + rotation); `poses` the
    estimate so moved, its headings wrapped to [-pi, pi)."""

    how: str
    rotation: float
    translation: tuple[float, float]
    poses: np.ndarray = field(repr=False, compare=False)


def move_points(xy: np.ndarray, rotation: float, translation: np.ndarray) -> np.ndarray:
    """Points (N, 2) moved by the rigid transform: R(rotation) p + translation."""
    return np.asarray(xy, float) @ rotation_matrix(rotation).T + np.asarray(translation, float)


def transform(poses: np.ndarray, rotation: float, translation: np.ndarray) -> np.ndarray:
    """`poses` (N, 3) moved by the rigid transform (rotation, then translation), headings turned."""
    poses = np.asarray(poses, float)
    return np.column_stack([move_points(poses[:, :2], rotation, translation), wrap_angle(poses[:, 2] + rotation)])


def rigid_fit(estimate_xy: np.ndarray, reference_xy: np.ndarray) -> tuple[float, np.ndarray]:
    """(phi, t) minimising sum_k |R(phi) p_k + t - q_k|^2 over the rows p_k of `estimate_xy` and
    q_k of `reference_xy` (both (N, 2)): 2-D Umeyama without scale. Where every p_k is the same
    point any phi is as good, and phi is 0."""
    p = np.asarray(estimate_xy, float)
    q = np.asarray(reference_xy, float)
    p_mean, q_mean = p.mean(axis=0), q.mean(axis=0)
    pc, qc = p - p_mean, q - q_mean
    cross = float(np.sum(pc[:, 0] * qc[:, 1] - pc[:, 1] * qc[:, 0]))
    dot = float(np.sum(pc * qc))
    phi = math.atan2(cross, dot)
    return phi, q_mean - rotation_matrix(phi) @ p_mean


def align(estimate: np.ndarray, reference: np.ndarray, how: str = DEFAULT_ALIGNMENT) -> Alignment:
    """The `Alignment` `how` (one of ALIGNMENTS) of `estimate` onto `reference`, both (N, 3)."""
    estimate = np.asarray(estimate, float)
    reference = np.asarray(reference, float)
    if estimate.shape != reference.shape or estimate.ndim != 2 or estimate.shape[1] != 3 or not len(estimate):
        raise ValueError(f"estimate {estimate.shape} and reference {reference.shape} must both be (N, 3), N > 0")
    if how == "none":
        phi, t = 0.0, np.zeros(2)
    elif how == "first":
        phi = float(wrap_angle(reference[0, 2] - estimate[0, 2]))
        t = reference[0, :2] - rotation_matrix(phi) @ estimate[0, :2]
    elif how == "se2":
        phi, t = rigid_fit(estimate[:, :2], reference[:, :2])
    else:
        raise ValueError(f"alignment must be one of {', '.join(ALIGNMENTS)}, got {how!r}")
    moved = estimate if how == "none" else transform(estimate, phi, t)
    return Alignment(how, phi, (float(t[0]), float(t[1])), moved)
