"""Planar trajectories as TUM files, `timestamp x y z qx qy qz qw`, which evo reads.

The timestamp is the pose index (0 for the start, k after the k-th odometry step): the data
sets have no common clock, and equal indices are what pairs an estimate with its reference.
z = 0, and the yaw is the rotation about z: (qx, qy, qz, qw) = (0, 0, sin(yaw/2), cos(yaw/2)).
Fields are separated by one space with none trailing, as evo requires.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bench.core.errors import DataError
from bench.data.parsing import read_lines, record

FIELDS = ("timestamp", "x", "y", "z", "qx", "qy", "qz", "qw")


def format_tum(poses: np.ndarray, timestamps: np.ndarray | None = None) -> str:
    """The text of a TUM file for (N, 3) poses (x, y, yaw)."""
    poses = np.asarray(poses, float)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must be (N, 3), got {poses.shape}")
    stamps = np.arange(len(poses), dtype=float) if timestamps is None else np.asarray(timestamps, float)
    if stamps.shape != (len(poses),):
        raise ValueError(f"{len(stamps)} timestamps for {len(poses)} poses")
    if np.any(~(np.diff(stamps) > 0)):
        raise ValueError("timestamps must increase strictly (read_tum would refuse the file)")
    half = poses[:, 2] / 2.0
    zero = np.zeros(len(poses))
    rows = np.column_stack([stamps, poses[:, 0], poses[:, 1], zero, zero, zero, np.sin(half), np.cos(half)])
    return "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in rows)


def write_tum(path: str | Path, poses: np.ndarray, timestamps: np.ndarray | None = None) -> None:
    """`poses` (and their timestamps, default 0, 1, ...) as the TUM file `path`."""
    Path(path).write_text(format_tum(poses, timestamps))


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (N,), poses (N, 3) as x, y, yaw) of a TUM file; the yaw is that of the full
    quaternion (so files from other tools read too), z is dropped. Timestamps must increase
    strictly: an estimate is paired with its reference by them, so a repeated or earlier one
    would pair poses wrongly."""
    path = str(path)
    stamps: list[float] = []
    poses: list[list[float]] = []
    previous = 0
    for lineno, tokens in read_lines(path):
        r = record(tokens, FIELDS, path=path, line=lineno, tag="TUM pose")
        v = r.numbers(FIELDS)
        if stamps and not v["timestamp"] > stamps[-1]:
            raise r.error(f"timestamp {v['timestamp']!r} does not follow {stamps[-1]!r} of line {previous} "
                          "(timestamps must increase)")
        q = np.array([v["qx"], v["qy"], v["qz"], v["qw"]])
        scale = float(np.max(np.abs(q)))  # normalised in two steps: no overflow, no underflow
        if scale == 0.0:
            raise r.error("the quaternion is zero")
        q = q / scale
        qx, qy, qz, qw = q / np.linalg.norm(q)
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        stamps.append(v["timestamp"])
        poses.append([v["x"], v["y"], yaw])
        previous = lineno
    if not stamps:
        raise DataError("no pose line", path=path)
    return np.array(stamps), np.array(poses)
