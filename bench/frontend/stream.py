"""The camera front-end: rendered frames -> light filter -> circles -> floor positions -> ids.

frame -> `filters.light.remove_light` (or nothing, for ablations) -> `detect_circles` ->
the circle's centre on the floor in the robot frame (the floor conic of the detected ellipse,
exact for a circle on a plane; the ellipse's own centre would be biased towards the camera)
-> the nearest true landmark within a gate, like the DLR set's ground-truth ids (detections
left over are clutter, counted and reported) -> `Observation`s whose covariance is the pixel
noise, measured on rendered frames, pushed through the back-projection's Jacobian.

Each frame's image noise is seeded by (seed, frame), so the stream is built in parallel chunks
of frames with the same result. The whole stream is materialised once per configuration,
cached on disk under the SHA-256 of everything that shapes it (world, route, odometry, light,
filter, seed, camera, settings and CODE_VERSION) and reported with that hash, so two runs are
comparable only when it matches.
"""

from __future__ import annotations

import hashlib
import os
import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from bench.sim.camera import DEFAULT_CAMERA, Camera
from bench.core.dataset import Dataset, Step
from bench.core.errors import ConfigError, DataError
from bench.core.pool import parallel_pool
from bench.sim.render import World, render
from estimators import Observation, Odometry
from estimators.models import inverse_observe_many
from filters.detection import Detection, Limits, detect_circles
from filters.light import remove_light

CODE_VERSION = "frontend-7"  # bump when anything that changes a stream's numbers changes
# Centre error of detected circles on rendered frames, 1-sigma per image axis: a + b * range
# (px, px per m of range from the camera). bench.experiments.frontend_eval's fit of the typical error per
# range bin (results/filters.md, "Range and pixel noise") gives about (0.04, 0.04) on the demo
# corridor; on the building's frames the error has a heavy tail (RMS 0.3-0.9 px from 1 to 3 m
# against medians under 0.1 px), and with (0.04, 0.04) the EKF's pose NEES was 86 on seed 0 of
# the main job, with the floor raised to 0.25 px it is 19 and its RMSE 0.50 m instead of 0.78 m.
PIXEL_SIGMA = (0.25, 0.04)
# Detections below this quality are dropped before association (0 keeps all). Measured on the
# building's frames (light 1, filter on), all detections give a mean squared Mahalanobis error
# of 67 against the truth, from a heavy tail (~1.7 % beyond 50: circles cut by glare or by the
# image edge, centres off by centimetres); keeping quality >= 0.5 brings it to 2.0 but drops 84 %
# of the observations, all beyond ~3 m. The filters' innovation gate handles the tail instead.
MIN_QUALITY = 0.0
# Detections nearer than this to the robot centre (m) are dropped: there the circles run into the
# robot's own body at the image's lower edge, and measured on the building's frames their centre
# error has a 95th percentile of 2.3 px against 0.3 px from 1.5 to 3 m.
MIN_RANGE = 1.0
# Ellipses longer than this (px, semi-major axis) are dropped: at most 0.7 % of detections, two
# merged or cut circles, with a median centre error of 3 px.
MAX_AXIS = 8.0
GATE = 0.3  # m: a detection farther than this from every true landmark is clutter
DEFAULT_CACHE = Path(".cache") / "streams"
EXPOSURE_STREAM = 2**32 - 1  # the exposure draw's seed, beside the per-frame ones (seed, t)


@lru_cache(maxsize=4)
def floor_roi(camera: Camera) -> np.ndarray:
    """Where detections may lie: the floor ahead of the robot's body within sensor range."""
    return camera.floor_roi()


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What the front-end made of one frame: every detection, where each lies on the floor
    (robot frame, NaN if above the horizon), its landmark id (-1 for clutter), and the
    observations of the matched ones."""

    detections: tuple[Detection, ...]
    floor_xy: np.ndarray
    ids: np.ndarray
    observations: tuple[Observation, ...]
    missed: int


def floor_positions(detections: list[Detection] | tuple[Detection, ...], camera: Camera
                    ) -> np.ndarray:
    """The perspective-correct floor point (robot frame) of each detected circle (N, 2); NaN
    where the ellipse has no floor circle in view (across the horizon, degenerate)."""
    out = np.full((len(detections), 2), np.nan)
    for i, d in enumerate(detections):
        try:
            xy = camera.ellipse_centre_on_floor(d.centre, d.axes, d.angle)
        except np.linalg.LinAlgError:
            continue
        _, ok = camera.project(xy)
        if ok[0]:
            out[i] = xy
    return out


def associate(world_xy: np.ndarray, world: World, gate: float = GATE) -> np.ndarray:
    """The id of the nearest true landmark within `gate` of each point (N, 2), -1 if none;
    when two points claim one landmark the nearer keeps it and the other becomes clutter."""
    ids = np.full(len(world_xy), -1, dtype=int)
    if len(world_xy) == 0 or len(world.landmarks) == 0:
        return ids
    d = np.linalg.norm(world_xy[:, None, :] - world.landmarks[None, :, :], axis=2)
    d = np.where(np.isfinite(d), d, np.inf)
    nearest = np.argmin(d, axis=1)
    best = d[np.arange(len(world_xy)), nearest]
    taken: set[int] = set()
    for i in np.argsort(best):
        if best[i] <= gate and nearest[i] not in taken:
            taken.add(int(nearest[i]))
            ids[i] = int(world.ids[nearest[i]])
    return ids


def pixel_sigma(xy: np.ndarray, camera: Camera, model: tuple[float, float] = PIXEL_SIGMA
                ) -> np.ndarray:
    """The centre error (px, 1-sigma per image axis) of circles at floor points xy (N, 2):
    model (a, b) is a + b * their range from the camera's foot point."""
    reach = np.hypot(xy[:, 0] - camera.mount_forward, xy[:, 1])
    return model[0] + model[1] * reach


def observation_covariance(xy: np.ndarray, camera: Camera,
                           model: tuple[float, float] = PIXEL_SIGMA) -> np.ndarray:
    """(N, 2, 2) covariance of floor points xy (N, 2) in the robot frame: the isotropic pixel
    error of `pixel_sigma` at their image, through the back-projection's Jacobian."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    uv, _ = camera.project(xy)
    var = pixel_sigma(xy, camera, model) ** 2
    return camera.backproject_covariance(uv, var[:, None, None] * np.eye(2))


@dataclass(frozen=True)
class StreamConfig:
    """Everything besides the world, route and odometry that shapes an observation stream."""

    light: float = 1.0
    use_filter: bool = True
    seed: int = 0
    exposure_sd: float = 0.08  # log-exposure standard deviation (slow AR(1) drift)
    camera: Camera = DEFAULT_CAMERA
    limits: Limits = field(default_factory=lambda: Limits(min_quality=MIN_QUALITY, max_axis=MAX_AXIS))
    gate: float = GATE
    pixel_model: tuple[float, float] = PIXEL_SIGMA
    min_range: float = MIN_RANGE

    def __post_init__(self) -> None:
        if not (np.isfinite(self.light) and self.light >= 0):
            raise ConfigError(f"StreamConfig.light: must be >= 0, got {self.light}")
        if not (np.isfinite(self.exposure_sd) and self.exposure_sd >= 0):
            raise ConfigError(f"StreamConfig.exposure_sd: must be >= 0, got {self.exposure_sd}")


def process_frame(image: np.ndarray, pose: np.ndarray, world: World, visible_ids: np.ndarray,
                  config: StreamConfig = StreamConfig()) -> FrameResult:
    """One frame through the front-end as `config` sets it (its light and seed are not used
    here); `pose` is the true pose (for the ground-truth ids) and `visible_ids` the circles
    truly in view (to count the missed ones)."""
    camera = config.camera
    if config.use_filter:
        image = remove_light(image, floor_roi(camera))
    found = detect_circles(image, config.limits, roi=floor_roi(camera))
    xy = floor_positions(found, camera)
    near = np.hypot(xy[:, 0], xy[:, 1]) < config.min_range  # NaN (no floor point) compares False
    detections = tuple(d for d, n in zip(found, near) if not n)
    xy = xy[~near]
    ok = np.all(np.isfinite(xy), axis=1)
    world_xy = np.full_like(xy, np.nan)
    if ok.any():
        world_xy[ok] = inverse_observe_many(np.broadcast_to(pose, (int(ok.sum()), 3)), xy[ok])
    ids = associate(world_xy, world, config.gate)
    matched = np.flatnonzero(ids >= 0)
    covs = observation_covariance(xy[matched], camera, config.pixel_model) if len(matched) else []
    observations = tuple(
        Observation(int(ids[i]), xy[i], c) for i, c in zip(matched, covs)
    )
    missed = len(set(np.asarray(visible_ids).tolist()) - set(ids[matched].tolist()))
    return FrameResult(detections, xy, ids, observations, missed)


@dataclass(frozen=True, eq=False)
class Stream:
    """Per pose (T + 1) the observations made there; per pose the counts (detections,
    matched, clutter, missed); the configuration hash; whether it came from the cache."""

    observations: tuple[tuple[Observation, ...], ...]
    counts: np.ndarray
    config_hash: str
    cached: bool = False

    def totals(self) -> dict[str, int]:
        names = ("detections", "matched", "clutter", "missed")
        return {n: int(v) for n, v in zip(names, self.counts.sum(axis=0))}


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


def _check_route(poses: np.ndarray, odometry: list[Odometry] | tuple[Odometry, ...]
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
    h.update(repr(config).encode())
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
    if path is not None and path.is_file():
        stream = _load(path, digest, len(poses))
    else:
        stream = _compute(world, poses, config, digest, workers or os.cpu_count() or 1)
        if path is not None:
            _save(stream, path)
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
    return render(world, pose, config.light, frame_rng(config, t), exposure=float(exposure), camera=config.camera)


def _compute_chunk(world: World, poses: np.ndarray, config: StreamConfig, start: int,
                   exposure: np.ndarray) -> tuple[list[tuple[Observation, ...]], np.ndarray]:
    """Frames start, start + 1, ... of the route (one per pose given) through the front-end."""
    observations = []
    counts = np.zeros((len(poses), 4), dtype=np.int64)
    for i, pose in enumerate(poses):
        frame = render_frame(world, pose, start + i, config, exposure[i])
        result = process_frame(frame.image, pose, world, frame.landmark_ids, config)
        n_det = len(result.detections)
        n_obs = len(result.observations)
        counts[i] = (n_det, n_obs, n_det - n_obs, result.missed)
        observations.append(result.observations)
    return observations, counts


def _compute(world: World, poses: np.ndarray, config: StreamConfig, digest: str, workers: int) -> Stream:
    exposure = stream_exposures(len(poses), config)
    bounds = np.linspace(0, len(poses), max(1, min(workers, len(poses))) + 1).astype(int)
    chunks = [(world, poses[a:b], config, int(a), exposure[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    if len(chunks) == 1:
        parts = [_compute_chunk(*chunks[0])]
    else:
        with parallel_pool(len(chunks)) as pool:
            parts = list(pool.map(_compute_chunk, *zip(*chunks)))
    observations = [obs for part_obs, _ in parts for obs in part_obs]
    return Stream(tuple(observations), np.concatenate([c for _, c in parts]), digest)


def _save(stream: Stream, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    step = [t for t, obs in enumerate(stream.observations) for _ in obs]
    flat = [o for obs in stream.observations for o in obs]
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        step=np.array(step, dtype=np.int64),
        landmark=np.array([o.landmark for o in flat], dtype=np.int64),
        xy=np.array([o.xy for o in flat], float).reshape(-1, 2),
        cov=np.array([o.cov for o in flat], float).reshape(-1, 2, 2),
        counts=stream.counts,
        config_hash=np.array(stream.config_hash),
    )
    tmp.replace(path)


def _load(path: Path, digest: str, n_poses: int) -> Stream:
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
    return Stream(tuple(tuple(o) for o in per_step), counts, digest, cached=True)


def to_dataset(stream: Stream, poses: np.ndarray, odometry, world: World,
               name: str = "simulated") -> Dataset:
    """The stream as a Dataset for the runner: observations at pose 0 are the initial ones,
    step t pairs odometry t with the observations at pose t + 1."""
    poses = _check_route(poses, odometry)
    steps = tuple(Step(o, obs) for o, obs in zip(odometry, stream.observations[1:]))
    return Dataset(
        name=f"{name} [{stream.config_hash[:16]}]",
        steps=steps,
        truth=poses,
        landmarks_truth={int(i): p for i, p in zip(world.ids, world.landmarks)},
        prior_pose=poses[0].copy(),
        initial_observations=stream.observations[0],
    )

