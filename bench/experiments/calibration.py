"""Is the observation stream's stated uncertainty true? Every detection on the building's
rendered frames is scored against the truth (the true pose and the true circle it is the image
of), the front-end's noise model is fitted to the errors on some frames and checked on others.

Data: the main job's route through the building, every frame rendered exactly as the stream
renders it (its per-frame image seeds and exposures), at the lights of LIGHTS and the image
seeds of SEEDS, through the front-end (`bench.frontend.pipeline.process_frame`). Per detection
that is the image of a circle: what the detector knows about it (`detection_features`), the
error of its ellipse centre against the true circle's image (px), its floor centre against the
true one (m) and the covariance the stream states for it. Per circle in view: its range and
whether it was found; per detection: whether it was a circle or clutter.

Fit (`fit_noise`): maximum likelihood of the pixel errors along each ellipse's axes under
`NoiseModel` (log sigma linear in the features) on the training split: image seed 0, every
other frame of alternate blocks of BLOCK frames, all lights. Held out: image seed 1 on the
other blocks (other image noise, other places). The stream's own model (`NoiseModel()`, baked into
the front-end from this fit) is what the held-out frames and the main job's stream are scored
with: squared Mahalanobis errors of the floor centres, per range and quality bin, against the
chi-square distribution with 2 degrees of freedom. With `Optics` (a blurring lens and the
front-end made for it) the frames are rendered and detected that way, and scored with the model
and circle score fitted now: what a stream with those optics would state once they are baked.

Where the tail is (`tail_anatomy`): the main job's stream in groups the truth of each frame can
name (a circle cut by a wall or the image border, a clipped pixel in the fit's window, a fit not
refined, the rest by how thin the circle's image is), and whether a noise model told those
places covers it (`richer_noise`).

What the estimators make of it (`calibrate(..., estimators=...)`): the main job's stream with these
optics and the model it states (for the default camera, the main job's stream itself), its
Monte Carlo seeds run by each estimator as built and with its observations redrawn from their
stated covariances (`bench.experiments.consistency`): how far a calibration the targets judge
one observation at a time carries into the estimates, which also feel how the errors repeat.

Association: the stream up to frontend-7 gave each detection the nearest true landmark within
0.3 m on the floor (`gate_ids`, kept here to count what changed); since frontend-8 a detection
has an id only when it is the image of that circle (`bench.frontend.pipeline.associate`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import optimize, stats

from bench.core import engine
from bench.core.jobs import EstimatorSpec
from bench.core.run_cache import RunCache
from bench.experiments.consistency import ConsistencyResult, run_consistency
from bench.frontend.pipeline import (FEATURES, MIN_CIRCLE_SCORE, CircleScore, NoiseModel, Optics, StreamConfig,
                                     detection_features, floor_covariance, process_frame)
from bench.frontend.scenario import Scenario
from bench.frontend.stream import render_frame, stream_exposures
from bench.sim.render import World
from filters.ellipse_fit import MARGIN, coverage
from estimators.models import inverse_observe_many, observe_many

LIGHTS = (0.0, 1.0, 2.0)
SEEDS = (0, 1)  # image seeds: 0 is the main job's stream, 1 is held out
MAIN_LIGHT = 1.0
RANGE_BINS = (1.0, 2.0, 3.0, 4.0, 6.0, 12.0)  # m, from the camera's foot point
QUALITY_BINS = (0.0, 0.1, 0.2, 0.4, 1.0)
OLD_GATE = 0.3  # m: frontend-7's association gate on the floor
FRONTEND_7_OBSERVATIONS = 40124  # frontend-7's main stream, when issue 10 was filed
FRONTEND_7_CORRECT = 38057  # of them right (the image of the circle they named), counted by frontend-8
ESTIMATORS = ("ekf", "isam2")  # run on the stream these frames make (`calibrate(..., estimators=...)`)
ESTIMATOR_SEEDS = 3
CHI2_999 = float(stats.chi2(2).ppf(0.999))
FIT_TOLERANCE = 0.002  # weights this close are the same fit (rounding to 3 decimals, BFGS's tolerance)


def gate_ids(floor_xy: np.ndarray, pose: np.ndarray, world: World, gate: float = OLD_GATE) -> np.ndarray:
    """frontend-7's ground truth: the nearest true landmark within `gate` of each floor point
    (robot frame), the nearer keeping a landmark claimed twice; -1 otherwise."""
    ids = np.full(len(floor_xy), -1, dtype=int)
    ok = np.all(np.isfinite(floor_xy), axis=1)
    if not ok.any() or len(world.landmarks) == 0:
        return ids
    world_xy = np.full_like(floor_xy, np.nan)
    world_xy[ok] = inverse_observe_many(np.broadcast_to(pose, (int(ok.sum()), 3)), floor_xy[ok])
    d = np.linalg.norm(world_xy[:, None, :] - world.landmarks[None, :, :], axis=2)
    d = np.where(np.isfinite(d), d, np.inf)
    nearest = np.argmin(d, axis=1)
    best = d[np.arange(len(floor_xy)), nearest]
    taken: set[int] = set()
    for i in np.argsort(best):
        if best[i] <= gate and nearest[i] not in taken:
            taken.add(int(nearest[i]))
            ids[i] = int(world.ids[nearest[i]])
    return ids


@dataclass(frozen=True, eq=False)
class Samples:
    """One (light, image seed)'s frames through the front-end, scored against the truth.

    Per identified detection (N): frame, features (N, F), angle of its ellipse, pixel_error
    (N, 2) of its centre against the true circle's image, floor (N, 2) and truth (N, 2) floor
    centres in the robot frame, cov (N, 2, 2) the stated covariance, hidden and clipped (N,) what
    the truth says of its circle's image (`view_of`). Per detection (D):
    det_frame, det_range (m, its floor centre's; NaN off the floor), det_true (the image of a
    circle), det_gate_id and det_id (frontend-7's and today's ground truth, -1 clutter). Per
    circle in view (V): vis_frame, vis_range (m, true), vis_found; det_features (D, F) what the
    detector knows of each detection (NaN off the floor: no sighting, no score)."""

    light: float
    seed: int
    n_frames: int
    frame: np.ndarray
    features: np.ndarray
    angle: np.ndarray
    pixel_error: np.ndarray
    floor: np.ndarray
    truth: np.ndarray
    cov: np.ndarray
    hidden: np.ndarray
    clipped: np.ndarray
    det_frame: np.ndarray
    det_range: np.ndarray
    det_true: np.ndarray
    det_gate_id: np.ndarray
    det_id: np.ndarray
    det_features: np.ndarray
    vis_frame: np.ndarray
    vis_range: np.ndarray
    vis_found: np.ndarray

    def select(self, frames: np.ndarray) -> Samples:
        """The samples of the frames where `frames` (bool, per frame) is true."""
        keep = {"": frames[self.frame], "det_": frames[self.det_frame], "vis_": frames[self.vis_frame]}
        fields = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                prefix = "det_" if name.startswith("det_") else "vis_" if name.startswith("vis_") else ""
                value = value[keep[prefix]]
            fields[name] = value
        return Samples(**fields)

    @property
    def reach(self) -> np.ndarray:
        """The true range (m) of each identified detection's circle from the camera's foot point."""
        return StreamConfig().camera.foot_range(self.truth)

    @property
    def true_axes(self) -> np.ndarray:
        """The semi-axes (N, 2) px (major, minor) of each identified detection's true circle image."""
        config = StreamConfig()
        return config.camera.circle_images(self.truth, config.circle_radius)[1]

    @property
    def quality(self) -> np.ndarray:
        return self.features[:, FEATURES.index("quality")]

    def mahalanobis(self, noise: NoiseModel | None = None) -> np.ndarray:
        """Squared Mahalanobis error (N,) of each floor centre under its stated covariance, or
        under the covariance `noise` would state for it."""
        err = self.floor - self.truth
        cov = self.cov if noise is None else self.restated(noise).cov
        return np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err)

    def restated(self, noise: NoiseModel) -> Samples:
        """The samples with the covariances `noise` states for them."""
        return replace(self, cov=floor_covariance(self.features, self.angle, self.floor, StreamConfig().camera, noise))

    @property
    def landmark(self) -> np.ndarray:
        """The true landmark id (N,) of each identified detection."""
        return self.det_id[self.det_id >= 0]

    def whitened(self) -> np.ndarray:
        """(N, 2): each floor centre's error under its stated covariance, whitened (robot frame;
        its squared length is the squared Mahalanobis error)."""
        root = np.linalg.cholesky(np.linalg.inv(self.cov))  # inv(cov) = root root^T
        return np.einsum("nji,nj->ni", root, self.floor - self.truth)

    def radial_error(self) -> np.ndarray:
        """Each floor centre's error along its line of sight, as a fraction of its range."""
        rng = np.linalg.norm(self.truth, axis=1)
        return np.einsum("ni,ni->n", self.floor - self.truth, self.truth) / rng**2


def view_of(image: np.ndarray, floor: np.ndarray, centres: np.ndarray, axes: np.ndarray, angle: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """What the camera truly saw of some circles' images (ellipses with `centres` (N, 2) px,
    semi-axes (N, 2), `angle` (N,)) in a frame `image` (H, W, 3 uint8) whose visible floor is
    `floor` (H, W bool, the renderer's): per ellipse the share of its edge (its pixels weighed by
    how much the edge crosses them) that lies outside the image or on no visible floor (a wall,
    the robot's body): `hidden`; and the share of its ellipse fit's window (within MARGIN px of
    the ellipse's major semi-axis) where the sensor clipped a channel at 255: `clipped`."""
    n = len(centres)
    if n == 0:
        return np.zeros(0), np.zeros(0)
    h, w = floor.shape
    half = int(np.ceil(np.nanmax(axes[:, 0]))) + MARGIN + 1
    offs = np.arange(-half, half + 1)
    ou, ov = (g.ravel()[None, :] for g in np.meshgrid(offs, offs))
    base = np.round(centres).astype(int)
    pu, pv = base[:, :1] + ou, base[:, 1:] + ov
    inside = (pu >= 0) & (pu < w) & (pv >= 0) & (pv < h)
    du, dv = pu - centres[:, :1], pv - centres[:, 1:]
    _, cu, cv = coverage(du, dv, axes, angle)
    edge = np.abs(cu) + np.abs(cv)
    row, col = np.clip(pv, 0, h - 1), np.clip(pu, 0, w - 1)
    seen = floor[row, col] & inside
    hidden = 1.0 - (edge * seen).sum(axis=1) / np.maximum(edge.sum(axis=1), 1e-12)
    window = inside & (np.hypot(du, dv) <= axes[:, :1] + MARGIN)
    full = (image[row, col] == 255).any(axis=-1) & window
    return hidden, full.sum(axis=1) / np.maximum(window.sum(axis=1), 1)


def _sample_frames(scenario: Scenario, light: float, seed: int, frames: Sequence[int],
                   optics: Optics | None = None) -> dict:
    """The raw arrays of `Samples` for some frames of one (light, seed)."""
    config = StreamConfig(light=light, use_filter=scenario.use_filter, seed=seed, optics=optics)
    camera, world, truth_poses = config.camera, scenario.world, scenario.route.truth
    exposure = stream_exposures(len(truth_poses), config)
    index = {int(i): k for k, i in enumerate(world.ids)}
    out: dict[str, list] = {k: [] for k in ("frame", "features", "angle", "pixel_error", "floor", "truth", "cov",
                                            "hidden", "clipped",
                                            "det_frame", "det_range", "det_true", "det_gate_id", "det_id",
                                            "det_features",
                                            "vis_frame", "vis_range", "vis_found")}
    for t in frames:
        pose = truth_poses[t]
        frame = render_frame(world, pose, t, config, exposure[t])
        result = process_frame(frame.image, pose, world, frame.landmark_ids, frame.landmark_px, config)
        dets, xy, ids = result.detections, result.floor_xy, result.ids
        out["det_frame"].append(np.full(len(dets), t))
        out["det_range"].append(camera.foot_range(xy))
        out["det_true"].append(ids >= 0)
        out["det_gate_id"].append(gate_ids(xy, pose, world))
        out["det_id"].append(ids)
        features = np.full((len(dets), len(FEATURES)), np.nan)
        features[np.all(np.isfinite(xy), axis=1)] = result.features  # the sightings, in the detector's order
        out["det_features"].append(features)
        local = observe_many(np.broadcast_to(pose, (len(frame.landmark_ids), 3)),
                             world.landmarks[[index[int(i)] for i in frame.landmark_ids]]).reshape(-1, 2)
        out["vis_frame"].append(np.full(len(local), t))
        out["vis_range"].append(camera.foot_range(local))
        out["vis_found"].append(np.isin(frame.landmark_ids, ids))
        good = np.flatnonzero(ids >= 0)
        truth = observe_many(np.broadcast_to(pose, (len(good), 3)),
                             world.landmarks[[index[int(ids[i])] for i in good]]).reshape(-1, 2)
        images, axes, angle = camera.circle_images(truth, config.circle_radius)
        hidden, clipped = view_of(frame.image, frame.floor, images, axes, angle)
        out["hidden"].append(hidden)
        out["clipped"].append(clipped)
        chosen = [dets[i] for i in good]
        out["frame"].append(np.full(len(good), t))
        out["features"].append(detection_features(chosen, xy[good], camera, config.circle_radius).reshape(-1, len(FEATURES)))
        out["angle"].append(np.array([d.angle for d in chosen], float))
        out["pixel_error"].append(np.array([d.centre for d in chosen], float).reshape(-1, 2) - images)
        out["floor"].append(xy[good].reshape(-1, 2))
        out["truth"].append(truth)
        out["cov"].append(np.array([o.cov for o in result.observations], float).reshape(-1, 2, 2))
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}


def sample(scenario: Scenario, lights: Sequence[float] = LIGHTS, seeds: Sequence[int] = SEEDS,
           every: int = 1, workers: int = 1, optics: Optics | None = None) -> dict[tuple[float, int], Samples]:
    """Samples of every `every`-th frame of the route for each (light, seed), built in
    `workers` processes (the result does not depend on it), through `optics` (None: the
    default camera and front-end)."""
    n = len(scenario.route.truth)
    frames = tuple(range(0, n, every))
    keys = [(float(light), int(seed)) for light in lights for seed in seeds]
    chunks = np.array_split(np.array(frames), max(1, workers))
    jobs = [(scenario, light, seed, tuple(int(t) for t in c), optics)
            for light, seed in keys for c in chunks if len(c)]
    if engine.inline(workers):
        parts = [_sample_frames(*job) for job in jobs]
    else:
        with engine.lease(workers) as runner:
            parts = list(runner.map(_sample_frames, *zip(*jobs)))
    out = {}
    for key in keys:
        mine = [p for job, p in zip(jobs, parts) if (job[1], job[2]) == key]
        arrays = {k: np.concatenate([p[k] for p in mine]) for k in mine[0]}
        for k in ("features", "det_features"):
            arrays[k] = arrays[k].reshape(-1, len(FEATURES))
        for k in ("pixel_error", "floor", "truth"):
            arrays[k] = arrays[k].reshape(-1, 2)
        arrays["cov"] = arrays["cov"].reshape(-1, 2, 2)
        for k in ("frame", "det_frame", "vis_frame", "det_gate_id", "det_id"):
            arrays[k] = arrays[k].astype(int)
        for k in ("det_true", "vis_found"):
            arrays[k] = arrays[k].astype(bool)
        out[key] = Samples(light=key[0], seed=key[1], n_frames=n, **arrays)
    return out


def _axis_errors(samples: Samples) -> tuple[np.ndarray, np.ndarray]:
    """The pixel errors along each ellipse's major and minor axes."""
    c, s = np.cos(samples.angle), np.sin(samples.angle)
    e = samples.pixel_error
    return e[:, 0] * c + e[:, 1] * s, -e[:, 0] * s + e[:, 1] * c


def fit_log_sigma(features: np.ndarray, errors: np.ndarray) -> np.ndarray:
    """The weights w of log sigma = features . w (the first feature the constant 1) that
    maximise the Gaussian likelihood of the 1-D `errors`."""

    def nll(w: np.ndarray) -> tuple[float, np.ndarray]:
        log_sigma = features @ w
        scaled = errors**2 * np.exp(-2.0 * log_sigma)
        return float(np.sum(log_sigma + 0.5 * scaled)), features.T @ (1.0 - scaled)

    start = np.zeros(features.shape[1])
    start[0] = np.log(np.sqrt(np.mean(errors**2)))
    return optimize.minimize(nll, start, jac=True, method="BFGS").x


def fit_noise(samples: Sequence[Samples]) -> NoiseModel:
    """The maximum-likelihood `NoiseModel` of the pixel errors of `samples` (pooled)."""
    features = np.concatenate([s.features for s in samples])
    errors = (np.concatenate(e) for e in zip(*(_axis_errors(s) for s in samples)))
    weights = [tuple(round(float(w), 3) for w in fit_log_sigma(features, e)) for e in errors]  # as reported
    return NoiseModel(major=weights[0], minor=weights[1])


SCORE_PENALTY = 1e-3  # the logistic fit's ridge on the weights (but the constant), per detection
SCORE_THRESHOLDS = (0.5, MIN_CIRCLE_SCORE)  # the circle scores whose sorting `calibrate` reports


def _sightings(samples: Sequence[Samples]) -> tuple[np.ndarray, np.ndarray]:
    """The features (N, F) of every detection with a floor point of `samples`, and whether each
    is the image of a circle."""
    features = np.concatenate([s.det_features for s in samples])
    truth = np.concatenate([s.det_true for s in samples])
    ok = np.all(np.isfinite(features), axis=1)
    return features[ok], truth[ok]


def fit_circle_score(samples: Sequence[Samples]) -> CircleScore:
    """The `CircleScore` of the detections of `samples` (pooled, `fit_logistic`), its weights
    rounded as the front-end holds them."""
    return CircleScore(tuple(round(float(v), 3) for v in fit_logistic(*_sightings(samples))))


def fit_logistic(features: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """The weights of the logistic regression of `truth` (N,) bool on `features` (N, F; the
    first the constant 1), by maximum likelihood with a small ridge (SCORE_PENALTY) so that
    they stay finite where a feature separates the two perfectly."""
    y = np.asarray(truth, float)
    ridge = np.full(features.shape[1], SCORE_PENALTY)
    ridge[0] = 0.0

    def loss(w: np.ndarray) -> tuple[float, np.ndarray]:
        logit = features @ w
        nll = np.logaddexp(0.0, logit) - y * logit  # -log likelihood per detection
        p = 0.5 * (1.0 + np.tanh(0.5 * logit))
        return float(np.mean(nll) + ridge @ w**2), features.T @ (p - y) / len(y) + 2.0 * ridge * w

    return optimize.minimize(loss, np.zeros(features.shape[1]), jac=True, method="L-BFGS-B").x


@dataclass(frozen=True)
class Sorting:
    """What a circle score keeps at `threshold` of some detections: the circles' and the
    clutter's counts, and the share of each it keeps (circles lost cost recall; clutter kept
    can become map)."""

    threshold: float
    circles: int
    clutter: int
    circles_kept: float | None
    clutter_kept: float | None
    unrefined_range: float | None = None  # m: the unrefined detections beyond it set aside too (`CircleScore.passes`)


def sorting(score: CircleScore, samples: Sequence[Samples], thresholds: Sequence[float] = SCORE_THRESHOLDS
            ) -> tuple[Sorting, ...]:
    """What `score` keeps at each of `thresholds`, and last what it hands an association
    stage (`CircleScore.passes` at MIN_CIRCLE_SCORE)."""
    features, truth = _sightings(samples)
    p = score.probability(features)
    kept = [(float(t), None, p >= t) for t in thresholds]
    kept.append((MIN_CIRCLE_SCORE, score.unrefined_range, score.passes(features, MIN_CIRCLE_SCORE)))
    return tuple(Sorting(threshold, int(truth.sum()), int((~truth).sum()),
                         float(k[truth].mean()) if truth.any() else None,
                         float(k[~truth].mean()) if (~truth).any() else None, reach) for threshold, reach, k in kept)


DOUBT_THRESHOLDS = (MIN_CIRCLE_SCORE, 0.95, 0.98)  # where `doubt` looks


@dataclass(frozen=True)
class Doubt:
    """Can any threshold on a circle score vouch for the detections it doubts (`CircleScore.
    doubtful`: unrefined, far)? Per threshold, how many of them it rates at least that
    likely circles, the share of those that are, and their mean score (the two agree for a
    calibrated score)."""

    thresholds: tuple[float, ...]
    counts: tuple[int, ...]
    circles: tuple[float | None, ...]
    mean_scores: tuple[float | None, ...]


def doubt(score: CircleScore, samples: Sequence[Samples], thresholds: Sequence[float] = DOUBT_THRESHOLDS) -> Doubt:
    features, truth = _sightings(samples)
    p = score.probability(features)
    cells = [score.doubtful(features) & (p >= t) for t in thresholds]
    return Doubt(tuple(float(t) for t in thresholds), tuple(int(c.sum()) for c in cells),
                 tuple(float(truth[c].mean()) if c.any() else None for c in cells),
                 tuple(float(p[c].mean()) if c.any() else None for c in cells))


BLOCK = 200  # frames: the route is cut into blocks of this many, alternately for training and testing


def split(samples: Samples, part: str) -> Samples:
    """The training frames (every other frame of the even blocks of BLOCK frames) or the
    held-out ones (the odd blocks): both halves of the route on both sides, since its two
    halves differ (the second half's errors are heavier at every light); `calibrate` takes
    the training frames from image seed 0 and the held-out ones from image seed 1."""
    frames = np.arange(samples.n_frames)
    even = (frames // BLOCK) % 2 == 0
    if part == "train":
        return samples.select(even & (frames % 2 == 0))
    if part == "held-out":
        return samples.select(~even)
    raise ValueError(f"split: unknown part {part!r}")


@dataclass(frozen=True)
class Calibration:
    """How well stated covariances cover true errors on some observations: their count, the
    mean and median squared Mahalanobis error (2 and 1.39 for a calibrated 2-D Gaussian) and
    the share beyond the chi-square 99.9 % point (0.1 %)."""

    count: int
    mean: float | None
    median: float | None
    beyond_999: float | None

    @classmethod
    def of(cls, d2: np.ndarray) -> Calibration:
        if len(d2) == 0:
            return cls(0, None, None, None)
        return cls(len(d2), float(np.mean(d2)), float(np.median(d2)), float(np.mean(d2 > CHI2_999)))


@dataclass(frozen=True)
class PixelErrors:
    """How far the detected ellipse centres lie from the true ones (px): the median absolute
    error along the ellipse's major and minor axes, and the 99th and 99.9th percentiles of the
    error's length: the detector's accuracy, whatever covariance is stated for it."""

    count: int
    median_major: float
    median_minor: float
    p99: float
    p999: float

    @classmethod
    def of(cls, samples: Samples) -> PixelErrors:
        major, minor = _axis_errors(samples)
        length = np.hypot(major, minor)
        return cls(len(length), float(np.median(np.abs(major))), float(np.median(np.abs(minor))),
                   float(np.quantile(length, 0.99)), float(np.quantile(length, 0.999)))


# FRONTEND_8_PIXELS: the main stream's pixel errors with frontend-8's detector (moment centroids
# weighed by the hat over a fixed level), measured by this module on frontend-8's code:
# its observations, median |error| along the major / minor axes, 99th and 99.9th percentile of |error| (px)
FRONTEND_8_PIXELS = PixelErrors(38058, 0.087, 0.059, 0.82, 2.05)


@dataclass(frozen=True)
class Repeatability:
    """Does a detection's error repeat under fresh image noise? The same detections (frame and
    circle) under image seeds 0 and 1 at every light: the correlation of their signed pixel
    errors along each axis, the robust sd (1.4826 MAD, px) of the error and of its noise part
    (e0 - e1) / sqrt 2, and how well a Gaussian noise model covers the seed-0 errors of the
    held-out blocks (pixel-space squared Mahalanobis: the floor's to first order) when fitted
    on the training blocks with the detector's features, and with an oracle added: log |error|
    of the same detection under the other seed, which no detector has; and how a model
    fitted to the noise part alone covers it. If even the oracle leaves the tail, and the noise
    part is as heavy-tailed, the tail is in how the detector's errors change with the noise."""

    pairs: int
    correlation: tuple[float, float]
    total_sd: tuple[float, float]
    noise_sd: tuple[float, float]
    features: Calibration
    oracle: Calibration
    noise_part: Calibration


TRACK_LAGS = (1, 2, 5, 10, 20, 50)  # frames between two sightings of a circle


@dataclass(frozen=True)
class TrackCorrelation:
    """Does a detection's error repeat from frame to frame? Along each circle's track on the
    main job's stream, the correlation of the whitened floor errors (robot frame x and y, each
    under the covariance the stream states for it) of two sightings `lags` frames apart, and
    how many such pairs there are. Every estimator here takes a circle's sightings as
    independent; errors that repeat over n frames carry the information of far fewer."""

    lags: tuple[int, ...]
    pairs: tuple[int, ...]
    correlation: tuple[tuple[float, float], ...]


def track_correlation(frame: np.ndarray, landmark: np.ndarray, values: np.ndarray,
                      lags: Sequence[int] = TRACK_LAGS) -> TrackCorrelation:
    """The correlation of `values` (N, 2) between the sightings (`frame`, `landmark`) of one
    landmark `lag` frames apart, per component (NaN with fewer than 3 pairs)."""
    index = {(int(t), int(i)): n for n, (t, i) in enumerate(zip(frame, landmark))}
    pairs, correlation = [], []
    for lag in lags:
        matched = [(n, index[(t + lag, i)]) for (t, i), n in index.items() if (t + lag, i) in index]
        a, b = np.array(matched, int).reshape(-1, 2).T
        pairs.append(len(a))
        correlation.append(tuple(float(np.corrcoef(values[a, k], values[b, k])[0, 1]) if len(a) >= 3 else float("nan")
                                 for k in range(values.shape[1])))
    return TrackCorrelation(tuple(int(v) for v in lags), tuple(pairs), tuple(correlation))


CUT_SHARE = 0.01  # of a circle image's edge out of view: the circle is cut (a wall, the image border, the body)
THIN_BOUNDS = (0.5, 0.75, 1.5)  # px: the bounds of the bins of the true image's minor semi-axis


@dataclass(frozen=True)
class TailGroup:
    """One group of a stream's observations (`tail_anatomy`): its name, its calibration under
    the stated covariance, its share of the observations and its share of the tail (those
    beyond the chi-square 99.9 % point)."""

    name: str
    calibration: Calibration
    share: float
    tail_share: float


def tail_groups(samples: Samples) -> list[tuple[str, np.ndarray]]:
    """The observations of `samples` in exclusive groups, each detection in the first that
    holds it: its circle cut (CUT_SHARE of the edge out of view), a clipped pixel in its fit's
    window, its centre not refined by the ellipse fit, then the rest by the minor semi-axis of
    the circle's true image (THIN_BOUNDS): the places the truth can name where a detector's
    error may not be what its features say."""
    cut = samples.hidden > CUT_SHARE
    clipped = ~cut & (samples.clipped > 0)
    unrefined = ~cut & ~clipped & (samples.features[:, FEATURES.index("not refined")] > 0.5)
    rest = ~(cut | clipped | unrefined)
    b = samples.true_axes[:, 1]
    edges = (0.0, *THIN_BOUNDS, np.inf)
    groups = [("cut: part of its edge out of view", cut), ("a clipped pixel in its window", clipped),
              ("not refined by the ellipse fit", unrefined)]
    for lo, hi in zip(edges[:-1], edges[1:]):
        span = f"b {lo:g}-{hi:g} px" if np.isfinite(hi) else f"b >= {lo:g} px"
        groups.append((f"the rest, {span}", rest & (b >= lo) & (b < hi)))
    return groups


def tail_anatomy(samples: Samples) -> tuple[TailGroup, ...]:
    """Where the tail of `samples`' squared Mahalanobis errors lies (`tail_groups`)."""
    d2 = samples.mahalanobis()
    tail = d2 > CHI2_999
    return tuple(TailGroup(name, Calibration.of(d2[k]), float(k.mean()) if len(k) else 0.0,
                           float(tail[k].sum() / max(tail.sum(), 1))) for name, k in tail_groups(samples))


def view_inputs(samples: Samples) -> np.ndarray:
    """(N, 5) inputs the detector's features lack, for `richer_noise`: log of the minor
    semi-axis a circle at the detection's own floor point would image as (px), whether that is
    under THIN_BOUNDS[0], whether its window holds a clipped pixel, the share clipped, and the
    share of the circle's edge out of view (from the truth: a detector could only estimate it)."""
    config = StreamConfig()
    b = config.camera.circle_images(samples.floor, config.circle_radius)[1][:, 1]
    return np.column_stack([np.log(b), b < THIN_BOUNDS[0], samples.clipped > 0, samples.clipped, samples.hidden])


@dataclass(frozen=True)
class RicherNoise:
    """Would a noise model that knew where the tail lies cover it? Fitted on the training
    blocks (image seed 0, every light) and scored on the held-out ones (image seed 1; pixel-space
    squared Mahalanobis), with the detector's features alone and with `view_inputs` added."""

    features: Calibration
    with_view: Calibration


def richer_noise(data: dict[tuple[float, int], Samples], lights: Sequence[float] = LIGHTS) -> RicherNoise:
    parts = [split(data[(light, 0)], "train") for light in lights] + [split(data[(light, 1)], "held-out") for light in lights]
    train = np.concatenate([np.full(len(s.frame), k < len(lights)) for k, s in enumerate(parts)])
    errors = np.concatenate([np.column_stack(_axis_errors(s)) for s in parts])
    plain = np.concatenate([s.features for s in parts])
    richer = np.column_stack([plain, np.concatenate([view_inputs(s) for s in parts])])
    return RicherNoise(features=held_out_fit([plain, plain], errors, train),
                       with_view=held_out_fit([richer, richer], errors, train))


def held_out_fit(designs: Sequence[np.ndarray], errors: np.ndarray, train: np.ndarray) -> Calibration:
    """The pixel-space squared Mahalanobis errors of the rows not in `train` under the noise
    model fitted to the rows in it: per axis k, log sigma = designs[k] . w by maximum
    likelihood of errors[:, k] (`fit_log_sigma`)."""
    total = np.zeros(int((~train).sum()))
    for k, z in enumerate(designs):
        w = fit_log_sigma(z[train], errors[train, k])
        total += (errors[~train, k] * np.exp(-(z[~train] @ w))) ** 2
    return Calibration.of(total)


def _paired(a: Samples, b: Samples) -> tuple[np.ndarray, np.ndarray]:
    """Indices into a's and b's identified detections of the same (frame, circle)."""
    def keys(s: Samples) -> list[tuple[int, int]]:
        known = s.det_id >= 0
        return list(zip(s.det_frame[known].tolist(), s.det_id[known].tolist()))

    where = {k: n for n, k in enumerate(keys(b))}
    pairs = [(n, where[k]) for n, k in enumerate(keys(a)) if k in where]
    return np.array([p[0] for p in pairs], int), np.array([p[1] for p in pairs], int)


def repeatability(data: dict[tuple[float, int], Samples], lights: Sequence[float] = LIGHTS) -> Repeatability:
    """`Repeatability` of the (light, seed 0) and (light, seed 1) samples of `data`, pooled."""
    features, mine, other, frames = [], [], [], []
    for light in lights:
        a, b = data[(light, 0)], data[(light, 1)]
        i, j = _paired(a, b)
        features.append(a.features[i])
        mine.append(np.column_stack(_axis_errors(a))[i])
        other.append(np.column_stack(_axis_errors(b))[j])
        frames.append(a.frame[i])
    x, e, o, frame = (np.concatenate(v) for v in (features, mine, other, frames))
    train = (frame // BLOCK) % 2 == 0
    noise = (e - o) / np.sqrt(2.0)
    cases = {  # name: (the design matrix of an axis, the errors modelled)
        "features": (lambda axis: x, e),
        "oracle": (lambda axis: np.column_stack([x, np.log(np.abs(o[:, axis]) + 1e-3)]), e),
        "noise_part": (lambda axis: x, noise),
    }
    d2 = {name: held_out_fit([design(0), design(1)], errors, train) for name, (design, errors) in cases.items()}

    def sd(v: np.ndarray) -> float:
        return float(1.4826 * np.median(np.abs(v)))

    return Repeatability(
        pairs=len(x),
        correlation=tuple(float(np.corrcoef(e[:, k], o[:, k])[0, 1]) for k in (0, 1)),
        total_sd=(sd(e[:, 0]), sd(e[:, 1])), noise_sd=(sd(noise[:, 0]), sd(noise[:, 1])),
        features=d2["features"], oracle=d2["oracle"], noise_part=d2["noise_part"],
    )


@dataclass(frozen=True)
class Bin:
    """One range x quality bin: its bounds and its calibration."""

    range: tuple[float, float]
    quality: tuple[float, float] | None
    calibration: Calibration
    radial_bias: float | None  # mean error along the line of sight, fraction of range


def bins(samples: Samples, by_quality: bool = True) -> list[Bin]:
    """Calibration per range bin (and quality bin)."""
    d2, reach, quality, radial = samples.mahalanobis(), samples.reach, samples.quality, samples.radial_error()
    qualities = list(zip(QUALITY_BINS[:-1], QUALITY_BINS[1:])) if by_quality else [None]
    out = []
    for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:]):
        for q in qualities:
            keep = (reach >= lo) & (reach < hi)
            if q is not None:
                keep &= (quality >= q[0]) & (quality < q[1] if q[1] < 1.0 else quality <= 1.0)
            out.append(Bin((lo, hi), q, Calibration.of(d2[keep]),
                           float(np.mean(radial[keep])) if keep.any() else None))
    return out


@dataclass(frozen=True)
class Rates:
    """The detector's recall (circles in view found) and precision (detections that are the
    image of a circle) per range bin, on one (light, seed)'s frames."""

    light: float
    bins: tuple[tuple[float, float], ...]
    in_view: tuple[int, ...]
    recall: tuple[float | None, ...]
    detections: tuple[int, ...]
    precision: tuple[float | None, ...]


def rates(samples: Samples, range_bins: Sequence[float] = (0.0, *RANGE_BINS)) -> Rates:
    edges = list(zip(range_bins[:-1], range_bins[1:]))
    in_view, recall, dets, precision = [], [], [], []
    for lo, hi in edges:
        v = (samples.vis_range >= lo) & (samples.vis_range < hi)
        d = (samples.det_range >= lo) & (samples.det_range < hi)
        in_view.append(int(v.sum()))
        recall.append(float(samples.vis_found[v].mean()) if v.any() else None)
        dets.append(int(d.sum()))
        precision.append(float(samples.det_true[d].mean()) if d.any() else None)
    return Rates(samples.light, tuple(edges), tuple(in_view), tuple(recall), tuple(dets), tuple(precision))


@dataclass(frozen=True)
class Associations:
    """What frontend-8's ground truth changed against frontend-7's on one stream:
    `correct_before`, frontend-7's observations that were right (the image of the circle they
    named, identified alike now); `relabelled`, those it gave another circle's id;
    `now_clutter`, those that are the image of no circle; `now_identified`, its clutter that is
    the image of a circle. Counted on today's detections; the issue's reference is
    FRONTEND_7_CORRECT, counted on frontend-7's own."""

    correct_before: int
    relabelled: int
    now_clutter: int
    now_identified: int
    observations_before: int
    observations_now: int


def associations(samples: Samples) -> Associations:
    old, new = samples.det_gate_id, samples.det_id
    return Associations(
        relabelled=int(np.sum((old >= 0) & (new >= 0) & (old != new))),
        now_clutter=int(np.sum((old >= 0) & (new < 0))),
        now_identified=int(np.sum((old < 0) & (new >= 0))),
        correct_before=int(np.sum((old >= 0) & (old == new))),
        observations_before=int(np.sum(old >= 0)),
        observations_now=int(np.sum(new >= 0)),
    )


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything `vslam-bench calibrate` reports (see the module docstring): the model fitted
    now and the one the stream uses, the training and held-out calibration, the main job's
    stream per bin, per light the stream's calibration, radial bias, detection rates and
    association changes, and the squared Mahalanobis errors for the QQ plot."""

    fitted: NoiseModel
    used: NoiseModel
    train_count: int
    train: Calibration
    held_out: dict[float, Calibration]
    main_bins: tuple[Bin, ...]
    main_range_bins: tuple[Bin, ...]
    streams: dict[float, Calibration]
    stream_range_bins: dict[float, tuple[Bin, ...]]
    radial_bias: dict[float, float]
    rates: dict[float, Rates]
    associations: dict[float, Associations]
    pixel_errors: dict[float, PixelErrors]
    qq: dict[str, np.ndarray]  # sorted squared Mahalanobis errors: "main stream", "held out"
    n_frames: int
    repeats: Repeatability
    score_fitted: CircleScore = CircleScore()
    score_used: CircleScore = CircleScore()
    score_train: tuple[Sorting, ...] = ()  # the fitted score on its training frames
    score_held_out: dict[float, tuple[Sorting, ...]] = field(default_factory=dict)  # the stream's, per light
    score_streams: dict[float, tuple[Sorting, ...]] = field(default_factory=dict)  # the stream's, per light
    doubt_held_out: dict[float, Doubt] = field(default_factory=dict)  # the front-end's score, per light
    doubt_streams: dict[float, Doubt] = field(default_factory=dict)
    optics: Optics | None = None  # set: the frames went through these optics, scored with the fit now
    tracks: TrackCorrelation | None = None  # the main job's stream; None: not measured
    anatomy: tuple[TailGroup, ...] = ()  # the main job's stream; (): not measured
    richer: RicherNoise | None = None
    estimators: ConsistencyResult | None = None  # the main job's stream with these optics; None: not run

    @property
    def largest_difference(self) -> float:
        """The largest difference between a weight fitted now and the stream's."""
        pairs = zip(self.fitted.major + self.fitted.minor, self.used.major + self.used.minor)
        return max(abs(a - b) for a, b in pairs)

    @property
    def score_difference(self) -> float:
        """The largest difference between a circle-score weight fitted now and the front-end's."""
        return max(abs(a - b) for a, b in zip(self.score_fitted.weights, self.score_used.weights))

    @property
    def matches(self) -> bool:
        """Whether the stream's noise model and circle score are this fit (to their last rounded
        digit and the optimiser's tolerance)."""
        return max(self.largest_difference, self.score_difference) <= FIT_TOLERANCE


def calibrate(scenario: Scenario | None = None, every: int = 1, workers: int = 1,
              optics: Optics | None = None, estimators: Sequence[EstimatorSpec] = (), seeds: int = 0,
              cache: RunCache | None = None, timeout: float | None = None) -> CalibrationResult:
    """Sample, fit and score (see the module docstring); with `estimators` and `seeds`, run them
    on `seeds` Monte Carlo seeds of the main job's stream made through `optics` (its stream and
    run caches those of `scenario` and `cache`)."""
    scenario = scenario or Scenario(cache_dir=None)
    data = sample(scenario, LIGHTS, SEEDS, every, workers, optics)
    train = [split(data[(light, 0)], "train") for light in LIGHTS]
    fitted = fit_noise(train)
    score = fit_circle_score(train)
    used, score_used = StreamConfig().noise, CircleScore()
    if optics is not None:  # the stream with these optics states what is fitted now
        used, score_used = fitted, score
        data = {key: s.restated(fitted) for key, s in data.items()}
        train = [split(data[(light, 0)], "train") for light in LIGHTS]
    held = {light: split(data[(light, 1)], "held-out") for light in LIGHTS}
    main = data[(MAIN_LIGHT, 0)]
    checked = None
    if estimators and seeds:
        stream_of = replace(scenario, light=MAIN_LIGHT, image_seed=SEEDS[0], optics=optics, noise=used)
        checked = run_consistency(estimators, seeds, stream_of, workers=workers, cache=cache, timeout=timeout)
    streams = {light: data[(light, 0)] for light in LIGHTS}
    return CalibrationResult(
        fitted=fitted,
        used=used,
        train_count=sum(len(s.frame) for s in train),
        train=Calibration.of(np.concatenate([s.mahalanobis() for s in train])),
        held_out={light: Calibration.of(s.mahalanobis()) for light, s in held.items()},
        main_bins=tuple(bins(main)),
        main_range_bins=tuple(bins(main, by_quality=False)),
        streams={light: Calibration.of(s.mahalanobis()) for light, s in streams.items()},
        stream_range_bins={light: tuple(bins(s, by_quality=False)) for light, s in streams.items()},
        radial_bias={light: float(np.mean(s.radial_error())) for light, s in streams.items()},
        rates={light: rates(s) for light, s in streams.items()},
        associations={light: associations(s) for light, s in streams.items()},
        pixel_errors={light: PixelErrors.of(s) for light, s in streams.items()},
        qq={"main stream": np.sort(main.mahalanobis()),
            "held out": np.sort(np.concatenate([s.mahalanobis() for s in held.values()]))},
        n_frames=main.n_frames,
        repeats=repeatability(data),
        tracks=track_correlation(main.frame, main.landmark, main.whitened()),
        anatomy=tail_anatomy(main),
        richer=richer_noise(data),
        score_fitted=score,
        score_used=score_used,
        score_train=sorting(score, train),
        score_held_out={light: sorting(score_used, [s]) for light, s in held.items()},
        score_streams={light: sorting(score_used, [s]) for light, s in streams.items()},
        doubt_held_out={light: doubt(score_used, [s]) for light, s in held.items()},
        doubt_streams={light: doubt(score_used, [s]) for light, s in streams.items()},
        optics=optics,
        estimators=checked,
    )
