"""The association stage (issue 14): between a frame's detections and the estimator. The
estimator's landmarks are predicted (`predicted`, cross terms included) and an associator
(`associators.nearest_neighbour`, `associators.jcbb`, a plug-in) pairs the detections with
them; a detection that no landmark explains starts a tentative landmark, which becomes map only
once seen `confirm` times near the same place within `expire` frames of each other, so that
clutter seen once never does (the sighting that confirms it is fed to the estimator, the
earlier ones are not). The truth (a detection's ground-truth id, -1 for clutter) is used for
scoring only (`Scoring`). `Associated` wraps an estimator so that a benchmark run feeds it
through the stage (`vslam-bench run --association`).

Landmarks made here get ids of their own, counted from 0, unrelated to the truth's.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from associators import Association, Detected, Predicted
from associators.problem import NONE
from associators.registry import get
from estimators.messages import Observation
from estimators.models import inverse_observe_many

CONFIRM = 3  # sightings that make a tentative landmark a landmark
TENTATIVE_SIGMAS = 3.0  # a detection within this many of its standard deviations (its largest), plus
TENTATIVE_SLACK = 0.05  # m for the pose's drift between sightings, of a tentative landmark is another sighting of it
EXPIRE = 10  # frames: a tentative landmark not seen again for this long is forgotten
REACH = 15.0  # m: landmarks farther from the pose are not predicted (none is seen that far)


@dataclass
class _Tentative:
    xy: np.ndarray  # world frame, the mean of its sightings
    seen: int
    last: int  # frame
    truth: int  # the ground-truth id of its first sighting (scoring only)


@dataclass
class Scoring:
    """How the associations of a run went against the truth. A landmark made here has the
    identity of the detection that made it (a true id, or clutter). Per detection paired with
    a landmark: correct when the landmark's identity is the detection's true id. recall's
    denominator: the detections of a true landmark that a landmark already stands for."""

    paired: int = 0
    correct: int = 0  # also recall's numerator: a correct pair is a detection found
    findable: int = 0
    made: dict[int, int] = field(default_factory=dict)  # landmark -> its identity (-1: clutter)
    truths: dict[int, set[int]] = field(default_factory=dict)  # landmark -> the true ids paired with it
    seconds: list[float] = field(default_factory=list)  # the associator's time, per frame with detections
    exhausted: int = 0  # frames whose search stopped at its budget

    @property
    def precision(self) -> float | None:
        return self.correct / self.paired if self.paired else None

    @property
    def recall(self) -> float | None:
        return self.correct / self.findable if self.findable else None

    @property
    def from_clutter(self) -> int:
        """Landmarks made from clutter."""
        return sum(1 for t in self.made.values() if t == NONE)

    @property
    def duplicated(self) -> int:
        """Landmarks beyond the first made from the same true landmark."""
        identities = [t for t in self.made.values() if t != NONE]
        return len(identities) - len(set(identities))

    @property
    def merged(self) -> int:
        """Landmarks paired with detections of more than one true landmark."""
        return sum(1 for ids in self.truths.values() if len(ids - {NONE}) > 1)

    def summary(self) -> dict[str, float | int | None]:
        """The score as plain numbers (a run's `association`, its reports): with the associator's
        median and 99th-percentile milliseconds per frame and the frames it ran out of budget."""
        ms = 1e3 * np.asarray(self.seconds)
        return {"precision": self.precision, "recall": self.recall, "paired": self.paired,
                "landmarks": len(self.made), "from_clutter": self.from_clutter, "duplicated": self.duplicated,
                "merged": self.merged, "frames": len(ms),
                "median_ms": float(np.median(ms)) if len(ms) else None,
                "p99_ms": float(np.quantile(ms, 0.99)) if len(ms) else None, "exhausted": self.exhausted}


class Associating:
    """Feeds `estimator` (one with `pose()` and `predicted(ids)`) frame by frame, associating
    each frame's detections with `associate` (a name `associators.registry` knows, built-in or
    plug-in, or a function of (Predicted, Detected)). The landmarks predicted are those last
    seen within `reach` of the pose (where the stage saw them: asking a smoother for its
    landmarks would settle it)."""

    def __init__(self, estimator, associate: str | Callable[[Predicted, Detected], Association] = "jcbb",
                 confirm: int = CONFIRM, expire: int = EXPIRE, reach: float = REACH) -> None:
        if isinstance(associate, str):
            associate = get(associate)
        if confirm < 1:
            raise ValueError(f"association: confirm must be >= 1, got {confirm}")
        self.estimator, self.associate = estimator, associate
        self.confirm, self.expire, self.reach = confirm, expire, reach
        self.tentative: list[_Tentative] = []
        self.frame = 0
        self.next_id = 0
        self.score = Scoring()
        self.where: dict[int, np.ndarray] = {}  # landmark -> where it was last seen (world): which to predict

    def observations(self, xy: np.ndarray, cov: np.ndarray, truth: Sequence[int] | None = None) -> list[Observation]:
        """The observations of this frame's detections (xy (n, 2) robot frame, cov (n, 2, 2)) to
        hand to the estimator's update: the ones paired with its landmarks, and those that
        confirm a tentative landmark (with a new id). `truth`: each detection's ground-truth id
        (-1 clutter), for the score only."""
        xy, cov = np.asarray(xy, float).reshape(-1, 2), np.asarray(cov, float).reshape(-1, 2, 2)
        truth = [NONE] * len(xy) if truth is None else [int(t) for t in truth]
        pose, _ = self.estimator.pose()
        near = [lid for lid, w in self.where.items() if np.hypot(*(w - pose[:2])) <= self.reach]
        z, s = self.estimator.predicted(near)
        start = time.perf_counter()
        found = self.associate(Predicted(np.array(near, dtype=np.int64), z, s), Detected(xy, cov))
        if len(xy):
            self.score.seconds.append(time.perf_counter() - start)
        self.score.exhausted += int(found.exhausted)
        out = [Observation(lid, xy[i], cov[i]) for i, lid in enumerate(found.ids) if lid != NONE]
        self._score(found.ids, truth)
        world = inverse_observe_many(np.broadcast_to(pose, (len(xy), 3)), xy) if len(xy) else np.zeros((0, 2))
        for i, lid in enumerate(found.ids):
            if lid != NONE:
                self.where[lid] = world[i]
                continue
            gate = TENTATIVE_SIGMAS * float(np.sqrt(np.linalg.eigvalsh(cov[i])[-1])) + TENTATIVE_SLACK
            confirmed = self._sighting(world[i], gate, truth[i])
            if confirmed is not None:
                self.where[confirmed] = world[i]
                out.append(Observation(confirmed, xy[i], cov[i]))
        self.tentative = [t for t in self.tentative if self.frame - t.last < self.expire]
        self.frame += 1
        return out

    def _sighting(self, world: np.ndarray, gate: float, truth: int) -> int | None:
        """One sighting of a tentative landmark at `world` (another of the nearest one within
        `gate` m, else a new one): a new id if it is confirmed now."""
        dist = [np.hypot(*(t.xy - world)) for t in self.tentative]
        k = int(np.argmin(dist)) if dist else -1
        if k < 0 or dist[k] > gate or self.tentative[k].last == self.frame:
            self.tentative.append(_Tentative(world, 1, self.frame, truth))
            k = len(self.tentative) - 1
        else:
            t = self.tentative[k]
            t.xy, t.seen, t.last = (t.xy * t.seen + world) / (t.seen + 1), t.seen + 1, self.frame
        if self.tentative[k].seen < self.confirm:
            return None
        made = self.tentative.pop(k)
        lid, self.next_id = self.next_id, self.next_id + 1
        self.score.made[lid] = made.truth
        self.score.truths[lid] = {made.truth}
        return lid

    def _score(self, paired: Sequence[int], truth: Sequence[int]) -> None:
        stands_for = set(self.score.made.values()) - {NONE}
        for lid, t in zip(paired, truth):
            if t != NONE and t in stands_for:
                self.score.findable += 1
            if lid == NONE:
                continue
            self.score.paired += 1
            self.score.truths.setdefault(lid, set()).add(t)
            if self.score.made.get(lid, NONE) == t != NONE:  # a landmark not made here is nobody's
                self.score.correct += 1


class Associated:
    """An estimator fed through the association stage, as an estimator: update() takes the
    observations as a data set gives them (their ids the truth, for the score only) and hands
    the estimator the stage's; landmarks() names each landmark after the true one it was made
    from (the first made of each: those made from clutter, and later duplicates, are left out,
    and counted by the score), so a run's metrics compare its map with the truth as a run on
    the given ids does. Everything else is the estimator's own (`inner`)."""

    def __init__(self, estimator, associate: str | Callable[[Predicted, Detected], Association] = "jcbb",
                 **options) -> None:
        self.inner = estimator
        self._make = lambda: Associating(estimator, associate, **options)
        self.stage = self._make()

    def __getattr__(self, name: str):  # what the runner may look for: nis, trajectory_covariances, ...
        return getattr(self.inner, name)

    def reset(self, pose, cov) -> None:
        self.inner.reset(pose, cov)
        self.stage = self._make()

    def predict(self, odometry) -> None:
        self.inner.predict(odometry)

    def update(self, observations: Sequence[Observation]) -> None:
        xy = np.array([o.xy for o in observations], float).reshape(-1, 2)
        cov = np.array([o.cov for o in observations], float).reshape(-1, 2, 2)
        self.inner.update(self.stage.observations(xy, cov, [o.landmark for o in observations]))

    def pose(self):
        return self.inner.pose()

    def trajectory(self):
        return self.inner.trajectory()

    def association_score(self) -> dict[str, float | int | None]:
        """How the associations went against the ids the data set gave (`Scoring.summary`)."""
        return self.stage.score.summary()

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        mine = self.inner.landmarks()
        named: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for lid in sorted(self.stage.score.made):
            truth = self.stage.score.made[lid]
            if truth != NONE and truth not in named and lid in mine:
                named[truth] = mine[lid]
        return named
