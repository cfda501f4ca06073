"""The data set container every loader returns and every runner consumes."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from collections.abc import Iterator
from typing import Any

import numpy as np

from estimators import Estimator, Observation, Odometry
from estimators.feeding import feed
from estimators.messages import PRIOR_COV


@dataclass(frozen=True)
class Step:
    """One odometry step and the observations made at the pose it reaches."""

    odometry: Odometry
    observations: tuple[Observation, ...] = ()


@dataclass(frozen=True)
class Dataset:
    """A whole run: the prior on the first pose, then `steps`.

    truth: (T + 1, 3) true poses (x, y, theta) or None; landmarks_truth: id -> (2,) or None;
    initial_observations: made at the first pose, before any step.
    meta: what a loader keeps beyond the stream (e.g. DLR image names, observation quality,
    counts of skipped lines); never seen by an estimator, not part of `stream_hash`.
    """

    name: str
    steps: tuple[Step, ...]
    truth: np.ndarray | None = None
    landmarks_truth: dict[int, np.ndarray] | None = None
    prior_pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    prior_cov: np.ndarray = field(default_factory=PRIOR_COV.copy)
    initial_observations: tuple[Observation, ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.truth is not None and np.shape(self.truth) != (len(self.steps) + 1, 3):
            raise ValueError(
                f"{self.name}: truth has shape {np.shape(self.truth)}, "
                f"expected ({len(self.steps) + 1}, 3)"
            )

    def feed(self, estimator: Estimator) -> Iterator[int]:
        """`estimators.feeding.feed` of this data set: yields k once step k is fused (0 after
        the reset and the initial observations)."""
        return feed(estimator, self.prior_pose, self.prior_cov, self.initial_observations,
                    ((s.odometry, s.observations) for s in self.steps))

    def drive(self, estimator: Estimator) -> Estimator:
        """Feed the whole data set to `estimator`; returns it."""
        for _ in self.feed(estimator):
            pass
        return estimator

    @property
    def n_observations(self) -> int:
        return len(self.initial_observations) + sum(len(s.observations) for s in self.steps)

    def landmark_ids(self) -> set[int]:
        ids = {o.landmark for o in self.initial_observations}
        for s in self.steps:
            ids.update(o.landmark for o in s.observations)
        return ids

    def stream_hash(self) -> str:
        """A short SHA-256 of every number an estimator sees: equal hashes, equal inputs."""
        h = hashlib.sha256()
        h.update(np.asarray(self.prior_pose, float).tobytes())
        h.update(np.asarray(self.prior_cov, float).tobytes())

        def add_observations(obs: tuple[Observation, ...]) -> None:
            h.update(len(obs).to_bytes(4, "little"))
            for o in obs:
                h.update(o.landmark.to_bytes(8, "little", signed=True))
                h.update(o.xy.tobytes())
                h.update(o.cov.tobytes())

        add_observations(self.initial_observations)
        for s in self.steps:
            h.update(s.odometry.delta.tobytes())
            h.update(s.odometry.cov.tobytes())
            add_observations(s.observations)
        return h.hexdigest()[:16]
