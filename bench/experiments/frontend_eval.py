"""The camera half of results/filters.md: the light filter and circle detection on rendered
frames, where the truth is known per pixel.

For light in {0, 0.25, 0.5, 1, 2} a seeded drive through the demo corridor is rendered; per
frame the light mask is scored against the true highlight mask (IoU), and detection, with and
without `remove_light`, against the circles truly in view: precision, recall, centre error in
pixels and on the floor. Detected centres are compared after the perspective correction (the
floor conic of the ellipse, projected back), and the uncorrected ellipse centre is shown too.
The measured pixel error sets the front-end's PIXEL_SIGMA; the measured recall against range
gives the camera's real detection range. Speeds are medians of repeats on one core.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from bench.frontend import stream as frontend
from bench.sim.camera import DEFAULT_CAMERA, Camera
from bench.core.machine import machine_line
from bench.sim.render import Frame, World, demo_world, render
from estimators import Odometry
from estimators.models import between, observe_many
from filters.detection import Detection, detect_circles

LIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0)
FRAMES = 80  # per light level
SEED = 7
PIXEL_GATE = 2.0  # px: a detection within this of a true centre's image found that circle
RANGE_BINS = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 12.0)
RECALL_RANGE = 4.0  # m: recall is quoted for circles in view at most this far
FIGURES = Path("results") / "figures"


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
        floor = frontend.floor_positions(detections, camera)
        on_floor = np.all(np.isfinite(floor), axis=1)
        corrected = np.full_like(floor, np.inf)
        if on_floor.any():
            corrected[on_floor] = camera.project(floor[on_floor])[0]
        centres = np.array([d.centre for d in detections]).reshape(-1, 2)
        which = match_pixels(corrected, frame.landmark_px)
        local = observe_many(np.broadcast_to(pose, (len(world.landmarks), 3)), world.landmarks)
        index = {int(i): k for k, i in enumerate(world.ids)}
        true_xy = local[[index[int(i)] for i in frame.landmark_ids]].reshape(-1, 2)
        reach = np.hypot(true_xy[:, 0] - camera.mount_forward, true_xy[:, 1])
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
        cov = frontend.observation_covariance(floor[good], camera)
        self.nees.extend(np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err).tolist())

    @property
    def precision(self) -> float:
        return self.matched / self.detections if self.detections else float("nan")

    @property
    def recall(self) -> float:
        return self.found_in_range / self.in_range if self.in_range else float("nan")

    def px_norm(self) -> np.ndarray:
        return np.linalg.norm(np.array(self.px).reshape(-1, 2), axis=1)


def overlap(mask: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(intersection, union) pixel counts, to pool over frames: IoU = sum(i) / sum(u)."""
    return np.array([int((mask & truth).sum()), int((mask | truth).sum())])


def pooled_iou(counts: list[np.ndarray]) -> float:
    inter, union = np.sum(counts, axis=0) if counts else (0, 0)
    return inter / union if union else float("nan")


def light_filter():
    """The module filters.light, or None if it is not there yet."""
    try:
        from filters import light
    except ImportError:
        return None
    return light


def mask_variants(light) -> dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]]:
    """The light masks scored against the truth, (image, roi) -> mask: the paper's eq. 3 on
    the whole frame, then one addition at a time up to the front-end's mask, and that mask
    without the ROI."""
    chroma = light.FRAME_MIN_CHROMA
    return {
        "eq. 3 on the whole frame, 15 px patch (the paper)": lambda im, roi: light.light_mask(im),
        "+ ROI: t* from the ROI's histogram, nothing outside masked":
            lambda im, roi: light.light_mask(im, 15, roi),
        f"+ chroma >= {chroma * 255:.0f} levels or saturated":
            lambda im, roi: light.light_mask(im, 15, roi, min_chroma=chroma),
        "+ reopened (dilated) by the patch":
            lambda im, roi: light.light_mask(im, 15, roi, min_chroma=chroma, reopen=True),
        f"+ {light.FRAME_PATCH} px patch: the front-end's mask": partial(front_end_mask, light),
        "the front-end's mask without the ROI":
            lambda im, roi: front_end_mask(light, im, None),
    }


def front_end_mask(light, image: np.ndarray, roi: np.ndarray | None) -> np.ndarray:
    """The mask `remove_light(image, roi)` works on (its defaults, filters.light)."""
    return light.light_mask(image, light.FRAME_PATCH, roi, min_chroma=light.FRAME_MIN_CHROMA,
                            reopen=True)


@dataclass
class LevelResult:
    light: float
    highlight_share: float
    iou_frame: dict[str, float]  # per mask variant, pooled over the frames
    iou_floor: dict[str, float]  # the same over the pixels that see the floor
    mask_off_floor: dict[str, float]  # share of each mask's pixels that do not see the floor
    psnr_floor: tuple[float, float]  # raw, remove_light: against the true diffuse image
    removed_share: float  # of the true specular light on the floor's highlights, the share removed
    raw: Tally
    filtered: Tally | None


def evaluate_level(light: float, poses: np.ndarray, camera: Camera = DEFAULT_CAMERA
                   ) -> LevelResult:
    """Scores at one light level; the filter runs as the front-end runs it, on its ROI."""
    world = demo_world(SEED)
    filt = light_filter()
    variants = mask_variants(filt) if filt else {}
    roi = frontend.floor_roi(camera)
    raw = Tally()
    filtered = Tally() if filt else None
    shares = []
    ious = {k: [] for k in variants}
    ious_floor = {k: [] for k in variants}
    off_floor = {k: [] for k in variants}
    squares = np.zeros(3)  # sum of squared errors raw, filtered; count
    light_sums = np.zeros(2)  # over the floor's true highlights: removed, true specular
    rng = np.random.default_rng(SEED + int(100 * light))
    for pose, e in zip(poses, frontend.exposures(len(poses), 0.08, rng)):
        frame = render(world, pose, light, rng, exposure=float(e), camera=camera)
        shares.append(frame.highlight_mask.mean())
        raw.add(frame, pose, detect_circles(frame.image, roi=roi), world, camera)
        if not filt:
            continue
        for name, make in variants.items():
            mask = make(frame.image, roi)
            ious[name].append(overlap(mask, frame.highlight_mask))
            ious_floor[name].append(overlap(mask & frame.floor, frame.highlight_mask & frame.floor))
            off_floor[name].append((mask & ~frame.floor).sum() / max(int(mask.sum()), 1))
        cleaned = filt.remove_light(frame.image, roi)
        truth = frame.diffuse[frame.floor].astype(np.float64)
        squares += [np.sum((frame.image[frame.floor] - truth) ** 2),
                    np.sum((cleaned[frame.floor] - truth) ** 2), truth.size]
        lit = frame.floor & frame.highlight_mask
        image = frame.image[lit].astype(np.float64)
        light_sums += [np.sum(image - cleaned[lit]), np.sum(image - frame.diffuse[lit])]
        filtered.add(frame, pose, detect_circles(cleaned, roi=roi), world, camera)

    def mean(values: list) -> float:
        return float(np.mean(values)) if values else float("nan")

    def psnr(sse: float) -> float:
        return 10 * np.log10(255.0**2 * squares[2] / sse) if sse > 0 else float("inf")

    return LevelResult(light, mean(shares), {k: pooled_iou(v) for k, v in ious.items()},
                       {k: pooled_iou(v) for k, v in ious_floor.items()},
                       {k: mean(v) for k, v in off_floor.items()},
                       (psnr(squares[0]), psnr(squares[1])) if filt else (float("nan"),) * 2,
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
    building), detection (both methods), the light filter if it exists; and what the
    building holds."""
    cv2.setNumThreads(1)
    world = demo_world(SEED)
    poses = drive(40)
    rng = np.random.default_rng(SEED)
    frames = [render(world, p, 1.0, rng, camera=camera) for p in poses]
    roi = frontend.floor_roi(camera)
    cycle = itertools.count()

    def next_frame() -> np.ndarray:
        return frames[next(cycle) % len(frames)].image

    out = {
        "render": median_ms(lambda: render(world, poses[next(cycle) % len(poses)], 1.0, rng,
                                           camera=camera)),

        "detect": median_ms(lambda: detect_circles(next_frame(), roi=roi)),
        "detect cv-blob": median_ms(lambda: detect_circles(next_frame(), roi=roi,
                                                           method="cv-blob")),
    }
    out["render building"], building = _render_building_ms(camera)
    filt = light_filter()
    if filt:
        out["light_mask"] = median_ms(lambda: front_end_mask(filt, next_frame(), roi), repeats=5,
                                      inner=5)
        out["remove_light"] = median_ms(lambda: filt.remove_light(next_frame(), roi), repeats=5,
                                        inner=5)
    return out, building


def _render_building_ms(camera: Camera) -> tuple[float, str]:
    """Median ms per frame rendering the simulated building (bench.sim.building, another
    module: NaN if it is not there) along its first corridor, and what it holds."""
    try:
        from bench.sim import building
    except ImportError:
        return float("nan"), "not available"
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
    roi = frontend.floor_roi(camera)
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


def recall_by_range(tally: Tally) -> list[tuple[float, float, int, float]]:
    """(low, high, circles, recall) per range bin."""
    r = np.array(tally.ranges)
    f = np.array(tally.found, bool)
    rows = []
    for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:]):
        sel = (r >= lo) & (r < hi)
        rows.append((lo, hi, int(sel.sum()), float(f[sel].mean()) if sel.any() else float("nan")))
    return rows


def imaged_size(camera: Camera, reach: float, radius: float = 0.10) -> np.ndarray:
    """(width, height) px of the image of a circle `reach` m straight ahead of the camera."""
    ring = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    pts = np.column_stack([camera.mount_forward + reach + radius * np.cos(ring),
                           radius * np.sin(ring)])
    uv, _ = camera.project(pts)
    return np.ptp(uv, axis=0)


def noise_by_range(tally: Tally) -> list[tuple[int, float, float, float, float, float]]:
    """(found, RMS u px, RMS v px, mean range m, median floor error cm, mean squared
    Mahalanobis error) per range bin, over the found circles."""
    px = np.array(tally.px).reshape(-1, 2)
    r = np.array(tally.metres_range)
    m = np.array(tally.metres)
    nees = np.array(tally.nees)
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


def fit_pixel_model(noise: list[tuple[int, float, float, float, float, float]]
                    ) -> tuple[float, float]:
    """(a, b) of sd = a + b * range fitted to the per-bin RMS (both axes), weighted by count."""
    rows = [(n, np.sqrt(0.5 * (u * u + v * v)), mid) for n, u, v, mid, _, _ in noise if n]
    if len(rows) < 2:
        return float("nan"), float("nan")
    w, sd, mid = (np.array(c, float) for c in zip(*rows))
    design = np.column_stack([np.ones_like(mid), mid]) * np.sqrt(w)[:, None]
    a, b = np.linalg.lstsq(design, sd * np.sqrt(w), rcond=None)[0]
    return float(a), float(b)


def _fmt(x: float, digits: int = 2) -> str:
    return "n/a" if x != x else f"{x:.{digits}f}"


def _scores(t: Tally | None) -> list[str]:
    if t is None:
        return ["not available"] * 4
    px = t.px_norm()
    return [_fmt(t.precision), _fmt(t.recall),
            f"{_fmt(float(np.median(px)))} / {_fmt(float(np.percentile(px, 90)))}" if len(px)
            else "n/a",
            _fmt(float(np.median(t.metres)) * 100, 1) if t.metres else "n/a"]


def _pyplot():
    """matplotlib.pyplot on the file-only Agg backend (imported when a figure is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure_frames(camera: Camera, path: Path) -> None:
    plt = _pyplot()
    from matplotlib.patches import Ellipse

    world = demo_world(SEED)
    filt = light_filter()
    pose = np.array([16.2, -0.2, -0.15])
    levels = (0.0, 1.0, 2.0)
    cols = 4 if filt else 2
    fig, axes = plt.subplots(len(levels), cols, figsize=(3.2 * cols, 2.6 * len(levels)))
    roi = frontend.floor_roi(camera)
    for r, light in enumerate(levels):
        frame = render(world, pose, light, np.random.default_rng(SEED), camera=camera)
        panels = [("image + detections", frame.image), ("true highlight mask",
                                                        frame.highlight_mask)]
        if filt:
            panels += [("light_mask (front-end, ROI)", front_end_mask(filt, frame.image, roi)),
                       ("remove_light(image, roi) + detections", filt.remove_light(frame.image, roi))]
        for c, (title, img) in enumerate(panels):
            ax = axes[r, c]
            ax.imshow(img, cmap="gray" if img.ndim == 2 else None, interpolation="nearest")
            if "detections" in title:
                for d in detect_circles(img, roi=roi):
                    ax.add_patch(Ellipse(
                        tuple(d.centre), 2 * d.axes[0] + 2, 2 * d.axes[1] + 2,
                        angle=np.degrees(d.angle), fill=False, lw=0.8,
                        color="cyan" if d.white else "magenta"))
            ax.set_title(f"light {light:g}: {title}", fontsize=7)
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _figure_range(results: list[LevelResult], path: Path) -> None:
    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    mids = [(lo + hi) / 2 for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:])]
    for res in results:
        a.plot(mids, [row[3] for row in recall_by_range(res.raw)], "o-",
               label=f"light {res.light:g}")
        if res.filtered is not None:
            a.plot(mids, [row[3] for row in recall_by_range(res.filtered)], "x--", alpha=0.6)
    a.set_xlabel("range (m)")
    a.set_ylabel("recall")
    a.set_title("recall vs range (o raw, x filtered)", fontsize=9)
    a.legend(fontsize=7)
    for res in results:
        if res.raw.metres:
            b.semilogy(res.raw.metres_range, res.raw.metres, ".", ms=2,
                       label=f"light {res.light:g}")
    b.set_xlabel("range (m)")
    b.set_ylabel("floor error (m)")
    b.set_title("centre error on the floor (raw)", fontsize=9)
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _stream_rows(camera: Camera) -> list[str]:
    """The front-end stream of the drive at light 1, with and without the filter."""
    world = demo_world(SEED)
    poses = drive(40, seed=SEED + 2)
    odo = odometry_of(poses)
    rows = []
    for use_filter in (False, True):
        if use_filter and light_filter() is None:
            rows.append("| with filter | not available | | | | |")
            continue
        cfg = frontend.StreamConfig(light=1.0, use_filter=use_filter, seed=SEED, camera=camera)
        stream = frontend.build_stream(world, poses, odo, cfg, cache_dir=None)
        t = stream.totals()
        rows.append(f"| {'with' if use_filter else 'without'} filter | `{stream.config_hash[:16]}`"
                    f" | {t['detections']} | {t['matched']} | {t['clutter']} | {t['missed']} |")
    return rows


def rendered_section(camera: Camera = DEFAULT_CAMERA, figures: Path = FIGURES) -> str:
    """Markdown for results/filters.md (and figures/frontend_*.png): the light filter and
    circle detection on rendered frames."""
    cv2.setNumThreads(1)
    figures.mkdir(parents=True, exist_ok=True)
    poses = drive()
    results = [evaluate_level(light, poses, camera) for light in LIGHTS]
    speed, building = speeds(camera)
    methods = method_comparison(camera)
    base = results[0].raw
    px = np.array(base.px).reshape(-1, 2)
    by_range = recall_by_range(base)
    noise = noise_by_range(base)
    fit = fit_pixel_model(noise)
    reach = max((hi for lo, hi, n, r in by_range if n and r >= 0.5), default=0.0)
    size = imaged_size(camera, reach)
    _figure_frames(camera, figures / "frontend_frames.png")
    _figure_range(results, figures / "frontend_range.png")

    horizon = camera.centre[1] - camera.focal * np.tan(np.radians(camera.tilt_deg))
    lines = [
        "## Rendered frames: light filter and circle detection",
        "",
        f"Camera: pinhole {camera.width} x {camera.height}, horizontal FOV {camera.hfov_deg:g} deg "
        f"(f = {camera.focal:.1f} px, vertical FOV {camera.vfov_deg:.1f} deg), "
        f"{camera.mount_height} m above the floor, {camera.mount_forward} m ahead of the robot "
        f"centre, tilted {camera.tilt_deg:g} deg down (horizon at row {horizon:.0f}; the bottom "
        "rows see the robot's own body). Scene: `bench.sim.render.demo_world"
        f"({SEED})`, a 2.4 m corridor with circles every ~0.7 m, a lamp every 4 m and a sunlit "
        f"door; {FRAMES} frames per light level along a seeded weaving drive, exposure drifting "
        "(log-sd 0.08), sensor noise 2.6 grey levels.",
        "",
        f"Detection is scored in the image: a detection whose perspective-corrected centre lies "
        f"within {PIXEL_GATE:g} px of a true circle centre's image found that circle (one each). "
        f"Recall counts the circles in view at most {RECALL_RANGE:g} m from the camera; centre "
        "errors are over the found ones (pixels: median / 90th percentile; floor: median, "
        "in the robot frame). IoU compares a light mask with the renderer's highlight mask "
        "(specular term above 5 % of full scale), pooled over the frames, over the whole frame "
        "and over the pixels that see the floor. The filtered columns run `remove_light(image, "
        "roi)` with the front-end's ROI (`bench.frontend.stream.floor_roi(camera)`: the floor ahead "
        "of the robot within sensor range, a fixed region of the image that also holds the "
        "lower walls); PSNR compares the image with the renderer's diffuse image over the "
        "floor pixels (8-bit, peak 255).",
        "",
        "| light | highlight px | IoU frame / floor (front-end mask) | PSNR floor raw -> "
        "filtered (dB) | light removed | precision raw | recall raw "
        "| centre px raw | floor cm raw | precision filtered | recall filtered "
        "| centre px filtered | floor cm filtered |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    chosen = next((k for k in results[0].iou_floor if "front-end's mask" in k and "ROI" not in k),
                  None)
    for res in results:
        iou = (f"{_fmt(res.iou_frame[chosen])} / {_fmt(res.iou_floor[chosen])}" if chosen
               else "not available")
        lines.append(
            f"| {res.light:g} | {100 * res.highlight_share:.1f} % | {iou} "
            f"| {_fmt(res.psnr_floor[0])} -> {_fmt(res.psnr_floor[1])} "
            f"| {_fmt(100 * res.removed_share, 0)} % | " + " | ".join(_scores(res.raw)) + " | "
            + " | ".join(_scores(res.filtered)) + " |"
        )
    lines += [
        "",
        "Light removed: of the true specular light on the floor's highlight pixels, the share "
        "`remove_light` takes away (summed over the frames).",
        "",
        *_mask_table(results),
        "",
        *_verdict_lines(results),
    ]
    ellipse = float(np.median(base.px_ellipse)) if base.px_ellipse else float("nan")
    corrected = float(np.median(base.px_norm())) if len(px) else float("nan")
    lines += [
        "",
        f"Perspective correction (light 0, raw): median centre error {corrected:.3f} px with the "
        f"floor-conic centre against {ellipse:.3f} px for the imaged ellipse's own centre.",
        "",
        "### Range and pixel noise",
        "",
        "| range (m) | circles in view | recall | found | centre RMS u / v (px) | model sd (px) "
        "| floor error median (cm) | mean squared Mahalanobis error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    model = frontend.PIXEL_SIGMA
    for (lo, hi, n, r), (found, rms_u, rms_v, mid, floor_cm, nees) in zip(by_range, noise):
        lines.append(f"| {lo:g}-{hi:g} | {n} | {_fmt(r)} | {found} | {_fmt(rms_u, 3)} / "
                     f"{_fmt(rms_v, 3)} | {model[0] + model[1] * mid:.3f} | {_fmt(floor_cm, 1)} "
                     f"| {_fmt(nees)} |")
    lines += [
        "",
        f"Measured detection range (the farthest bin with recall >= 50 %): {reach:g} m of the "
        f"{camera.max_range:g} m sensor range: a circle {reach:g} m straight ahead images "
        f"as {size[1]:.1f} x {size[0]:.1f} px (rows x columns), and the few found beyond are "
        "poorly localised.",
        "",
        f"Light 0, no filter, {len(px)} found circles. The centre error grows with range (the "
        "circle's image shrinks), so the front-end's pixel sd per image axis is a + b * range "
        f"with PIXEL_SIGMA = (a, b) = ({model[0]:g} px, {model[1]:g} px/m); the count-weighted "
        f"least-squares fit of the RMS per bin above gives ({fit[0]:.3f}, {fit[1]:.3f}). It is "
        "pushed through the back-projection Jacobian into each Observation's 2x2 covariance; "
        "the mean squared Mahalanobis error of the floor positions under that covariance "
        "should be 2 for a consistent 2-D Gaussian.",
        "",
        "![frames](figures/frontend_frames.png)",
        "",
        "![range](figures/frontend_range.png)",
        "",
        "### Detection method (measured, then chosen)",
        "",
        "| method | precision light 0 | recall light 0 | precision light 1 | recall light 1 "
        "| ms per frame |",
        "|---|---|---|---|---|---|",
    ]
    for method, (t0, t1) in methods.items():
        key = "detect" if method == "moments" else "detect cv-blob"
        lines.append(f"| {method} | {_fmt(t0.precision)} | {_fmt(t0.recall)} | "
                     f"{_fmt(t1.precision)} | {_fmt(t1.recall)} | {speed[key]:.2f} |")
    lines += [
        "",
        "`moments` (top-hat / black-hat seeds, coverage-weighted moments) is the default.",
        "",
        "### Speed per 320 x 240 frame, one core (median of repeats)",
        "",
        "| step | ms | target |",
        "|---|---|---|",
        f"| render (bench.sim.render) | {speed['render']:.2f} ({1e3 / speed['render']:.0f} "
        f"frames/s) | >= 200 frames/s: {_verdict(speed['render'], 5.0)} |",
        f"| render, simulated building ({building}) | "
        + (f"{speed['render building']:.2f} ({1e3 / speed['render building']:.0f} frames/s) | "
           f">= 200 frames/s: {_verdict(speed['render building'], 5.0)} |"
           if speed["render building"] == speed["render building"] else "not available | |"),
        f"| detect_circles | {speed['detect']:.2f} | <= 2 ms: {_verdict(speed['detect'], 2.0)} |",
    ]
    for key in ("light_mask", "remove_light"):
        if key in speed:
            target = f"<= 2 ms: {_verdict(speed[key], 2.0)}" if key == "remove_light" else ""
            lines.append(f"| {key} (filters.light) | {speed[key]:.2f} | {target} |")
        else:
            lines.append(f"| {key} (filters.light) | not available | |")
    lines += [
        "",
        "### The front-end stream (drive of 40 frames at light 1)",
        "",
        "| configuration | stream hash | detections | observations | clutter | missed |",
        "|---|---|---|---|---|---|",
        *_stream_rows(camera),
        "",
        "Missed counts every circle in view out to the 12 m range, most of them beyond the "
        "detection range above.",
        "",
        f"Machine: {machine_line()}.",
        "",
    ]
    return "\n".join(lines)


def _mask_table(results: list[LevelResult]) -> list[str]:
    """IoU (floor / whole frame) and the share off the floor of each light mask, per level."""
    if not results[0].iou_floor:
        return ["Light masks: the light filter is not available."]
    lines = [
        "Light masks against the true highlights, one addition at a time (IoU over the floor "
        "pixels / over the whole frame; in brackets the share of the mask's pixels off the "
        "floor: walls, ceiling, the robot):",
        "",
        "| mask | " + " | ".join(f"light {r.light:g}" for r in results) + " |",
        "|---|" + "---|" * len(results),
    ]
    for name in results[0].iou_floor:
        lines.append(f"| {name} | " + " | ".join(
            f"{_fmt(r.iou_floor[name])} / {_fmt(r.iou_frame[name])} "
            f"({100 * r.mask_off_floor[name]:.0f} %)" for r in results) + " |")
    lines += [
        "",
        "At light 0 nothing is a highlight, so every IoU is 0 (anything masked is a false "
        "alarm; the sunlit patch's light is diffuse then). The whole-frame threshold of eq. 3 "
        "splits the pale walls and ceiling (high dark channel) from the floor; the ROI drops "
        "the ceiling but keeps the lower walls, which fill much of the ROI; the chroma "
        "condition removes them (walls and ceiling are nearly grey, the beige floor keeps its "
        "chroma under a white highlight; clipped pixels are kept since clipping erases "
        "chroma); reopening gives back the border the patch's minimum erodes; a smaller "
        "patch keeps the lamps' small highlights.",
    ]
    return lines


def _verdict_lines(results: list[LevelResult]) -> list[str]:
    """Whether the filter helps detection: filtered minus raw, per light level."""
    rows = [r for r in results if r.filtered is not None]
    if not rows:
        return []
    def delta(get) -> str:
        return ", ".join(f"{get(r.filtered) - get(r.raw):+.3f}" for r in rows)

    levels = ", ".join(f"{r.light:g}" for r in rows)
    best = max(rows, key=lambda r: r.filtered.precision - r.raw.precision)
    return [
        f"Does the filter help detection? Filtered minus raw at light {levels}: precision "
        f"{delta(lambda t: t.precision)}; recall {delta(lambda t: t.recall)}; median centre "
        f"error {delta(lambda t: float(np.median(t.px_norm())))} px. The largest precision "
        f"gain is {best.filtered.precision - best.raw.precision:+.3f} at light {best.light:g}. "
        "The mask now finds the highlights on the floor, but `remove_light` takes away only "
        "the share of their light given in the table above: the maximum diffuse "
        "chromaticity is estimated a little low at the highlights (their own, lower "
        "chromaticity enters the range-only average, and the specular part is very "
        "sensitive to it), and clipped pixels cannot be restored; that bounds what it can do "
        "for detection.",
    ]


def _verdict(ms: float, target: float) -> str:
    if ms <= target:
        return "met"
    return f"missed by {ms - target:.2f} ms ({ms / target:.1f}x)"
