"""The observation stream's cache on disk: one .npz per configuration hash, read without pickle,
written to a temporary file that is then renamed into place."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.core.errors import DataError
from estimators import Observation

PerPose = tuple[tuple[Observation, ...], ...]


def save_stream(path: Path, observations: PerPose, counts: np.ndarray, config_hash: str) -> None:
    """Write a stream (its observations per pose, its counts per pose, its hash) to `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    step = [t for t, obs in enumerate(observations) for _ in obs]
    flat = [o for obs in observations for o in obs]
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        step=np.array(step, dtype=np.int64),
        landmark=np.array([o.landmark for o in flat], dtype=np.int64),
        xy=np.array([o.xy for o in flat], float).reshape(-1, 2),
        cov=np.array([o.cov for o in flat], float).reshape(-1, 2, 2),
        counts=counts,
        config_hash=np.array(config_hash),
    )
    tmp.replace(path)


def load_stream(path: Path, digest: str, n_poses: int) -> tuple[PerPose, np.ndarray]:
    """The observations and counts per pose stored at `path`, checked to be the stream of
    configuration `digest` with n_poses frames (else a DataError naming the file)."""
    try:
        with np.load(path) as z:
            step, landmark, xy, cov = z["step"], z["landmark"], z["xy"], z["cov"]
            counts, stored = z["counts"], str(z["config_hash"])
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(f"unreadable stream cache ({exc}); delete it", path=str(path)) from None
    if stored != digest or len(counts) != n_poses:
        raise DataError(f"stream cache is for another configuration ({stored[:16]}); delete it",
                        path=str(path))
    per_step: list[list[Observation]] = [[] for _ in range(n_poses)]
    for t, lid, p, c in zip(step, landmark, xy, cov):
        per_step[int(t)].append(Observation(int(lid), p, c))
    return tuple(tuple(o) for o in per_step), counts
