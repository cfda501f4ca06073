"""One camera frame through the front-end: light filter -> circles -> floor positions -> ids.

frame -> `filters.light.remove_light` (or nothing, for ablations) -> `detect_circles` ->
each centre refined by fitting the ellipse a circle of the known radius makes there
(`refine_centres`) -> the circle's centre on the floor in the robot frame (from the ellipse's centre and the circles'
known radius, exact for a circle on the floor; the ellipse's own centre would be biased towards
the camera) -> the ground-truth id, like the DLR set's: the circle whose image the detection is
(scored in the image, from the renderer's truth; every other detection is clutter, counted and
reported) -> `Observation`s whose covariance is the fitted pixel noise of the ellipse centre
(`NoiseModel`, from what the detector knows about the detection) through the back-projection's
Jacobian.
`StreamConfig` holds every setting of it; `bench.frontend.stream` runs it over a whole route.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np

from bench.core.errors import ConfigError
from bench.sim.building import CIRCLE_RADIUS
from bench.sim.camera import DEFAULT_CAMERA, Camera
from bench.sim.render import World
from estimators import Observation
from estimators.models import observe_many
from filters.detection import BlobSeeds, Detection, Limits, detect_circles, grey_levels
from filters.ellipse_fit import EllipseFit, fit_ellipses
from filters.light import remove_light

# Detections below this quality are dropped before association (0 keeps all): a low quality is
# one of the noise model's features instead, so no observation is lost to buy calibration.
MIN_QUALITY = 0.0
# Detections nearer than this to the robot centre (m) are dropped: there the circles run into the
# robot's own body at the image's lower edge, and measured on the building's frames their centre
# error has a 95th percentile of 2.3 px against 0.3 px from 1.5 to 3 m.
MIN_RANGE = 1.0
# Ellipses longer than this (px, semi-major axis) are dropped: at most 0.7 % of detections, two
# merged or cut circles, with a median centre error of 3 px.
MAX_AXIS = 8.0
# The pixel noise of a detected ellipse centre, fitted by `vslam-bench calibrate` on the
# building's rendered frames (results/calibration.md: training frames, held-out frames, the fit
# and how well the covariance it gives covers the true errors). Per detection, along the
# ellipse's major and minor axes, log sigma (px) = weights . FEATURES.
FEATURES = ("1", "log range", "log(a / a expected)", "log(b / b expected)", "quality",
            "near the image border", "near the floor region's edge", "contrast / 100", "skew",
            "background step", "log clutter", "fit outliers", "log fit noise", "not refined",
            "log se major", "log se minor")
NOISE_MAJOR = (-1.486, -0.392, 0.148, 0.333, -0.952, 2.568, 0.020, 0.020, 0.338, 0.328, -0.025,
               7.605, 0.336, 0.712, 0.547, -0.292)
NOISE_MINOR = (-2.326, 0.417, 1.370, -0.690, -0.047, 0.965, -0.321, -0.432, 0.321, 1.094, -0.131,
               7.605, 0.484, 0.999, -0.177, 0.189)


# The front-end's verdict on each detection: the probability that it is the image of a circle,
# a logistic function of FEATURES fitted by `vslam-bench calibrate` to the building's circles and
# clutter (results/calibration.md: training and held-out frames, what each threshold keeps).
CIRCLE_WEIGHTS = (-5.512, 0.494, 0.302, -1.195, 0.379, -0.335, -1.037, 0.841, -0.128, -1.186, -0.527, -0.448,
                  -2.487, -1.156, -0.298, 0.082)
# Sightings handed to an association stage are those the score rates at least this likely a
# circle (the given ids, which the truth identifies, never see it); see results/calibration.md.
MIN_CIRCLE_SCORE = 0.9
# ... and, if the ellipse fit could not refine them, lie within this range (m, from the camera's
# foot point). Beyond it the score cannot vouch for such detections: on the building's held-out
# frames, of those it rates at least 0.9 likely circles 84 % are (it says 94 %), of those at
# least 0.95 87-90 % (97 %), at every light (results/calibration.md). The rest are images of far
# circles whose centre falls outside the circle's own image, which an association stage pairs
# with the circle they lie by: most of the EKF's wrong pairs through JCBB (README, "Data association").
UNREFINED_RANGE = 7.0


@lru_cache(maxsize=4)
def floor_roi(camera: Camera) -> np.ndarray:
    """Where detections may lie: the floor ahead of the robot's body within sensor range."""
    return camera.floor_roi()


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What the front-end made of one frame: every detection, where each lies on the floor
    (robot frame, NaN if above the horizon), its ground-truth landmark id (-1: clutter, not
    the image of any circle in view), and the observations of the identified ones; `sightings`:
    the observation of every detection with a floor point in the detector's order, clutter
    included with the id -1 (what an association stage is given, the ids for its score)."""

    detections: tuple[Detection, ...]
    floor_xy: np.ndarray
    ids: np.ndarray
    observations: tuple[Observation, ...]
    missed: int
    sightings: tuple[Observation, ...] = ()  # every detection with a floor point, landmark its true id or -1
    features: np.ndarray = field(default_factory=lambda: np.zeros((0, len(FEATURES))))  # the sightings' FEATURES

def centres(detections: Sequence[Detection]) -> np.ndarray:
    """The detected ellipse centres (N, 2) px."""
    return np.array([d.centre for d in detections], float).reshape(-1, 2)


def floor_positions(detections: Sequence[Detection], camera: Camera, radius: float = CIRCLE_RADIUS
                    ) -> np.ndarray:
    """The floor centre (robot frame) of each detected circle (N, 2), from its ellipse's centre
    and the circles' known radius (`Camera.circle_centre_on_floor`: exact for a circle on the
    floor, and free of the bias the blur-inflated measured axes gave); NaN where it is not in
    view."""
    xy = camera.circle_centre_on_floor(centres(detections), radius)
    _, ok = camera.project(xy)
    xy[~ok] = np.nan
    return xy


def associate(detections: Sequence[Detection], floor_xy: np.ndarray, pose: np.ndarray, world: World,
              visible_ids: np.ndarray, visible_px: np.ndarray, camera: Camera,
              radius: float = CIRCLE_RADIUS, grow: float = 0.0) -> np.ndarray:
    """Ground-truth ids, from the truth of the frame: a detection is the image of a circle in
    view when its ellipse's centre lies inside that circle's image (its ray meets the floor
    within `radius` of the circle's centre), or inside that image's ellipse with both semi-axes
    grown by `grow` px (a lens that blurs spreads a far circle's image, thinner than a pixel,
    over its neighbours); one detection per circle, the nearest in the image (its floor
    centre's pixel to the circle centre's pixel) when several are; every other detection is
    clutter (-1). `visible_ids` (V,) and `visible_px` (V, 2) are the circles in view and the
    images of their centres (the renderer's truth); `pose` the true pose."""
    ids = np.full(len(detections), -1, dtype=int)
    visible_ids = np.asarray(visible_ids, int).reshape(-1)
    if len(detections) == 0 or len(visible_ids) == 0:
        return ids
    index = {int(i): k for k, i in enumerate(world.ids)}
    truth = observe_many(np.broadcast_to(pose, (len(visible_ids), 3)),
                         world.landmarks[[index[int(i)] for i in visible_ids]])
    ray_xy, _ = camera.backproject(centres(detections))
    inside = np.linalg.norm(ray_xy[:, None, :] - truth[None, :, :], axis=2) <= radius
    if grow > 0:
        images, axes, angle = camera.circle_images(truth, radius)
        d = centres(detections)[:, None, :] - images[None, :, :]
        c, s = np.cos(angle)[None], np.sin(angle)[None]
        along, across = d[..., 0] * c + d[..., 1] * s, d[..., 1] * c - d[..., 0] * s
        inside |= np.hypot(along / (axes[None, :, 0] + grow), across / (axes[None, :, 1] + grow)) <= 1.0
    px = np.where(np.isfinite(floor_xy), camera.project(np.nan_to_num(floor_xy))[0], centres(detections))
    gap = np.linalg.norm(px[:, None, :] - np.asarray(visible_px, float)[None, :, :], axis=2)
    gap = np.where(inside, gap, np.inf)
    taken: set[int] = set()
    for flat in np.argsort(gap, axis=None):
        i, j = np.unravel_index(flat, gap.shape)
        if not np.isfinite(gap[i, j]):
            break
        if ids[i] < 0 and j not in taken:
            taken.add(int(j))
            ids[i] = visible_ids[j]
    return ids


UNFITTED = EllipseFit(refined=False, outliers=0.0, noise=1.0, se=(1.0, 1.0))  # the features of no fit


@lru_cache(maxsize=4)
def _edge_distance(camera: Camera) -> np.ndarray:
    """Per pixel, the distance (px) to the nearest pixel outside the floor region."""
    roi = np.pad(floor_roi(camera).astype(np.uint8), 1)
    return cv2.distanceTransform(roi, cv2.DIST_L2, 5)[1:-1, 1:-1]


def detection_features(detections: Sequence[Detection], floor_xy: np.ndarray, camera: Camera,
                       radius: float = CIRCLE_RADIUS) -> np.ndarray:
    """What the detector knows about each detection, as the noise model's FEATURES (N, 16):
    its range from the camera's foot point; its measured semi-axes against those a circle of
    `radius` at its floor point would have (merged, cut or blurred blobs differ); its quality;
    how near its ellipse comes to the image border and to the edge of the floor region (the
    robot's body, the region's far edge), in units of its major semi-axis (1 where it touches,
    falling off beyond); its contrast; how lopsided the blob is (its skew); how much the floor
    around it changes across it and how cluttered that floor is (`Detection.step`, `.clutter`);
    how its ellipse fit went: the share of pixels it set aside, its residual over its contrast,
    whether it was refined, and its standard errors along both axes (`EllipseFit`)."""
    n = len(detections)
    if n == 0:
        return np.zeros((0, len(FEATURES)))
    uv = centres(detections)
    axes = np.array([d.axes for d in detections], float)
    reach = camera.foot_range(floor_xy)
    _, expected, _ = camera.circle_images(floor_xy, radius)
    border = np.minimum.reduce([uv[:, 0] + 0.5, camera.width - 0.5 - uv[:, 0],
                                uv[:, 1] + 0.5, camera.height - 0.5 - uv[:, 1]]) / axes[:, 0]
    rows = np.clip(np.round(uv[:, 1]).astype(int), 0, camera.height - 1)
    cols = np.clip(np.round(uv[:, 0]).astype(int), 0, camera.width - 1)
    edge = _edge_distance(camera)[rows, cols] / axes[:, 0]
    fits = [d.fit or UNFITTED for d in detections]
    return np.column_stack([
        np.ones(n), np.log(reach), np.log(axes[:, 0] / expected[:, 0]), np.log(axes[:, 1] / expected[:, 1]),
        [d.quality for d in detections], np.exp(-np.maximum(border - 1.0, 0.0)),
        np.exp(-np.maximum(edge - 1.0, 0.0)), np.array([d.contrast for d in detections]) / 100.0,
        [d.skew for d in detections], [d.step for d in detections],
        np.log(np.maximum([d.clutter for d in detections], 1e-3)),
        [f.outliers for f in fits], np.log(np.maximum([f.noise for f in fits], 1e-3)),
        [0.0 if f.refined else 1.0 for f in fits],
        np.log(np.maximum([f.se[0] for f in fits], 1e-4)), np.log(np.maximum([f.se[1] for f in fits], 1e-4)),
    ])


@dataclass(frozen=True)
class CircleScore:
    """How likely a detection is the image of a circle (0..1): the logistic function of
    weights . detection_features (FEATURES); what lets an association stage tell clutter that
    stays put (texture, glare edges seen from frame to frame) from the circles."""

    weights: tuple[float, ...] = CIRCLE_WEIGHTS
    unrefined_range: float = UNREFINED_RANGE  # m; inf: the score alone decides (`passes`)

    def __post_init__(self) -> None:
        if len(self.weights) != len(FEATURES) or not np.all(np.isfinite(self.weights)):
            raise ConfigError(f"CircleScore.weights: expected {len(FEATURES)} finite weights, got {self.weights!r}")
        if not self.unrefined_range > 0:
            raise ConfigError(f"CircleScore.unrefined_range: expected a range > 0 m (inf for none), "
                              f"got {self.unrefined_range!r}")

    def probability(self, features: np.ndarray) -> np.ndarray:
        """(N,) the probability of each detection with `features` (N, F) being a circle."""
        logit = np.asarray(features, float).reshape(-1, len(FEATURES)) @ np.asarray(self.weights)
        return 0.5 * (1.0 + np.tanh(0.5 * logit))  # the logistic function, without overflow

    def doubtful(self, features: np.ndarray) -> np.ndarray:
        """(N,) whether each detection is one the score cannot vouch for at any level: not
        refined by the ellipse fit and beyond `unrefined_range`."""
        f = np.asarray(features, float).reshape(-1, len(FEATURES))
        return (f[:, FEATURES.index("not refined")] > 0.5) & (f[:, FEATURES.index("log range")] > np.log(self.unrefined_range))

    def passes(self, features: np.ndarray, min_score: float) -> np.ndarray:
        """(N,) whether each detection is handed to an association stage: rated at least
        `min_score` likely a circle, and not `doubtful`."""
        return (self.probability(features) >= min_score) & ~self.doubtful(features)


@dataclass(frozen=True)
class NoiseModel:
    """The pixel noise of a detected ellipse centre: a Gaussian with standard deviations along
    the ellipse's major and minor axes, log sigma = weights . detection_features (FEATURES)."""

    major: tuple[float, ...] = NOISE_MAJOR
    minor: tuple[float, ...] = NOISE_MINOR

    def __post_init__(self) -> None:
        for name in ("major", "minor"):
            w = getattr(self, name)
            if len(w) != len(FEATURES) or not np.all(np.isfinite(w)):
                raise ConfigError(f"NoiseModel.{name}: expected {len(FEATURES)} finite weights, got {w!r}")

    def sigmas(self, features: np.ndarray) -> np.ndarray:
        """(N, 2) standard deviations (px) along the major and minor axes."""
        return np.exp(np.column_stack([features @ np.asarray(self.major), features @ np.asarray(self.minor)]))

    def pixel_covariance(self, features: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """(N, 2, 2) pixel covariances, the major axis at `angles` (rad from the u axis)."""
        sig = self.sigmas(features)
        c, s = np.cos(angles), np.sin(angles)
        rot = np.stack([np.column_stack([c, -s]), np.column_stack([s, c])], axis=1)
        return rot @ (sig[:, :, None] ** 2 * np.eye(2)) @ np.swapaxes(rot, 1, 2)


def observation_covariance(detections: Sequence[Detection], floor_xy: np.ndarray, camera: Camera,
                           noise: NoiseModel = NoiseModel(), radius: float = CIRCLE_RADIUS) -> np.ndarray:
    """(N, 2, 2) covariance of the detections' floor centres floor_xy (N, 2) in the robot frame:
    the noise model's pixel covariance of each ellipse centre, through the back-projection's
    Jacobian at the image of the floor centre."""
    if len(detections) == 0:
        return np.zeros((0, 2, 2))
    features = detection_features(detections, floor_xy, camera, radius)
    return floor_covariance(features, np.array([d.angle for d in detections], float), floor_xy, camera, noise)


def floor_covariance(features: np.ndarray, angles: np.ndarray, floor_xy: np.ndarray, camera: Camera,
                     noise: NoiseModel) -> np.ndarray:
    """(N, 2, 2): the pixel covariance `noise` gives detections with `features` and ellipse
    `angles`, through the back-projection's Jacobian at the image of their floor centres."""
    uv, _ = camera.project(floor_xy)
    return camera.backproject_covariance(uv, noise.pixel_covariance(features, angles))


@dataclass(frozen=True)
class Optics:
    """A camera whose lens blurs (a Gaussian point-spread function of sd `psf` px, as real
    lenses do; the default camera's pixels are sharp boxes), and the front-end made for it: the
    ellipse fit models the same blur, blobs need a peak hat of `min_contrast` (blur lowers the
    peaks of small circles), the small-blob seed stage `blobs` finds the far circles whose
    blurred images never seed, and the ground truth takes a detection for a circle's image
    within `grow` px of it (`associate`). Why: without a blur an ellipse thinner than a pixel is
    partly unobservable (its position across a pixel row is confounded with its contrast), the
    source of much of the calibration's tail (results/calibration_optics.md). The ellipse fit
    holds the floor around each circle as a polynomial of degree `background` (2: the curve of a
    highlight across a near circle) and, `bounded`, keeps the bounded optimum where a fit leaves
    its reach instead of falling back to its start (`filters.ellipse_fit.fit_ellipses`)."""

    psf: float = 0.9
    min_contrast: float = 30.0
    blobs: BlobSeeds = BlobSeeds()
    grow: float = 0.7
    background: int = 2
    bounded: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.psf) and self.psf > 0):
            raise ConfigError(f"Optics.psf: must be > 0 px, got {self.psf}")
        if not (np.isfinite(self.grow) and self.grow >= 0):
            raise ConfigError(f"Optics.grow: must be >= 0 px, got {self.grow}")
        if self.background not in (1, 2):
            raise ConfigError(f"Optics.background: the floor's degree must be 1 (a plane) or 2 (quadratic), "
                              f"got {self.background!r}")


@dataclass(frozen=True)
class StreamConfig:
    """Everything besides the world, route and odometry that shapes an observation stream."""

    light: float = 1.0
    use_filter: bool = True
    seed: int = 0
    exposure_sd: float = 0.08  # log-exposure standard deviation (slow AR(1) drift)
    camera: Camera = DEFAULT_CAMERA
    limits: Limits = field(default_factory=lambda: Limits(min_quality=MIN_QUALITY, max_axis=MAX_AXIS))
    noise: NoiseModel = NoiseModel()
    circle_radius: float = CIRCLE_RADIUS  # m, the landmarks' known size
    min_range: float = MIN_RANGE
    # None: the default camera's sharp pixels; set, it joins the stream's hash (`hash_text`)
    optics: Optics | None = field(default=None, repr=False)

    @property
    def psf(self) -> float:
        """The sd (px) of the lens's point-spread function (0: none)."""
        return 0.0 if self.optics is None else self.optics.psf

    def hash_text(self) -> str:
        """Every setting as text, for the stream's hash; the optics only when set, so the
        streams made without them keep their hashes."""
        return repr(self) + ("" if self.optics is None else repr(self.optics))

    def __post_init__(self) -> None:
        if not (np.isfinite(self.light) and self.light >= 0):
            raise ConfigError(f"StreamConfig.light: must be >= 0, got {self.light}")
        if not (np.isfinite(self.exposure_sd) and self.exposure_sd >= 0):
            raise ConfigError(f"StreamConfig.exposure_sd: must be >= 0, got {self.exposure_sd}")
        if not (np.isfinite(self.circle_radius) and self.circle_radius > 0):
            raise ConfigError(f"StreamConfig.circle_radius: must be > 0, got {self.circle_radius}")


def refine_centres(image: np.ndarray, detections: Sequence[Detection], camera: Camera,
                   radius: float = CIRCLE_RADIUS, optics: Optics | None = None) -> tuple[Detection, ...]:
    """The detections with their centres refined by fitting the ellipse a circle of `radius`
    makes where each lies (`filters.ellipse_fit`: robust to a wall, glare or a fleck beside it,
    which pull a moment centroid), as the front-end for `optics` fits it (None: the default
    camera's); those off the floor are kept as they are."""
    if not detections:
        return tuple(detections)
    xy = floor_positions(detections, camera, radius)
    _, axes, angle = camera.circle_images(np.nan_to_num(xy, nan=1.0), radius)
    good = np.flatnonzero(np.all(np.isfinite(axes), axis=1) & np.all(np.isfinite(xy), axis=1))
    contrast = np.array([d.signed_contrast for d in detections], float)
    how = {} if optics is None else {"psf": optics.psf, "background": optics.background, "bounded": optics.bounded}
    fits = fit_ellipses(grey_levels(image), centres(detections)[good], axes[good], angle[good], contrast[good], **how)
    out = list(detections)
    for k, i in enumerate(good):
        out[i] = replace(detections[i], centre=fits.centre[k], fit=fits[k])
    return tuple(out)


def detections_in(image: np.ndarray, camera: Camera, limits: Limits = Limits(),
                  radius: float = CIRCLE_RADIUS, optics: Optics | None = None) -> tuple[Detection, ...]:
    """The front-end's detections in an image (after the light filter, if any): the circles
    centred in the floor region, their centres refined (`refine_centres`), by the front-end
    made for `optics` (None: the default camera's)."""
    blobs = None
    if optics is not None:
        limits, blobs = replace(limits, min_contrast=optics.min_contrast), optics.blobs
    return refine_centres(image, detect_circles(image, limits, roi=floor_roi(camera), blobs=blobs), camera, radius, optics)


def process_frame(image: np.ndarray, pose: np.ndarray, world: World, visible_ids: np.ndarray,
                  visible_px: np.ndarray, config: StreamConfig = StreamConfig()) -> FrameResult:
    """One frame through the front-end as `config` sets it (its light and seed are not used
    here); `pose` is the true pose, `visible_ids` and `visible_px` the circles truly in view and
    the images of their centres (the renderer's `Frame.landmark_ids`, `Frame.landmark_px`): the
    ground truth of the ids and of the count of missed circles, never of the measurements."""
    camera = config.camera
    if config.use_filter:
        image = remove_light(image, floor_roi(camera))
    found = detections_in(image, camera, config.limits, config.circle_radius, config.optics)
    xy = floor_positions(found, camera, config.circle_radius)
    near = np.hypot(xy[:, 0], xy[:, 1]) < config.min_range  # NaN (no floor point) compares False
    detections = tuple(d for d, n in zip(found, near) if not n)
    xy = xy[~near]
    ids = associate(detections, xy, pose, world, visible_ids, visible_px, camera, config.circle_radius,
                    0.0 if config.optics is None else config.optics.grow)
    matched = np.flatnonzero((ids >= 0) & np.all(np.isfinite(xy), axis=1))
    ids[np.setdiff1d(np.flatnonzero(ids >= 0), matched)] = -1  # no floor point: nothing to observe
    clutter = np.flatnonzero((ids < 0) & np.all(np.isfinite(xy), axis=1))
    made: dict[int, tuple[Observation, np.ndarray]] = {}
    for rows in (matched, clutter):  # each group's covariances computed apart: the identified ones are
        chosen = [detections[i] for i in rows]  # those of a stream made without the clutter
        features = detection_features(chosen, xy[rows], camera, config.circle_radius)
        covs = floor_covariance(features, np.array([d.angle for d in chosen], float), xy[rows], camera,
                                config.noise) if len(rows) else np.zeros((0, 2, 2))
        made.update((int(i), (Observation(int(ids[i]), xy[i], c), f)) for i, c, f in zip(rows, covs, features))
    observations = tuple(made[int(i)][0] for i in matched)
    missed = len(set(np.asarray(visible_ids).tolist()) - set(ids[matched].tolist()))
    order = sorted(made)
    return FrameResult(detections, xy, ids, observations, missed, tuple(made[i][0] for i in order),
                       np.array([made[i][1] for i in order], float).reshape(-1, len(FEATURES)))
