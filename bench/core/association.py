"""The association stage (issue 14): between a frame's detections and the estimator. The
estimator's landmarks are predicted (`predicted`, cross terms included) and an associator
(`associators.nearest_neighbour`, `associators.jcbb`, a plug-in) pairs the detections with
them; a detection that no landmark explains, and that lies near none (`NEW_GATE`: there it is
ambiguous), starts a landmark. By the tentative rule it becomes one only once seen `confirm`
times near the same place within `expire` frames of each other, so that clutter seen once never
does (the sighting that confirms it is fed to the estimator, the earlier ones are not: on the
building that costs the filters dearly, see the README). Made at once (`at_once`: where the
front-end's circle score has set the clutter aside) it is fed to the estimator from its first
sighting, and is map only once seen `confirm` times, each within `expire` frames of the last;
one not seen again in time is abandoned: never predicted again, never map (the estimator keeps
it, unobserved). Until it is map, a detection inside its wide gate and no other landmark's is
paired with it even where the associator's gate turned it down (the second look: one sighting
placed it, perhaps badly). The truth (a detection's ground-truth id, -1 for clutter) is used
for scoring only (`Scoring`). `Associated` wraps an estimator so that a benchmark run feeds it
through the stage (`vslam-bench run --association`).

Landmarks made here get ids of their own, counted from 0, unrelated to the truth's.
"""

from __future__ import annotations

import functools
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from associators import Association, Detected, Predicted
from associators.gates import gate, individual
from associators.problem import NONE
from associators.registry import get
from bench.core.dataset import SCORE_META, Dataset
from bench.core.runner import named_spec
from estimators.messages import Observation
from estimators.models import inverse_observe_many, observe_many

GIVEN = "given"  # no associator: the data set's own ids, its clutter removed by them
CONFIRM = 3  # sightings that make a tentative landmark a landmark
TENTATIVE_SIGMAS = 3.0  # a detection within this many of its standard deviations (its largest), plus
TENTATIVE_SLACK = 0.05  # m for the pose's drift between sightings, of a tentative landmark is another sighting of it
EXPIRE = 10  # frames: a tentative landmark not seen again for this long is forgotten
NEW_GATE = 50.0  # squared Mahalanobis distance: an unpaired detection this near a predicted landmark
# (about 7 sigma) is ambiguous and starts nothing (or, near one not yet map, is its: the second
# look); on the building's first 200 frames it took the duplicates of 16 in 90 landmarks to 0
# (from the first sighting on) at 2.5 % of the recall
# The sensor's reach as its detections show it: a landmark is predicted only if it lies within
# the farthest range and the widest bearing any detection has had so far, with these margins
# (the pose's and the landmark's error) — a camera's field of view, a laser's half circle. No
# cap besides: a fixed 15 m one left a quarter of Victoria Park's detections (to 20.7 m) with
# nothing predicted, and every tree seen again from afar a duplicate.
RANGE_MARGIN = 1.0  # m
BEARING_MARGIN = 0.2  # rad


@dataclass
class _Tentative:
    xy: np.ndarray  # world frame, the mean of its sightings
    last: int  # frame
    truths: list[int]  # the ground-truth ids of its sightings, one per sighting (scoring only)

    @property
    def seen(self) -> int:
        return len(self.truths)


@dataclass
class Scoring:
    """How the associations of a run went against the truth. A landmark made here stands for
    the true landmark (or clutter, -1) most of its detections came from, those that made it and
    those paired with it (its identity: a first sighting of a circle the truth calls clutter, at
    its rim or half out of view, does not make the landmark clutter's). A detection paired with
    a landmark is correct when its true id is the landmark's identity; recall's denominator: the
    detections of a true landmark made after a landmark standing for it was made."""

    pairs: list[tuple[int, int]] = field(default_factory=list)  # (landmark, true id) per detection paired
    drawn: list[tuple[int, float, float, float, float]] = field(default_factory=list)  # per pair, in the same
    # order: (frame, the detection's x, y, the landmark's predicted x, y), world frame, as the estimator placed them
    sightings: list[tuple[int, int]] = field(default_factory=list)  # (frame, true id) per detection of a true landmark
    made: dict[int, tuple[int, list[int]]] = field(default_factory=dict)  # landmark -> (frame, the truths that made it)
    seconds: list[float] = field(default_factory=list)  # the associator's time, per frame with detections
    exhausted: int = 0  # frames whose search stopped at its budget
    merge_count: int = CONFIRM  # a landmark is two merged when another true one is paired with it this often
    unconfirmed: set[int] = field(default_factory=set)  # landmarks made at once, not (yet) map: not counted as map

    def _counts(self) -> dict[int, Counter]:
        """Per landmark made, how often each true id (-1 clutter) made it or was paired with it."""
        counts = {lid: Counter(truths) for lid, (_, truths) in self.made.items()}
        for lid, t in self.pairs:
            counts.setdefault(lid, Counter())[t] += 1
        return counts

    @staticmethod
    def _identities(counts: dict[int, Counter], made: dict) -> dict[int, int]:
        return {lid: min(c, key=lambda t: (-c[t], t)) for lid, c in counts.items() if lid in made}

    def identities(self) -> dict[int, int]:
        """Landmark -> the true id (-1 clutter) it stands for: its detections' most common (the
        lower id on a tie)."""
        return self._identities(self._counts(), self.made)

    def _correct(self, who: dict[int, int]) -> int:
        return sum(1 for lid, t in self.pairs if t != NONE and who.get(lid, NONE) == t)

    def _findable(self, who: dict[int, int]) -> int:
        first: dict[int, int] = {}
        for lid, t in who.items():
            if t != NONE:
                first[t] = min(first.get(t, self.made[lid][0]), self.made[lid][0])
        return sum(1 for frame, t in self.sightings if t in first and frame > first[t])

    def _merged(self, counts: dict[int, Counter], who: dict[int, int]) -> set[int]:
        return {lid for lid, c in counts.items()
                if lid in who and any(n >= self.merge_count for t, n in c.items() if t not in (NONE, who[lid]))}

    @property
    def paired(self) -> int:
        return len(self.pairs)

    @property
    def correct(self) -> int:
        return self._correct(self.identities())

    @property
    def findable(self) -> int:
        return self._findable(self.identities())

    @property
    def precision(self) -> float | None:
        return self.summary()["precision"]

    @property
    def recall(self) -> float | None:
        return self.summary()["recall"]

    @property
    def from_clutter(self) -> int:
        """Landmarks made from clutter."""
        return self.summary()["from_clutter"]

    @property
    def duplicated(self) -> int:
        """Landmarks beyond the first standing for the same true landmark."""
        return self.summary()["duplicated"]

    @property
    def merged(self) -> int:
        """Landmarks paired with a true landmark besides their identity `merge_count` times or
        more (a stray pair or two is a loss of precision, not two landmarks in one)."""
        return self.summary()["merged"]

    @property
    def one_to_one(self) -> float | None:
        """The share of the map's landmarks that match a true landmark one to one: each stands
        for a true landmark no other stands for, and is not merged (None: no map)."""
        return self.summary()["one_to_one"]

    def links(self) -> np.ndarray:
        """Every pair as a line to draw (K, 6): frame, the detection's x, y, the landmark's
        predicted x, y (world frame, by the pose estimated then) and 1 where it is correct (its
        true id is the landmark's identity), else 0."""
        who = self.identities()
        right = [float(t != NONE and who.get(lid, NONE) == t) for lid, t in self.pairs]
        return np.column_stack([np.array(self.drawn, float).reshape(-1, 5), right]) if right else np.zeros((0, 6))

    def summary(self) -> dict[str, float | int | None]:
        """The score as plain numbers (a run's `association`, its reports): with the associator's
        median and 99th-percentile milliseconds per frame and the frames it ran out of budget.
        The identities are worked out once for all of them."""
        counts = self._counts()
        who = self._identities(counts, self.made)
        correct, findable, paired = self._correct(who), self._findable(who), self.paired
        mapped = {lid: t for lid, t in who.items() if lid not in self.unconfirmed}  # the map: what is counted
        standing = [t for t in mapped.values() if t != NONE]
        merged, stand_for = self._merged(counts, mapped), Counter(standing)
        alone = sum(1 for lid, t in mapped.items() if t != NONE and stand_for[t] == 1 and lid not in merged)
        ms = 1e3 * np.asarray(self.seconds)
        return {"precision": correct / paired if paired else None, "recall": correct / findable if findable else None,
                "paired": paired, "landmarks": len(mapped), "from_clutter": len(mapped) - len(standing),
                "duplicated": len(standing) - len(set(standing)), "merged": len(merged),
                "one_to_one": alone / len(mapped) if mapped else None,
                "frames": len(ms), "median_ms": float(np.median(ms)) if len(ms) else None,
                "p99_ms": float(np.quantile(ms, 0.99)) if len(ms) else None, "exhausted": self.exhausted}


class Associating:
    """Feeds `estimator` (one with `pose()` and `predicted(ids)`) frame by frame, associating
    each frame's detections with `associate` (a name `associators.registry` knows, built-in or
    plug-in, or a function of (Predicted, Detected)); a detection left unpaired within `new_gate`
    of a predicted landmark (None: no such zone) starts no landmark, and with `second_look` is
    paired with it where that leaves no doubt and the landmark, made at once, is not yet map
    (`_second_look`). The landmarks predicted are
    those whose place (where the stage last saw them: asking a smoother for its landmarks would
    settle it) lies within the sensor's reach so far (the farthest range, the widest bearing of
    a detection, with RANGE_MARGIN and BEARING_MARGIN). `at_once`: new
    landmarks made from their first sighting (see the module docstring)."""

    def __init__(self, estimator, associate: str | Callable[[Predicted, Detected], Association] = "jcbb",
                 confirm: int = CONFIRM, expire: int = EXPIRE,
                 new_gate: float | None = NEW_GATE, at_once: bool = False, second_look: bool = True) -> None:
        if isinstance(associate, str):
            associate = get(associate)
        gate(2)  # the gates' quantiles loaded now (scipy), not inside the first frame's timing
        if confirm < 1:
            raise ValueError(f"association: confirm must be >= 1, got {confirm}")
        self.estimator, self.associate = estimator, associate
        self.confirm, self.expire = confirm, expire
        self.new_gate, self.at_once, self.second_look = new_gate, at_once, second_look
        self.tentative: list[_Tentative] = []
        self.sighted: dict[int, tuple[int, int]] = {}  # unconfirmed landmark made at once -> (sightings, last frame)
        self.frame = 0
        self.next_id = 0
        self.score = Scoring()
        self.where: dict[int, np.ndarray] = {}  # landmark -> where it was last seen (world): which to predict
        self.seen_range, self.seen_bearing = 0.0, 0.0  # the farthest and widest detection so far

    def observations(self, xy: np.ndarray, cov: np.ndarray, truth: Sequence[int] | None = None) -> list[Observation]:
        """The observations of this frame's detections (xy (n, 2) robot frame, cov (n, 2, 2)) to
        hand to the estimator's update: the ones paired with its landmarks, and those that
        confirm a tentative landmark (with a new id). `truth`: each detection's ground-truth id
        (-1 clutter), for the score only."""
        xy, cov = np.asarray(xy, float).reshape(-1, 2), np.asarray(cov, float).reshape(-1, 2, 2)
        truth = [NONE] * len(xy) if truth is None else [int(t) for t in truth]
        pose, _ = self.estimator.pose()
        if len(xy):
            self.seen_range = max(self.seen_range, float(np.max(np.hypot(xy[:, 0], xy[:, 1]))))
            self.seen_bearing = max(self.seen_bearing, float(np.max(np.abs(np.arctan2(xy[:, 1], xy[:, 0])))))
        near = self._in_view(pose)
        z, s = self.estimator.predicted(near)
        predicted, detected = Predicted(np.array(near, dtype=np.int64), z, s), Detected(xy, cov)
        start = time.perf_counter()
        found = self.associate(predicted, detected)
        if len(xy):
            self.score.seconds.append(time.perf_counter() - start)
        self.score.exhausted += int(found.exhausted)
        zone = self._zone(predicted, detected)
        paired = self._second_look(found.ids, zone, predicted.ids) if self.second_look else found.ids
        out = [Observation(lid, xy[i], cov[i]) for i, lid in enumerate(paired) if lid != NONE]
        self._score(paired, truth)
        world = inverse_observe_many(np.broadcast_to(pose, (len(xy), 3)), xy) if len(xy) else np.zeros((0, 2))
        self._draw(paired, near, z, world, pose)
        for i, lid in enumerate(paired):
            if lid != NONE:
                self.where[lid] = world[i]
                self._seen_again(lid)
                continue
            if zone[i].any():
                continue
            if self.at_once:
                made = self._make(truth[i])
                self.sighted[made] = (0, self.frame)
                self._seen_again(made)
            else:
                radius = TENTATIVE_SIGMAS * float(np.sqrt(np.linalg.eigvalsh(cov[i])[-1])) + TENTATIVE_SLACK
                made = self._sighting(world[i], radius, truth[i])
            if made is not None:
                self.where[made] = world[i]
                out.append(Observation(made, xy[i], cov[i]))
        self.tentative = [t for t in self.tentative if self.frame - t.last < self.expire]
        for lid, (_, last) in list(self.sighted.items()):  # unconfirmed and not seen again in time: abandoned
            if self.frame - last >= self.expire:
                del self.sighted[lid], self.where[lid]  # never predicted again, never map
        self.frame += 1
        return out

    def _make(self, truth: int, truths: list[int] | None = None) -> int:
        """A new landmark's id, made now from sightings of `truths` (default: this one)."""
        lid, self.next_id = self.next_id, self.next_id + 1
        self.score.made[lid] = (self.frame, truths or [truth])
        return lid

    def _seen_again(self, lid: int) -> None:
        """Count a sighting of a landmark made at once; at `confirm` sightings it is map."""
        if lid not in self.sighted:
            return
        seen = self.sighted[lid][0] + 1
        if seen >= self.confirm:
            del self.sighted[lid]
            self.score.unconfirmed.discard(lid)
        else:
            self.sighted[lid] = (seen, self.frame)
            self.score.unconfirmed.add(lid)

    def _zone(self, predicted: Predicted, detected: Detected) -> np.ndarray:
        """(n, m): whether each detection lies inside each predicted landmark's wide gate
        (`new_gate`; None: none does)."""
        if self.new_gate is None or not len(predicted.ids) or not len(detected.z):
            return np.zeros((len(detected.z), len(predicted.ids)), bool)
        return individual(predicted, detected) <= self.new_gate

    def _second_look(self, ids: Sequence[int], zone: np.ndarray, landmarks: np.ndarray) -> tuple[int, ...]:
        """`ids` with the pairs added that the wide gate leaves no doubt about: a detection left
        unpaired whose wide gate holds one landmark only, one made at once and not yet map, left
        unpaired too and inside no other unpaired detection's wide gate, is paired with it. Such
        a landmark stands where one sighting put it; the stream's errors have a heavier tail
        than its covariances say (results/calibration.md: 1.4 % beyond the 99.9 % point), and
        where its first sighting was one of them, every later one misses the pairing gate and
        the landmark is never corrected. The estimators' outlier policy weighs the pairs."""
        ids = list(ids)
        left = np.array([lid == NONE for lid in ids], bool)
        if not left.any() or not zone.any():
            return tuple(ids)
        young = np.isin(landmarks, list(self.sighted)) & ~np.isin(landmarks, [lid for lid in ids if lid != NONE])
        claims = zone[left].sum(axis=0)  # per landmark: the unpaired detections whose wide gate holds it
        for i in np.flatnonzero(left):
            (held,) = np.nonzero(zone[i])
            if len(held) == 1 and young[held[0]] and claims[held[0]] == 1:
                ids[i] = int(landmarks[held[0]])
        return tuple(ids)

    def _in_view(self, pose: np.ndarray) -> list[int]:
        """The landmarks whose last place lies within the sensor's reach so far from `pose`."""
        if not self.where:
            return []
        ids = list(self.where)
        local = observe_many(np.broadcast_to(pose, (len(ids), 3)), np.array([self.where[i] for i in ids]))
        far = np.hypot(local[:, 0], local[:, 1])
        wide = np.abs(np.arctan2(local[:, 1], local[:, 0]))
        ok = (far <= self.seen_range + RANGE_MARGIN) & (wide <= self.seen_bearing + BEARING_MARGIN)
        return [i for i, k in zip(ids, ok) if k]

    def _sighting(self, world: np.ndarray, radius: float, truth: int) -> int | None:
        """One sighting of a tentative landmark at `world` (another of the nearest one within
        `radius` m, else a new one): a new id if it is confirmed now."""
        dist = [np.hypot(*(t.xy - world)) for t in self.tentative]
        k = int(np.argmin(dist)) if dist else -1
        if k < 0 or dist[k] > radius or self.tentative[k].last == self.frame:
            self.tentative.append(_Tentative(world, self.frame, [truth]))
            k = len(self.tentative) - 1
        else:
            t = self.tentative[k]
            t.xy, t.last = (t.xy * t.seen + world) / (t.seen + 1), self.frame
            t.truths.append(truth)
        if self.tentative[k].seen < self.confirm:
            return None
        return self._make(truth, self.tentative.pop(k).truths)

    def _draw(self, paired: Sequence[int], near: list[int], z: np.ndarray, world: np.ndarray, pose: np.ndarray) -> None:
        """Each pair's line, from the detection to where its landmark was predicted (`Scoring.drawn`)."""
        at = {lid: k for k, lid in enumerate(near)}
        rows = [(i, at[lid]) for i, lid in enumerate(paired) if lid != NONE]
        if rows:
            predicted = inverse_observe_many(np.broadcast_to(pose, (len(rows), 3)), z[[k for _, k in rows]])
            self.score.drawn.extend((self.frame, *world[i], *p) for (i, _), p in zip(rows, predicted))

    def _score(self, paired: Sequence[int], truth: Sequence[int]) -> None:
        for lid, t in zip(paired, truth):
            if t != NONE:
                self.score.sightings.append((self.frame, t))
            if lid != NONE:
                self.score.pairs.append((int(lid), t))


class Associated:
    """An estimator fed through the association stage, as an estimator: update() takes the
    observations as a data set gives them (their ids the truth, for the score only) and hands
    the estimator the stage's; landmarks() names each landmark after the true one it stands for
    (`Scoring.identities`; the first made of each: those of clutter, and later duplicates, are
    left out, and counted by the score), so a run's metrics compare its map with the truth as a run on
    the given ids does. Everything else is the estimator's own (`inner`)."""

    def __init__(self, estimator, associate: str | Callable[[Predicted, Detected], Association] = "jcbb",
                 **options) -> None:
        self.inner = estimator
        self.options = dict(options)
        self._make = lambda: Associating(estimator, associate, **self.options)
        self.stage = self._make()

    def bind(self, dataset) -> None:
        """Told the data set it will be fed (the runner does, before the first step): unless
        `at_once` was given, landmarks are made at once when the front-end's circle score has
        set its clutter aside (`made_at_once`: what is left unexplained is a
        circle), else by the tentative rule (a loader's detections, synthetic clutter added)."""
        self.options.setdefault("at_once", made_at_once(dataset))
        self.stage = self._make()
        inner = getattr(self.inner, "bind", None)
        if callable(inner):
            inner(dataset)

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

    def association_links(self) -> np.ndarray:
        """Every pair the stage made, as lines to draw (`Scoring.links`): what a recording shows."""
        return self.stage.score.links()

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        mine = self.inner.landmarks()
        named: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        unconfirmed = self.stage.score.unconfirmed
        for lid, truth in sorted(self.stage.score.identities().items()):
            if truth != NONE and truth not in named and lid in mine and lid not in unconfirmed:
                named[truth] = mine[lid]
        return named


def made_at_once(dataset: Dataset) -> bool:
    """Whether the stage makes `dataset`'s landmarks at once: where a circle score set its
    clutter aside (its meta's SCORE_META; a data set built with every detection, a loader's,
    or one with synthetic clutter added has none), else by the tentative rule."""
    return (dataset.meta.get(SCORE_META) or {}).get("min_score") is not None


def with_clutter(dataset: Dataset, share: float, seed: int = 0) -> Dataset:
    """`dataset` with synthetic clutter added: per step (and at the first pose) Poisson(share x
    its detections) sightings of id -1, uniform in range and bearing over the sensor's reach
    the data set's own detections show (their nearest and farthest range, their widest
    bearing), each with the covariance of one of that step's detections (of the data set's,
    where it has none), put among them at random places (theirs kept in order). Seeded by
    `seed`: the same data set and share give the same clutter. A data set for an association
    stage only (its -1 ids are clutter to the score; `Dataset.with_observations`)."""
    if not (np.isfinite(share) and share >= 0):
        raise ValueError(f"clutter share must be >= 0, got {share}")
    everything = [*dataset.initial_observations, *(o for s in dataset.steps for o in s.observations)]
    if not everything:
        raise ValueError(f"{dataset.name}: no detections to add clutter among")
    xy = np.array([o.xy for o in everything])
    ranges, bearings = np.hypot(xy[:, 0], xy[:, 1]), np.arctan2(xy[:, 1], xy[:, 0])
    low, high, wide = float(ranges.min()), float(ranges.max()), float(np.abs(bearings).max())
    covs = np.array([o.cov for o in everything])
    rng = np.random.default_rng(seed)

    def cluttered(observations: Sequence[Observation]) -> tuple[Observation, ...]:
        k = int(rng.poisson(share * len(observations)))
        if k == 0:
            return tuple(observations)
        r, b = rng.uniform(low, high, k), rng.uniform(-wide, wide, k)
        pool = [o.cov for o in observations] or covs
        junk = [Observation(NONE, (ri * np.cos(bi), ri * np.sin(bi)), pool[j])
                for ri, bi, j in zip(r, b, rng.integers(0, len(pool), k))]
        slots = np.zeros(len(observations) + k, bool)
        slots[rng.choice(len(slots), k, replace=False)] = True  # the clutter's places; the detections keep their order
        real, fake = iter(observations), iter(junk)
        return tuple(next(fake) if is_junk else next(real) for is_junk in slots)

    return dataset.with_observations(cluttered, name=f"{dataset.name} +{share:.0%} clutter")


def _fed(factory: Callable[[], object], associate: str) -> Associated:
    return Associated(factory(), associate)


class Fed(NamedTuple):
    """A run spec of an estimator fed through the association stage, as the runner takes it
    ((name, factory, policy): `named_spec`), with what the run cache keys it by: the registry
    estimator (None for a factory handed in, which has no code fingerprint and is not cached)
    and the associator's registry name."""

    name: str
    factory: Callable[[], Associated]
    policy: str
    estimator: str | None
    associator: str


def fed_through(names: Sequence, associate: str, robust) -> list[Fed]:
    """A `Fed` spec NAME+ASSOCIATOR for each estimator of `names` (registry names, built under
    the outlier policy `robust`, which its row shows, or (name, factory) pairs) fed through the
    association stage with `associate`."""
    specs = []
    for spec in names:
        name, factory, policy = named_spec(spec, robust)
        specs.append(Fed(f"{name}+{associate}", functools.partial(_fed, factory, associate), policy,
                         spec if isinstance(spec, str) else None, associate))
    return specs
