"""The observation stream of a whole route: every pose rendered and run through the front-end
(`bench.frontend.pipeline`), materialised once per configuration.

Each frame's image noise is seeded by (seed, frame), so the stream is built in parallel chunks
of frames with the same result. The whole stream is cached on disk (`bench.frontend.stream_cache`)
under the SHA-256 of everything that shapes it (world, route, odometry, light, filter, seed,
camera, settings and CODE_VERSION) and reported with that hash, so two runs are comparable only
when it matches.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from bench.core.dataset import SCORE_META, Dataset, StepArrays, observation_columns
from bench.core.errors import DataError
from bench.core import engine
from bench.frontend.pipeline import FEATURES, MIN_CIRCLE_SCORE, CircleScore, StreamConfig, process_frame
from bench.frontend.stream_cache import load_stream, save_stream
from bench.sim.render import World, render
from estimators import Observation, Odometry

CODE_VERSION = "frontend-10"  # bump when anything that changes a stream's numbers changes
DEFAULT_CACHE = Path(".cache") / "streams"
CLUTTER_SUFFIX = "+clutter"  # a data set's name when it holds the clutter too
EXPOSURE_STREAM = 2**32 - 1  # the exposure draw's seed, beside the per-frame ones (seed, t)


@dataclass(frozen=True, eq=False)
class Stream:
    """Per pose (T + 1) the sightings made there: an observation of every detection with a
    floor point, in the detector's order, its landmark the true id or -1 for clutter; per pose
    the counts (detections, matched, clutter, missed); the configuration hash; `features` (S, F),
    what the detector knew of each sighting (`FEATURES`, the sightings one after the other), from
    which `CircleScore` rates it; whether it came from the cache. `observations` are the
    identified sightings, what the given ids hand an estimator (the ground-truth gate)."""

    sightings: tuple[tuple[Observation, ...], ...]
    counts: np.ndarray
    config_hash: str
    features: np.ndarray
    cached: bool = False

    @cached_property
    def observations(self) -> tuple[tuple[Observation, ...], ...]:
        """Per pose the sightings of true landmarks (clutter removed by the truth)."""
        return tuple(tuple(o for o in seen if o.landmark >= 0) for seen in self.sightings)

    @cached_property
    def rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The observations made after the first pose as the columns of `StepArrays`: starts,
        landmarks, xy, covs (made once: every Monte Carlo seed's data set shares them)."""
        return _rows(self.observations[1:])

    def scored(self, score: CircleScore, min_score: float | None
               ) -> tuple[tuple[tuple[Observation, ...], ...], tuple[np.ndarray, ...], dict]:
        """Per pose the sightings `score` passes at `min_score` (`CircleScore.passes`; None:
        every sighting), clutter included: what an association stage is handed; with their
        `rows` after the first pose and what the score set aside (a data set's SCORE_META), each
        made once: every Monte Carlo seed's data set shares them."""
        key = (score, min_score)
        if key not in self._scored:
            keep = (np.ones(len(self.features), bool) if min_score is None
                    else score.passes(self.features, min_score))
            passed = iter(keep.tolist())
            kept = tuple(tuple(o for o in seen if next(passed)) for seen in self.sightings)
            circle = np.array([o.landmark >= 0 for seen in self.sightings for o in seen], bool)
            reach = None if min_score is None or np.isinf(score.unrefined_range) else score.unrefined_range
            aside = {"min_score": min_score, "unrefined_range": reach, "circles set aside": int(np.sum(circle & ~keep)),
                     "clutter set aside": int(np.sum(~circle & ~keep))}
            self._scored[key] = (kept, _rows(kept[1:]), aside)
        return self._scored[key]

    @cached_property
    def _scored(self) -> dict:
        return {}

    def totals(self) -> dict[str, int]:
        names = ("detections", "matched", "clutter", "missed")
        return {n: int(v) for n, v in zip(names, self.counts.sum(axis=0))}


def _rows(per_pose: Sequence[Sequence[Observation]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    starts = np.concatenate([[0], np.cumsum([len(obs) for obs in per_pose], dtype=np.int64)])
    return (starts, *observation_columns([o for obs in per_pose for o in obs]))


def exposures(n: int, sd: float, rng: np.random.Generator) -> np.ndarray:
    """A slowly drifting global exposure per frame: exp of an AR(1) with stationary sd."""
    phi = 0.95
    a = np.zeros(n)
    if sd > 0 and n:
        steps = rng.normal(0.0, sd * np.sqrt(1 - phi**2), n)
        a[0] = rng.normal(0.0, sd)
        for i in range(1, n):
            a[i] = phi * a[i - 1] + steps[i]
    return np.exp(a)


def _check_route(poses: np.ndarray, odometry: Sequence[Odometry] | np.ndarray
                 ) -> np.ndarray:
    poses = np.asarray(poses, float)
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) < 1:
        raise DataError(f"route: poses must have shape (T + 1, 3), got {poses.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(poses), axis=1))
    if len(bad):
        raise DataError(f"route: pose {bad[0]} is not finite: {poses[bad[0]].tolist()}")
    if len(odometry) != len(poses) - 1:
        raise DataError(f"route: {len(poses)} poses need {len(poses) - 1} odometry steps, "
                        f"got {len(odometry)}")
    return poses


def config_hash(world: World, poses: np.ndarray, odometry, config: StreamConfig) -> str:
    """SHA-256 (hex) of everything that shapes the stream."""
    h = hashlib.sha256()
    h.update(CODE_VERSION.encode())
    h.update(world.digest())
    h.update(np.ascontiguousarray(poses, float).tobytes())
    for o in odometry:
        h.update(o.delta.tobytes())
        h.update(o.cov.tobytes())
    h.update(config.hash_text().encode())
    return h.hexdigest()


def build_stream(world: World, poses: np.ndarray, odometry, config: StreamConfig = StreamConfig(),
                 cache_dir: Path | str | None = DEFAULT_CACHE, quiet: bool = False,
                 workers: int | None = None) -> Stream:
    """Render every pose of the route, run the front-end, cache and return the stream.

    poses (T + 1, 3) are the true poses, odometry the T steps between them (only hashed here;
    `to_dataset` pairs them with the observations). cache_dir None disables the cache. A stream
    to build is split into `workers` chunks of frames built in parallel processes (default: one
    per CPU; 1 builds in this process); the result does not depend on it.
    """
    poses = _check_route(poses, odometry)
    digest = config_hash(world, poses, odometry, config)
    path = None if cache_dir is None else Path(cache_dir) / f"{digest[:32]}.npz"
    damaged: list[str] = []
    stored = None if path is None else load_stream(path, digest, len(poses), CODE_VERSION, damaged)
    for note in damaged:
        print(f"observation stream cache: {note}", file=sys.stderr)
    if stored is not None:
        sightings, counts, features = stored
        stream = Stream(sightings, counts, digest, features, cached=True)
    else:
        stream = _compute(world, poses, config, digest, workers or os.cpu_count() or 1)
        if path is not None:
            save_stream(path, stream.sightings, stream.counts, stream.features, digest, CODE_VERSION)
    if not quiet:
        t = stream.totals()
        print(f"observation stream {digest[:16]} ({'cached' if stream.cached else 'built'}): "
              f"{len(poses)} frames, {t['matched']} observations, {t['clutter']} clutter, "
              f"{t['missed']} missed", file=sys.stderr)
    return stream


def frame_rng(config: StreamConfig, t: int) -> np.random.Generator:
    """The generator of frame t's image noise: seeded per frame, so any frame can be rendered
    alone (the Rerun recording shows exactly what the stream saw) and the stream can be built
    in parallel chunks with the same result."""
    return np.random.default_rng((config.seed, t))


def stream_exposures(n: int, config: StreamConfig) -> np.ndarray:
    """The exposure of each of n frames (one AR(1) draw for the whole route)."""
    return exposures(n, config.exposure_sd, np.random.default_rng((config.seed, EXPOSURE_STREAM)))


def render_frame(world: World, pose: np.ndarray, t: int, config: StreamConfig, exposure: float):
    """Frame t of a route as the stream renders it."""
    return render(world, pose, config.light, frame_rng(config, t), exposure=float(exposure), camera=config.camera,
                  psf=config.psf)


def _compute_chunk(world: World, poses: np.ndarray, config: StreamConfig, start: int,
                   exposure: np.ndarray) -> tuple[list[tuple[Observation, ...]], np.ndarray, list[np.ndarray]]:
    """Frames start, start + 1, ... of the route (one per pose given) through the front-end."""
    observations, features = [], []
    counts = np.zeros((len(poses), 4), dtype=np.int64)
    for i, pose in enumerate(poses):
        frame = render_frame(world, pose, start + i, config, exposure[i])
        result = process_frame(frame.image, pose, world, frame.landmark_ids, frame.landmark_px, config)
        n_det = len(result.detections)
        n_obs = len(result.observations)
        counts[i] = (n_det, n_obs, n_det - n_obs, result.missed)
        observations.append(result.sightings)
        features.append(result.features)
    return observations, counts, features


def _compute(world: World, poses: np.ndarray, config: StreamConfig, digest: str, workers: int) -> Stream:
    exposure = stream_exposures(len(poses), config)
    bounds = np.linspace(0, len(poses), max(1, min(workers, len(poses))) + 1).astype(int)
    chunks = [(world, poses[a:b], config, int(a), exposure[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    if engine.inline(len(chunks)):
        parts = [_compute_chunk(*chunk) for chunk in chunks]
    else:
        with engine.lease(len(chunks)) as runner:
            parts = list(runner.map(_compute_chunk, *zip(*chunks)))
    observations = [obs for part_obs, _, _ in parts for obs in part_obs]
    features = np.concatenate([f for _, _, part in parts for f in part]).reshape(-1, len(FEATURES))
    return Stream(tuple(observations), np.concatenate([c for _, c, _ in parts]), digest, features)


def to_dataset(stream: Stream, poses: np.ndarray, deltas: np.ndarray, odometry_cov: np.ndarray, world: World,
               name: str = "simulated", clutter: bool = False, min_score: float | None = MIN_CIRCLE_SCORE,
               score: CircleScore = CircleScore()) -> Dataset:
    """The stream as a Dataset for the runner: observations at pose 0 are the initial ones,
    step t pairs odometry delta t (`deltas` (T, 3); `odometry_cov` (3, 3) or one per step) with
    the observations at pose t + 1. Its steps are `StepArrays` (a data set sent to many workers:
    the building's pickle in 4 ms, not 470 as messages, and unpickle in 5 ms, not 210).
    With `clutter`, the sightings `score` passes at `min_score` (`CircleScore.passes`; None:
    every one), clutter included with the landmark id -1: the input of an association stage
    (`bench.core.association`), never of an estimator fed the ids; its meta[SCORE_META]
    says how many circles' and clutter's sightings the score set aside."""
    poses = _check_route(poses, deltas)
    if clutter:
        seen, rows, aside = stream.scored(score, min_score)
        meta = {SCORE_META: dict(aside)}
    else:
        seen, rows, meta = stream.observations, stream.rows, {}
    steps = StepArrays(deltas, np.broadcast_to(odometry_cov, (len(deltas), 3, 3)), *rows)
    return Dataset(
        name=f"{name}{CLUTTER_SUFFIX if clutter else ''} [{stream.config_hash[:16]}]",
        steps=steps,
        truth=poses,
        landmarks_truth={int(i): p for i, p in zip(world.ids, world.landmarks)},
        prior_pose=poses[0].copy(),
        initial_observations=seen[0],
        meta=meta,
    )
