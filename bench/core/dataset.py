"""The data set container every loader returns and every runner consumes.

A data set's steps are any `Sequence[Step]`: a tuple of them, or, for a long file, `StepArrays`,
which holds every number in a few arrays and makes each step's messages when it is read (an
Odometry costs 435 bytes as an object and 96 as numbers, an Observation 390 and 56: a step with
three sightings about 1.8 KB as objects, 270 bytes as arrays).
`StepsBuilder` gathers them step by step, as a loader reads its file.
"""

from __future__ import annotations

import hashlib
from array import array
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, TypeVar, overload

import numpy as np

from estimators import Estimator, Observation, Odometry
from estimators.feeding import feed
from estimators.messages import PRIOR_COV

Message = TypeVar("Message", Odometry, Observation)


@dataclass(frozen=True)
class Step:
    """One odometry step and the observations made at the pose it reaches."""

    odometry: Odometry
    observations: tuple[Observation, ...] = ()


def _checked(message: type[Message], **values: np.ndarray) -> Message:
    """A `message` holding `values` as they are, its constructor's checks not repeated: only for
    values that `StepArrays` checked by the same rules, a whole column at once (a constructor
    takes 37 us a message, 30 s for every pass over 200,000 steps of four messages)."""
    made = object.__new__(message)
    for name, value in values.items():
        object.__setattr__(made, name, value)
    return made


def _check_covariances(name: str, covs: np.ndarray) -> None:
    """The rules of a message's covariance (`estimators.messages`), for a stack of them: finite,
    symmetric (exactly: a message stores its matrix symmetrised) and positive definite."""
    if not np.all(np.isfinite(covs)):
        raise ValueError(f"{name}: contains a non-finite number")
    if not np.array_equal(covs, np.swapaxes(covs, -1, -2)):
        raise ValueError(f"{name}: not symmetric")
    try:
        np.linalg.cholesky(covs)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name}: not positive definite") from None


def observation_columns(observations: Sequence[Observation]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (N,) landmark ids, (N, 2) xy and (N, 2, 2) covariances of `observations`: the columns
    `checked_observations` makes them again from."""
    return (np.array([o.landmark for o in observations], np.int64).reshape(-1),
            np.array([o.xy for o in observations], float).reshape(-1, 2),
            np.array([o.cov for o in observations], float).reshape(-1, 2, 2))


def checked_observations(landmarks: np.ndarray, xy: np.ndarray, covs: np.ndarray, what: str) -> list[Observation]:
    """The observations of these columns ((N,) ids, (N, 2), (N, 2, 2)), checked a column at once
    by the rules of `Observation`'s constructor (covariances exactly symmetric, as it stores them):
    equal, to the bit, to what it would make of them, at a tenth of its cost (ValueError, naming
    `what`, if a rule fails)."""
    n = len(landmarks)
    landmarks = _read_only(landmarks, np.int64, (n,), f"{what}: landmarks")
    xy, covs = _read_only(xy, float, (n, 2), f"{what}: xy"), _read_only(covs, float, (n, 2, 2), f"{what}: covs")
    if not np.all(np.isfinite(xy)):
        raise ValueError(f"{what}: an xy contains a non-finite number")
    _check_covariances(f"{what}: covs", covs)
    return [_checked(Observation, landmark=int(i), xy=p, cov=c) for i, p, c in zip(landmarks, xy, covs)]


Item = TypeVar("Item")


class ArrayRows(Sequence[Item]):
    """A read-only sequence whose items are made from arrays when read (`_item(k)`, 0 <= k <
    len); equal to any sequence of equal items, a tuple included; a slice is a tuple."""

    __slots__ = ()

    def _item(self, k: int) -> Item:
        raise NotImplementedError

    @overload
    def __getitem__(self, k: int) -> Item: ...

    @overload
    def __getitem__(self, k: slice) -> tuple[Item, ...]: ...

    def __getitem__(self, k: int | slice) -> Item | tuple[Item, ...]:
        if isinstance(k, slice):
            return tuple(self._item(i) for i in range(*k.indices(len(self))))
        if not -len(self) <= k < len(self):
            raise IndexError(f"item {k} of {len(self)}")
        return self._item(k % len(self))

    def __iter__(self) -> Iterator[Item]:
        return (self._item(k) for k in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence):
            return NotImplemented
        return len(self) == len(other) and all(a == b for a, b in zip(self, other))

    __hash__ = None  # type: ignore[assignment]


def _read_only(value, dtype, shape: tuple[int, ...], what: str) -> np.ndarray:
    """`value` as a read-only array of `dtype` and `shape` (not copied if it is one already)."""
    arr = np.asarray(value, dtype=dtype)
    if arr.shape != shape:
        raise ValueError(f"{what}: shape {arr.shape}, expected {shape}")
    arr.flags.writeable = False
    return arr


def _check_starts(starts: np.ndarray, n: int, what: str) -> None:
    if starts[0] != 0 or starts[-1] != n or np.any(np.diff(starts) < 0):
        raise ValueError(f"{what}: not an increasing index of {n} rows from 0")


@dataclass(frozen=True, eq=False)
class StepArrays(ArrayRows[Step]):
    """T steps as arrays: odometry `deltas` (T, 3) and `odometry_covs` (T, 3, 3); the
    observations of every step one after the other, `landmarks` (N,) int ids, `xy` (N, 2),
    `covs` (N, 2, 2), step k's (0-based) being rows starts[k]:starts[k + 1] (`starts` (T + 1,)).

    Checked when made (and when unpickled) by the rules every message's constructor applies, and
    made read-only, so that item k is the Step of messages equal, to the bit, to those the
    constructors would make of the same numbers, without checking them again."""

    deltas: np.ndarray
    odometry_covs: np.ndarray
    starts: np.ndarray
    landmarks: np.ndarray
    xy: np.ndarray
    covs: np.ndarray

    def __post_init__(self) -> None:
        t, n = len(self.deltas), len(self.landmarks)
        shapes = {"deltas": (t, 3), "odometry_covs": (t, 3, 3), "starts": (t + 1,), "landmarks": (n,),
                  "xy": (n, 2), "covs": (n, 2, 2)}
        for name, shape in shapes.items():
            dtype = np.int64 if name in ("starts", "landmarks") else float
            object.__setattr__(self, name, _read_only(getattr(self, name), dtype, shape, f"StepArrays.{name}"))
        _check_starts(self.starts, n, "StepArrays.starts")
        if not (np.all(np.isfinite(self.deltas)) and np.all(np.isfinite(self.xy))):
            raise ValueError("StepArrays: a delta or an xy contains a non-finite number")
        _check_covariances("StepArrays.odometry_covs", self.odometry_covs)
        _check_covariances("StepArrays.covs", self.covs)

    def __reduce__(self):  # unpickled through __post_init__: checked and read-only again
        return type(self), tuple(getattr(self, f.name) for f in fields(self))

    def __len__(self) -> int:
        return len(self.deltas)

    def _item(self, k: int) -> Step:
        rows = range(self.starts[k], self.starts[k + 1])
        return Step(_checked(Odometry, delta=self.deltas[k], cov=self.odometry_covs[k]),
                    tuple(_checked(Observation, landmark=int(self.landmarks[j]), xy=self.xy[j], cov=self.covs[j])
                          for j in rows))


@dataclass(frozen=True, eq=False)
class RaggedRows(ArrayRows[tuple[float, ...]]):
    """Rows of numbers of differing lengths in one array, row k `values[starts[k]:starts[k + 1]]`
    (a tuple of floats when read): a loader's number per observation, such as the DLR quality,
    indexed by `StepArrays.starts`."""

    values: np.ndarray
    starts: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", _read_only(self.values, float, (len(self.values),), "RaggedRows.values"))
        object.__setattr__(self, "starts", _read_only(self.starts, np.int64, (len(self.starts),), "RaggedRows.starts"))
        _check_starts(self.starts, len(self.values), "RaggedRows.starts")

    def __reduce__(self):
        return type(self), (self.values, self.starts)

    def __len__(self) -> int:
        return len(self.starts) - 1

    def _item(self, k: int) -> tuple[float, ...]:
        return tuple(self.values[self.starts[k]:self.starts[k + 1]].tolist())


class StepsBuilder:
    """Gathers steps as a loader reads them, into flat buffers of 8 bytes a number (no object
    per message): `step(odometry)` starts a step, `observe(observation)` adds one to it, `build()`
    makes the `StepArrays`. The messages are checked by their constructors before they come
    here; their numbers are kept exactly."""

    def __init__(self) -> None:
        self._deltas, self._odometry_covs = array("d"), array("d")
        self._xy, self._covs = array("d"), array("d")
        self._landmarks, self._starts = array("q"), array("q")

    def step(self, odometry: Odometry) -> None:
        self._starts.append(len(self._landmarks))
        self._deltas.frombytes(odometry.delta.tobytes())
        self._odometry_covs.frombytes(odometry.cov.tobytes())

    def observe(self, observation: Observation) -> None:
        if not self._starts:
            raise ValueError("an observation before the first step (it belongs to the initial observations)")
        self._landmarks.append(observation.landmark)
        self._xy.frombytes(observation.xy.tobytes())
        self._covs.frombytes(observation.cov.tobytes())

    def __len__(self) -> int:
        return len(self._starts)

    def build(self) -> StepArrays:
        """The steps gathered (the buffers are shared, not copied: the builder is done)."""
        self._starts.append(len(self._landmarks))
        arrays = (np.frombuffer(self._deltas, float).reshape(-1, 3),
                  np.frombuffer(self._odometry_covs, float).reshape(-1, 3, 3),
                  np.frombuffer(self._starts, np.int64), np.frombuffer(self._landmarks, np.int64),
                  np.frombuffer(self._xy, float).reshape(-1, 2), np.frombuffer(self._covs, float).reshape(-1, 2, 2))
        return StepArrays(*arrays)


# The meta key of a data set whose detections a front-end's circle score has sorted: what the score
# set aside ({"min_score", "unrefined_range" (m, None: none), "circles set aside", "clutter set aside"});
# an association stage reads
# it (`bench.core.association.made_at_once`), so `Dataset.stream_hash` hashes it with the numbers.
SCORE_META = "circle score"


@dataclass(frozen=True)
class Dataset:
    """A whole run: the prior on the first pose, then `steps` (a tuple, or `StepArrays`).

    truth: (T + 1, 3) true poses (x, y, theta) or None; landmarks_truth: id -> (2,) or None;
    initial_observations: made at the first pose, before any step.
    meta: what a loader keeps beyond the stream (e.g. DLR image names, observation quality,
    counts of skipped lines); never seen by an estimator, not part of `stream_hash`, but for
    SCORE_META, which the association stage acts on.
    """

    name: str
    steps: Sequence[Step]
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

    def with_observations(self, change: Callable[[Sequence[Observation]], Sequence[Observation]],
                          name: str | None = None) -> Dataset:
        """This data set with each step's observations (and the initial ones) replaced by
        `change` of them, in step order, odometry and truth kept (renamed `name` if given). Its
        meta, side information per observation, is left out: it would no longer match."""
        built = StepsBuilder()
        initial = tuple(change(self.initial_observations))
        for step in self.steps:
            built.step(step.odometry)
            for o in change(step.observations):
                built.observe(o)
        return replace(self, name=self.name if name is None else name, steps=built.build(),
                       initial_observations=initial, meta={})

    def identified(self) -> Dataset:
        """This data set without its clutter (observations of ids < 0, as a stream that keeps it
        has them): what the given ids hand an estimator, and what its batch reference is solved
        on; itself when it has none."""
        if min(self.landmark_ids(), default=0) >= 0:
            return self
        return self.with_observations(lambda observations: [o for o in observations if o.landmark >= 0])

    def stream_hash(self) -> str:
        """A short SHA-256 of every number an estimator sees (and of SCORE_META, which an
        association stage acts on): equal hashes, equal inputs."""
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
        if SCORE_META in self.meta:  # it decides how an association stage makes landmarks
            h.update(repr(sorted(self.meta[SCORE_META].items())).encode())
        return h.hexdigest()[:16]
