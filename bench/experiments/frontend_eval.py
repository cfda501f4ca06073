"""The camera half of results/filters.md: the light filter and circle detection on rendered
frames, where the truth is known per pixel.

For light in {0, 0.25, 0.5, 1, 2} a seeded drive through the demo corridor is rendered; per
frame the light mask is scored against the true highlight mask (IoU), and detection, with and
without `remove_light`, against the circles truly in view: precision, recall, centre error in
pixels and on the floor. Detected centres are compared after the perspective correction (the
floor conic of the ellipse, projected back), and the uncorrected ellipse centre is shown too.
The measured recall against range gives the camera's real detection range (the front-end's
noise model is fitted on the building's frames instead: `bench.experiments.calibration`). Speeds are medians of repeats on one core.

`evaluate_rendered()` returns a `RenderedResult`; `bench.reports.frontend` turns it into that half
of results/filters.md and results/figures/frontend_*.png (`vslam-bench filters`).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from bench.experiments.calibration import LIGHTS as CALIBRATION_LIGHTS, Rates, rates, sample
from bench.frontend import pipeline
from bench.frontend.scenario import Scenario
from bench.frontend.stream import build_stream, exposures
from bench.sim import building
from bench.sim.camera import DEFAULT_CAMERA, Camera
from bench.sim.render import Frame, World, demo_world, render
from estimators import Odometry
from estimators.models import between, observe_many
from filters.detection import Detection, detect_circles
from filters.light import FRAME_MIN_CHROMA, FRAME_PATCH, frame_light_mask, light_mask, remove_light

LIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0)
FRAMES = 80  # per light level
SEED = 7
PIXEL_GATE = 2.0  # px: a detection within this of a true centre's image found that circle
RANGE_BINS = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 12.0)
RECALL_RANGE = 4.0  # m: recall is quoted for circles in view at most this far
FIGURE_POSE = (16.2, -0.2, -0.15)  # m, m, rad: the frame of the figure, under FIGURE_LIGHTS
FIGURE_LIGHTS = (0.0, 1.0, 2.0)


def drive(n: int = FRAMES, seed: int = SEED, length: float = 26.0) -> np.ndarray:
    """A weaving drive along the demo corridor: (n, 3) poses."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.6, length, n)
    y = 0.45 * np.sin(x / 2.3) + rng.normal(0.0, 0.05, n)
    theta = 0.25 * np.cos(x / 2.3) + rng.normal(0.0, 0.03, n)
    return np.column_stack([x, y, theta])


def odometry_of(poses: np.ndarray) -> list[Odometry]:
    """Noise-free odometry between consecutive poses (the stream's hash needs some)."""
    cov = np.diag([1e-4, 1e-4, 1e-5])
    return [Odometry(between(a, b), cov) for a, b in zip(poses[:-1], poses[1:])]


def match_pixels(found: np.ndarray, truth: np.ndarray, gate: float = PIXEL_GATE) -> np.ndarray:
    """For each found centre (N, 2) the index of its true centre (M, 2), or -1: nearest
    first, one detection per circle, within `gate` pixels."""
    out = np.full(len(found), -1)
    if len(found) == 0 or len(truth) == 0:
        return out
    d = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2)
    used: set[int] = set()
    for i in np.argsort(d.min(axis=1)):
        j = int(np.argmin(d[i]))
        if d[i, j] <= gate and j not in used:
            used.add(j)
            out[i] = j
    return out


@dataclass
class Tally:
    """Detection scores accumulated over frames: counts, and per found circle its corrected
    centre error vector (px), its uncorrected ellipse-centre error (px), its floor error (m),
    the circle's range and the squared Mahalanobis error under the observation covariance;
    per circle in view its range and whether it was found."""

    detections: int = 0
    matched: int = 0
    in_range: int = 0
    found_in_range: int = 0
    px: list = field(default_factory=list)
    px_ellipse: list = field(default_factory=list)
    metres: list = field(default_factory=list)
    metres_range: list = field(default_factory=list)
    nees: list = field(default_factory=list)
    ranges: list = field(default_factory=list)
    found: list = field(default_factory=list)

    def add(self, frame: Frame, pose: np.ndarray, detections: list[Detection],
            world, camera: Camera) -> None:
        floor = pipeline.floor_positions(detections, camera)
        on_floor = np.all(np.isfinite(floor), axis=1)
        corrected = np.full_like(floor, np.inf)
        if on_floor.any():
            corrected[on_floor] = camera.project(floor[on_floor])[0]
        centres = np.array([d.centre for d in detections]).reshape(-1, 2)
        which = match_pixels(corrected, frame.landmark_px)
        local = observe_many(np.broadcast_to(pose, (len(world.landmarks), 3)), world.landmarks)
        index = {int(i): k for k, i in enumerate(world.ids)}
        true_xy = local[[index[int(i)] for i in frame.landmark_ids]].reshape(-1, 2)
        reach = camera.foot_range(true_xy)
        hit = np.zeros(len(frame.landmark_ids), bool)
        hit[which[which >= 0]] = True
        self.detections += len(detections)
        self.matched += int((which >= 0).sum())
        self.in_range += int((reach <= RECALL_RANGE).sum())
        self.found_in_range += int((hit & (reach <= RECALL_RANGE)).sum())
        self.ranges.extend(reach.tolist())
        self.found.extend(hit.tolist())
        good = np.flatnonzero(which >= 0)
        if len(good) == 0:
            return
        j = which[good]
        self.px.extend((corrected[good] - frame.landmark_px[j]).tolist())
        self.px_ellipse.extend(np.linalg.norm(centres[good] - frame.landmark_px[j], axis=1))
        err = floor[good] - true_xy[j]
        self.metres.extend(np.linalg.norm(err, axis=1).tolist())
        self.metres_range.extend(reach[j].tolist())
        cov = pipeline.observation_covariance([detections[i] for i in good], floor[good], camera)
        self.nees.extend(np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err).tolist())

    @property
    def precision(self) -> float:
        return self.matched / self.detections if self.detections else float("nan")

    @property
    def recall(self) -> float:
        return self.found_in_range / self.in_range if self.in_range else float("nan")

    def px_norm(self) -> np.ndarray:
        return np.linalg.norm(np.array(self.px).reshape(-1, 2), axis=1)

    @property
    def px_median(self) -> float:
        """Median perspective-corrected centre error (px); NaN if nothing was found."""
        return float(np.median(self.px_norm())) if self.px else float("nan")

    @property
    def px_p90(self) -> float:
        """90th percentile of the corrected centre error (px)."""
        return float(np.percentile(self.px_norm(), 90)) if self.px else float("nan")

    @property
    def px_ellipse_median(self) -> float:
        """Median error of the imaged ellipse's own centre (px)."""
        return float(np.median(self.px_ellipse)) if self.px_ellipse else float("nan")

    @property
    def floor_median(self) -> float:
        """Median floor error (m)."""
        return float(np.median(self.metres)) if self.metres else float("nan")

    def by_range(self) -> list[tuple[float, float, int, float]]:
        """(low, high, circles, recall) per range bin."""
        r = np.array(self.ranges)
        f = np.array(self.found, bool)
        rows = []
        for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:]):
            sel = (r >= lo) & (r < hi)
            rows.append((lo, hi, int(sel.sum()), float(f[sel].mean()) if sel.any() else float("nan")))
        return rows

    def noise_by_range(self) -> list[tuple[int, float, float, float, float, float]]:
        """(found, RMS u px, RMS v px, mean range m, median floor error cm, mean squared
        Mahalanobis error) per range bin, over the found circles."""
        px = np.array(self.px).reshape(-1, 2)
        r = np.array(self.metres_range)
        m = np.array(self.metres)
        nees = np.array(self.nees)
        rows = []
        for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:]):
            sel = (r >= lo) & (r < hi)
            if not sel.any():
                rows.append((0, *[float("nan")] * 5))
                continue
            rms = np.sqrt(np.mean(px[sel] ** 2, axis=0))
            rows.append((int(sel.sum()), float(rms[0]), float(rms[1]), float(r[sel].mean()),
                         100 * float(np.median(m[sel])), float(nees[sel].mean())))
        return rows


def overlap(mask: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(intersection, union) pixel counts, to pool over frames: IoU = sum(i) / sum(u)."""
    return np.array([int((mask & truth).sum()), int((mask | truth).sum())])


def pooled_iou(counts: list[np.ndarray]) -> float:
    inter, union = np.sum(counts, axis=0) if counts else (0, 0)
    return inter / union if union else float("nan")


# The light masks scored against the truth, (image, roi) -> mask: the paper's eq. 3 on the whole
# frame, then one addition at a time up to the front-end's mask (`frame_light_mask`, the mask
# `remove_light(image, roi)` works on), and that mask without the ROI.
MASKS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "eq. 3 on the whole frame, 15 px patch (the paper)": lambda im, roi: light_mask(im),
    "+ ROI: t* from the ROI's histogram, nothing outside masked": lambda im, roi: light_mask(im, 15, roi),
    f"+ chroma >= {FRAME_MIN_CHROMA * 255:.0f} levels or saturated":
        lambda im, roi: light_mask(im, 15, roi, min_chroma=FRAME_MIN_CHROMA),
    "+ reopened (dilated) by the patch":
        lambda im, roi: light_mask(im, 15, roi, min_chroma=FRAME_MIN_CHROMA, reopen=True),
    f"+ {FRAME_PATCH} px patch: the front-end's mask": frame_light_mask,
    "the front-end's mask without the ROI": lambda im, roi: frame_light_mask(im),
}


@dataclass(frozen=True)
class LevelResult:
    light: float
    highlight_share: float
    iou_frame: dict[str, float]  # per mask of MASKS, pooled over the frames
    iou_floor: dict[str, float]  # the same over the pixels that see the floor
    mask_off_floor: dict[str, float]  # share of each mask's pixels that do not see the floor
    psnr_floor: tuple[float, float]  # raw, remove_light: against the true diffuse image
    removed_share: float  # of the true specular light on the floor's highlights, the share removed
    raw: Tally
    filtered: Tally


def evaluate_level(light: float, poses: np.ndarray, camera: Camera = DEFAULT_CAMERA
                   ) -> LevelResult:
    """Scores at one light level; the filter runs as the front-end runs it, on its ROI."""
    world = demo_world(SEED)
    roi = pipeline.floor_roi(camera)
    raw = Tally()
    filtered = Tally()
    shares = []
    ious = {k: [] for k in MASKS}
    ious_floor = {k: [] for k in MASKS}
    off_floor = {k: [] for k in MASKS}
    squares = np.zeros(3)  # sum of squared errors raw, filtered; count
    light_sums = np.zeros(2)  # over the floor's true highlights: removed, true specular
    rng = np.random.default_rng(SEED + int(100 * light))
    for pose, e in zip(poses, exposures(len(poses), 0.08, rng)):
        frame = render(world, pose, light, rng, exposure=float(e), camera=camera)
        shares.append(frame.highlight_mask.mean())
        raw.add(frame, pose, list(pipeline.detections_in(frame.image, camera)), world, camera)
        for name, make in MASKS.items():
            mask = make(frame.image, roi)
            ious[name].append(overlap(mask, frame.highlight_mask))
            ious_floor[name].append(overlap(mask & frame.floor, frame.highlight_mask & frame.floor))
            off_floor[name].append((mask & ~frame.floor).sum() / max(int(mask.sum()), 1))
        cleaned = remove_light(frame.image, roi)
        truth = frame.diffuse[frame.floor].astype(np.float64)
        squares += [np.sum((frame.image[frame.floor] - truth) ** 2),
                    np.sum((cleaned[frame.floor] - truth) ** 2), truth.size]
        lit = frame.floor & frame.highlight_mask
        image = frame.image[lit].astype(np.float64)
        light_sums += [np.sum(image - cleaned[lit]), np.sum(image - frame.diffuse[lit])]
        filtered.add(frame, pose, list(pipeline.detections_in(cleaned, camera)), world, camera)

    def mean(values: list) -> float:
        return float(np.mean(values)) if values else float("nan")

    def psnr(sse: float) -> float:
        return 10 * np.log10(255.0**2 * squares[2] / sse) if sse > 0 else float("inf")

    return LevelResult(light, mean(shares), {k: pooled_iou(v) for k, v in ious.items()},
                       {k: pooled_iou(v) for k, v in ious_floor.items()},
                       {k: mean(v) for k, v in off_floor.items()},
                       (psnr(squares[0]), psnr(squares[1])),
                       light_sums[0] / light_sums[1] if light_sums[1] > 0 else float("nan"),
                       raw, filtered)


def median_ms(fn, repeats: int = 7, inner: int = 20) -> float:
    """Median over `repeats` of the mean wall time of `inner` calls, in ms."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t) / inner * 1e3)
    return float(np.median(times))


def speeds(camera: Camera = DEFAULT_CAMERA) -> tuple[dict[str, float], str]:
    """Median ms per 320 x 240 frame on one core: render (demo corridor and simulated
    building), detection (both methods), the light filter; and what the building holds."""
    cv2.setNumThreads(1)
    world = demo_world(SEED)
    poses = drive(40)
    rng = np.random.default_rng(SEED)
    frames = [render(world, p, 1.0, rng, camera=camera) for p in poses]
    roi = pipeline.floor_roi(camera)
    cycle = itertools.count()

    def next_frame() -> np.ndarray:
        return frames[next(cycle) % len(frames)].image

    out = {
        "render": median_ms(lambda: render(world, poses[next(cycle) % len(poses)], 1.0, rng,
                                           camera=camera)),

        "detect": median_ms(lambda: detect_circles(next_frame(), roi=roi)),
        "detect cv-blob": median_ms(lambda: detect_circles(next_frame(), roi=roi,
                                                           method="cv-blob")),
        "detect + refine centres": median_ms(lambda: pipeline.detections_in(next_frame(), camera)),
    }
    out["render building"], holds = _render_building_ms(camera)
    out["light_mask"] = median_ms(lambda: frame_light_mask(next_frame(), roi), repeats=5, inner=5)
    out["remove_light"] = median_ms(lambda: remove_light(next_frame(), roi), repeats=5, inner=5)
    return out, holds


def _render_building_ms(camera: Camera) -> tuple[float, str]:
    """Median ms per frame rendering the simulated building (bench.sim.building) along its
    first corridor, and what it holds."""
    b = building.build(0)
    world = World(landmarks=b.landmarks, polarity=b.polarity, walls=b.walls, lamps=b.lamps,
                  sun=b.sun, ids=b.ids, lamp_height=building.CEILING)
    start = building.route_waypoints()[0]
    poses = [np.array([start[0] + 0.5 * i, start[1], 0.0]) for i in range(40)]
    rng = np.random.default_rng(SEED)
    cycle = itertools.count()
    ms = median_ms(lambda: render(world, poses[next(cycle) % len(poses)], 1.0, rng,
                                  camera=camera))
    return ms, f"{len(world.walls)} walls, {len(world.lamps)} lamps, {len(world.landmarks)} circles"


def method_comparison(camera: Camera = DEFAULT_CAMERA) -> dict[str, tuple[Tally, Tally]]:
    """Precision and recall of both detection methods at light 0 and 1 (no light filter)."""
    world = demo_world(SEED)
    poses = drive(40, seed=SEED + 1)
    roi = pipeline.floor_roi(camera)
    out = {}
    for method in ("moments", "cv-blob"):
        tallies = []
        for light in (0.0, 1.0):
            rng = np.random.default_rng(SEED)
            tally = Tally()
            for pose in poses:
                frame = render(world, pose, light, rng, camera=camera)
                dets = detect_circles(frame.image, roi=roi, method=method)
                tally.add(frame, pose, dets, world, camera)
            tallies.append(tally)
        out[method] = tuple(tallies)
    return out


def imaged_size(camera: Camera, reach: float, radius: float = 0.10) -> np.ndarray:
    """(width, height) px of the image of a circle `reach` m straight ahead of the camera."""
    ring = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    pts = np.column_stack([camera.mount_forward + reach + radius * np.cos(ring),
                           radius * np.sin(ring)])
    uv, _ = camera.project(pts)
    return np.ptp(uv, axis=0)


@dataclass(frozen=True)
class Panel:
    """One image of the frames figure, with the circles detected on it where they are shown."""

    title: str
    image: np.ndarray  # RGB, or a boolean mask
    detections: tuple[Detection, ...] | None = None


@dataclass(frozen=True)
class FigureRow:
    """The frame at FIGURE_POSE under one light level: image, true highlights, light mask, filtered."""

    light: float
    panels: tuple[Panel, ...]


def figure_rows(camera: Camera = DEFAULT_CAMERA) -> tuple[FigureRow, ...]:
    world = demo_world(SEED)
    pose = np.array(FIGURE_POSE)
    roi = pipeline.floor_roi(camera)
    rows = []
    for light in FIGURE_LIGHTS:
        frame = render(world, pose, light, np.random.default_rng(SEED), camera=camera)
        cleaned = remove_light(frame.image, roi)
        rows.append(FigureRow(light, (
            Panel("image + detections", frame.image, tuple(detect_circles(frame.image, roi=roi))),
            Panel("true highlight mask", frame.highlight_mask),
            Panel("light_mask (front-end, ROI)", frame_light_mask(frame.image, roi)),
            Panel("remove_light(image, roi) + detections", cleaned, tuple(detect_circles(cleaned, roi=roi))),
        )))
    return tuple(rows)


@dataclass(frozen=True)
class StreamRow:
    """The front-end stream of a drive at light 1, with or without the filter."""

    use_filter: bool
    config_hash: str
    totals: dict[str, int]


def stream_rows(camera: Camera = DEFAULT_CAMERA) -> tuple[StreamRow, ...]:
    world = demo_world(SEED)
    poses = drive(40, seed=SEED + 2)
    odo = odometry_of(poses)
    rows = []
    for use_filter in (False, True):
        cfg = pipeline.StreamConfig(light=1.0, use_filter=use_filter, seed=SEED, camera=camera)
        stream = build_stream(world, poses, odo, cfg, cache_dir=None)
        rows.append(StreamRow(use_filter, stream.config_hash, stream.totals()))
    return tuple(rows)


@dataclass(frozen=True)
class RenderedResult:
    camera: Camera
    horizon: float  # image row of the horizon
    levels: tuple[LevelResult, ...]  # one per light of LIGHTS
    speeds: dict[str, float]  # ms per frame, one core
    building: str  # what the simulated building holds
    methods: dict[str, tuple[Tally, Tally]]  # per detection method: light 0, light 1
    reach: float  # m: the farthest range bin with recall >= 50 % (light 0, raw)
    imaged_size: tuple[float, float]  # (width, height) px of a circle at that reach
    streams: tuple[StreamRow, ...]  # without, with the filter
    figure: tuple[FigureRow, ...]
    building_rates: tuple[Rates, ...] = ()  # the detector on the building's route, per light

    @property
    def base(self) -> Tally:
        """Light 0, no filter: where the pixel noise and the detection range are measured."""
        return self.levels[0].raw


def building_rates(workers: int = 1) -> tuple[Rates, ...]:
    """The detector's recall and precision per range on every frame of the building's route
    (the main job's stream, image seed 0), at each light of `bench.experiments.calibration`."""
    data = sample(Scenario(cache_dir=None), CALIBRATION_LIGHTS, (0,), every=1, workers=workers)
    return tuple(rates(data[(light, 0)]) for light in CALIBRATION_LIGHTS)


def evaluate_rendered(camera: Camera = DEFAULT_CAMERA, workers: int = 1) -> RenderedResult:
    """The light filter and circle detection on rendered frames (see the module docstring)."""
    cv2.setNumThreads(1)
    poses = drive()
    levels = tuple(evaluate_level(light, poses, camera) for light in LIGHTS)
    speed, holds = speeds(camera)
    methods = method_comparison(camera)
    base = levels[0].raw
    reach = max((hi for lo, hi, n, r in base.by_range() if n and r >= 0.5), default=0.0)
    width, height = imaged_size(camera, reach)
    horizon = camera.centre[1] - camera.focal * np.tan(np.radians(camera.tilt_deg))
    return RenderedResult(camera, float(horizon), levels, speed, holds, methods, reach,
                          (float(width), float(height)), stream_rows(camera), figure_rows(camera),
                          building_rates(workers))
