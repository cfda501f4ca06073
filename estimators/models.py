"""The motion and measurement models shared by every estimator, with their Jacobians.

Pure functions of numpy arrays. EKF, CKF and SRCKF call these and nothing else for the models,
so they differ only in how they propagate uncertainty; the GTSAM factors evaluate the same
measurement function.

Poses are (x, y, theta) in the world; a landmark is (x, y) in the world; an odometry delta and a
measurement are expressed in the robot frame of the pose they start from.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def compose(pose: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """pose (+) delta: the pose reached by moving `delta` (in pose's frame) from `pose`."""
    return compose_many(np.asarray(pose, float)[None], np.asarray(delta, float)[None])[0]


def compose_jacobians(pose: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d compose / d pose (3x3) and d compose / d delta (3x3)."""
    th = pose[2]
    c, s = np.cos(th), np.sin(th)
    f_pose = np.array(
        [
            [1.0, 0.0, -s * delta[0] - c * delta[1]],
            [0.0, 1.0, c * delta[0] - s * delta[1]],
            [0.0, 0.0, 1.0],
        ]
    )
    f_delta = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return f_pose, f_delta


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The delta that takes pose a to pose b, in a's frame (the inverse of `compose`)."""
    d = np.asarray(b[:2], dtype=float) - a[:2]
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], wrap_angle(b[2] - a[2])])


def observe(pose: np.ndarray, landmark: np.ndarray) -> np.ndarray:
    """Measurement model h = R(theta)^T (l - t): the landmark in the robot frame."""
    return observe_many(np.asarray(pose, float)[None], np.asarray(landmark, float)[None])[0]


def observe_jacobians(pose: np.ndarray, landmark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dh/dpose (2x3) and dh/dlandmark (2x2)."""
    d0 = landmark[0] - pose[0]
    d1 = landmark[1] - pose[1]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    h_l = np.array([[c, s], [-s, c]])
    h_pose = np.array([[-c, -s, -s * d0 + c * d1], [s, -c, -c * d0 - s * d1]])
    return h_pose, h_l


def inverse_observe(pose: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The landmark in the world from a measurement z made at pose: l = t + R(theta) z."""
    return inverse_observe_many(np.asarray(pose, float)[None], np.asarray(z, float)[None])[0]


def inverse_observe_jacobians(pose: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dl/dpose (2x3) and dl/dz (2x2) of `inverse_observe`."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    g_pose = np.array([[1.0, 0.0, -s * z[0] - c * z[1]], [0.0, 1.0, c * z[0] - s * z[1]]])
    g_z = np.array([[c, -s], [s, c]])
    return g_pose, g_z


def compose_many(poses: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """Row-wise `compose` for arrays of shape (N, 3) (used by the cubature rules)."""
    th = poses[:, 2]
    c, s = np.cos(th), np.sin(th)
    out = np.empty_like(poses, dtype=float)
    out[:, 0] = poses[:, 0] + c * deltas[:, 0] - s * deltas[:, 1]
    out[:, 1] = poses[:, 1] + s * deltas[:, 0] + c * deltas[:, 1]
    out[:, 2] = wrap_angle(th + deltas[:, 2])
    return out


def observe_many(poses: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
    """Row-wise `observe` for poses (N, 3) and landmarks (N, 2)."""
    d0 = landmarks[:, 0] - poses[:, 0]
    d1 = landmarks[:, 1] - poses[:, 1]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return np.stack([c * d0 + s * d1, -s * d0 + c * d1], axis=1)


def between_many(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise `between` for poses a and b of shape (N, 3): b's position in a's frame
    (`observe_many`) and the heading change, wrapped."""
    return np.column_stack([observe_many(a, b[:, :2]), wrap_angle(b[:, 2] - a[:, 2])])


def observe_jacobians_many(poses: np.ndarray, landmarks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise `observe_jacobians` for poses (N, 3) and landmarks (N, 2): (N, 2, 3), (N, 2, 2)."""
    d0 = landmarks[:, 0] - poses[:, 0]
    d1 = landmarks[:, 1] - poses[:, 1]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    h_l = np.empty((len(c), 2, 2))
    h_l[:, 0, 0], h_l[:, 0, 1], h_l[:, 1, 0], h_l[:, 1, 1] = c, s, -s, c
    h_pose = np.empty((len(c), 2, 3))
    h_pose[:, :, :2] = -h_l
    h_pose[:, 0, 2], h_pose[:, 1, 2] = -s * d0 + c * d1, -c * d0 - s * d1
    return h_pose, h_l


def inverse_observe_many(poses: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Row-wise `inverse_observe` for poses (N, 3) and measurements (N, 2)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return np.stack(
        [poses[:, 0] + c * z[:, 0] - s * z[:, 1], poses[:, 1] + s * z[:, 0] + c * z[:, 1]], axis=1
    )
