"""One camera frame through the front-end: light filter -> circles -> floor positions -> ids.

frame -> `filters.light.remove_light` (or nothing, for ablations) -> `detect_circles` ->
the circle's centre on the floor in the robot frame (the floor conic of the detected ellipse,
exact for a circle on a plane; the ellipse's own centre would be biased towards the camera)
-> the nearest true landmark within a gate, like the DLR set's ground-truth ids (detections
left over are clutter, counted and reported) -> `Observation`s whose covariance is the pixel
noise, measured on rendered frames, pushed through the back-projection's Jacobian.
`StreamConfig` holds every setting of it; `bench.frontend.stream` runs it over a whole route.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from bench.core.errors import ConfigError
from bench.sim.camera import DEFAULT_CAMERA, Camera
from bench.sim.render import World
from estimators import Observation
from estimators.models import inverse_observe_many
from filters.detection import Detection, Limits, detect_circles
from filters.light import remove_light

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
