"""The light filter measured: specular-to-diffuse on the four standard highlight images with
ground truth (animals, cups, fruit, masks in ../shared/data/highlights), the PSNR/SSIM of each
step beyond plain Yang 2010, the speed of `remove_light` on a 320 x 240 frame and the contrast
of black and white landmarks before and after it; and whether the filter ever harms (`no_harm`):
PSNR before and after each entry point on every image with ground truth, above all on seeded
synthetic scenes of white, grey and near-grey objects under highlights (`achromatic_scene`),
which the filter was not designed on.

`evaluate_highlights()` returns a `HighlightResult`; `bench.reports.filters` writes it into
results/filters.md and results/figures/highlights_*.png (`vslam-bench filters`). Parameters are
the same for all images; times are medians on one core (cv2.setNumThreads(1)); every random
draw is seeded.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from bench.core.errors import DataError
from bench.sim.camera import DEFAULT_CAMERA
from bench.frontend.pipeline import floor_roi
from bench.sim.render import demo_world, render
from bench.core.timing import median_seconds
from filters.light import REMOVE_LIGHT, frame_light_mask, light_weight, remove_light
from filters.quality import psnr, ssim
from filters.specular import YANG, Settings, specular_to_diffuse


def without_rule(settings: Settings) -> Settings:
    """`settings` without the no-harm rule: clipped pixels filtered, no borrowing test, no lift
    bound, the sensor taken as noiseless (so no chroma floor or margin from its noise)."""
    return dataclasses.replace(settings, saturated=np.inf, share=0.0, lift_patch=1, sensor_noise=0.0)


UNRULED = without_rule(Settings())
"""The filter as it was designed on the four standard images, before the no-harm rule."""
UNRULED_FRAME = without_rule(REMOVE_LIGHT)  # remove_light's settings before the rule
BASIC = dataclasses.replace(Settings(), noise_sds=1.0, opening_chroma=0.0, snr=0.0, nearby=False)
"""The first no-harm rule alone (`readable`, `borrowed`, the minimum's lift bound, a noise
margin of one sd): the default before a pale or near-grey surface beside a more saturated one
of its hue was measured on the rendered frames (shown beside ours: what the rest of the rule buys)."""

HIGHLIGHTS = Path(__file__).resolve().parents[3] / "shared" / "data" / "highlights"  # beside the repository
NAMES = ("animals", "cups", "fruit", "masks")
# PSNR (dB) published for these images: Yang 2010 as SIHR (vitorsr/SIHR) reproduces it, and the
# best value published per image; the reference numbers of the issue.
SIHR_YANG = {"animals": 36.5, "cups": 37.5, "fruit": 36.2, "masks": 33.5}
BEST_PUBLISHED = {"animals": 37.5, "cups": 39.3, "fruit": 40.4, "masks": 34.5}
MOONSHOT = 37.9  # mean PSNR
FRAME_POSES = ((0.5, 0.0, 0.0), (3.5, 0.3, 0.0), (7.5, -0.2, 0.05), (16.5, 0.0, 0.0))  # m, m, rad
FRAME_RUNS = 200


@dataclass(frozen=True)
class Method:
    """One way of filtering an image, as a row of the tables."""

    label: str
    run: Callable[[np.ndarray], np.ndarray]


def _soft(config: Settings) -> Callable[[np.ndarray], np.ndarray]:
    return lambda image: specular_to_diffuse(image, light_weight(image), config)


def _plain(config: Settings) -> Callable[[np.ndarray], np.ndarray]:
    return lambda image: specular_to_diffuse(image, settings=config)


OURS = Method("ours: specular_to_diffuse(image)", _plain(Settings()))
FAST = Method("ours, fast path (scale=2, 3 iterations)", _plain(Settings(scale=2, max_iterations=3)))
STEPS = (  # each adds one change to the one before it
    Method("Yang 2010, our reproduction (lambda_max guide, sigma_r 0.04)", _plain(YANG)),
    Method("+ hue guide, sigma_r 0.02", _plain(dataclasses.replace(YANG, guide="hue", sigma_range=0.02))),
    Method("+ noise margin 0.003 / sum(I)", _plain(dataclasses.replace(UNRULED, min_chroma=0.0, smooth=0.0))),
    Method("+ achromatic guard (chroma >= 2/255)", _plain(dataclasses.replace(UNRULED, smooth=0.0))),
    Method("+ spike suppression (sigma 0.8 px)", _plain(UNRULED)),
    Method("+ no-harm rule, the minimum's lift bound only (`filters.specular.readable`, `borrowed`, `lift`)",
           _plain(BASIC)),
    Method("+ the rest of the rule (`nearby_chromaticity`, noise margin 1.75 sds, the opening's lift bound "
           "below 14 sds of chroma, `snr_cap`): specular_to_diffuse(image), ours", OURS.run),
    Method("(not kept) + soft light mask (light_weight, eq. 2-3 with a 1 px patch)", _soft(Settings())),
    Method("the paper's pipeline as the front-end runs it: remove_light(image)", remove_light),
)


def _load(name: str) -> np.ndarray:
    path = HIGHLIGHTS / f"{name}.png"
    image = cv2.imread(str(path))
    if image is None:
        raise DataError("missing or unreadable: the highlight images with ground truth are read from "
                        "shared/data/highlights beside the repository", path=str(path))
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _one_core(measure: Callable[[], float]) -> float:
    """`measure()` with OpenCV on one thread (numpy here is single-threaded already)."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        return measure()
    finally:
        cv2.setNumThreads(threads)


@dataclass(frozen=True)
class ImageScore:
    """One standard image: PSNR (dB) and SSIM against its ground truth, raw and after our filter."""

    name: str
    size: tuple[int, int]  # width, height
    raw: tuple[float, float]  # PSNR, SSIM of the input
    ours: tuple[float, float]  # PSNR, SSIM of OURS
    fast_psnr: float  # of FAST
    seconds: float  # OURS, median on one core
    fast_seconds: float  # FAST, median on one core
    tiles: tuple[np.ndarray, np.ndarray, np.ndarray]  # input, ours, ground truth (RGB)

    @property
    def margin(self) -> float:
        """dB above both Yang 2010 (SIHR) and the raw image (the target: > 0)."""
        return min(self.ours[0] - SIHR_YANG[self.name], self.ours[0] - self.raw[0])


@dataclass(frozen=True)
class StepRow:
    """One method of STEPS: PSNR (dB) per image of NAMES."""

    label: str
    psnr: tuple[float, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.psnr))


@dataclass(frozen=True)
class FrameScores:
    """remove_light on rendered frames: PSNR against the true diffuse image, the contrast of the
    black and white discs, the speed on one core."""

    psnr: tuple[tuple[float, float, float], ...]  # per frame: raw, remove_light, the full scheme
    black: int  # black disc centres in view, over the frames
    white: int
    contrast: tuple[float, float, float]  # Michelson: before, after remove_light, after the full scheme
    seconds: float  # remove_light, median of FRAME_RUNS
    seconds_full: float  # the full scheme, median of 20
    mask_seconds: float  # frame_light_mask, median of FRAME_RUNS
    tiles: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # frame, light mask (bool), remove_light, diffuse


# -- does the filter ever harm? ----------------------------------------------------------------
TUNE_SEEDS = (*range(20), *range(100, 140), *range(200, 240), *range(300, 340), *range(400, 460))
"""Every synthetic scene looked at while the no-harm rule was made (with the four standard
images): seeds 0-19 gave the first rule (clipped pixels and chroma below 5 noise sds kept);
scored once, seeds 100-139 showed it still lost 3.1 dB where a near-grey sphere takes a same-hue
coloured one's Lambda (seed 127), which gave the borrowing test (share 0.7) and the lift bound
(31 px, 5 sds); seeds 200-239 then showed one scene still losing 1.3 dB (seed 202), and seeds
300-339 chose the full rule over the first one (worst -5.7 against -6.8 dB, 1 scene below
-0.5 dB against 3; the same near-grey case, seed 337). Seeds 400-459 (coloured 400-419), held
out then, showed `remove_light` losing 2.0 dB on a pale sphere beside a saturated one of its
hue (coloured seed 416), as did fresh ones (coloured 500-539: seed 530, -1.3 dB); the opening's
lift bound (`filters.specular.lift`) was chosen on them, and on seeds 500-559, over the same
with its channel smoothed first (0.75 or 1.5 px on the shrunk frame: no better). The rest of
the whole-image rule (`nearby_chromaticity`, the noise margin of 1.75 sds, the opening's bound
below 14 sds of chroma less 5 sds, `snr_cap` 2) was chosen on these seeds, the four standard
images and the rendered frames of `no_harm` (looked at too: the pale walls, the white discs'
edges and the floor's pale blotches were the cases), with seeds 202 and 337 the synthetic ones."""
TEST_SEEDS = tuple(range(600, 660))
"""Held-out synthetic scenes: generated and scored only once the rule was fixed."""
COLOURED_SEEDS = TEST_SEEDS[:40]
"""Held-out coloured scenes (`achromatic_scene(seed, coloured=True)`), scored the same way."""
NO_HARM_DB = 0.5  # the target: PSNR after >= PSNR before - NO_HARM_DB on every image with ground truth
NO_HARM_LIGHTS = (0.5, 1.0, 2.0)  # rendered frames: demo_world(0), FRAME_POSES at these light levels, rng seed 7
ENTRY_POINTS = (
    "specular_to_diffuse(image)",
    "specular_to_diffuse(image, light_weight(image))",
    "remove_light(image, roi)",
    "specular_to_diffuse(image), the first rule alone",
)
# the first rule alone, shown for comparison: not held to the no-harm target
FIRST_RULE = ENTRY_POINTS.index("specular_to_diffuse(image), the first rule alone")
_KINDS = ("white", "grey", "near-grey", "coloured")


@dataclass(frozen=True, eq=False)
class Scene:
    """A synthetic image with its true diffuse part (uint8 RGB, H x W x 3; the same sensor
    noise in both) and the sd of that noise (fraction of full scale)."""

    image: np.ndarray
    diffuse: np.ndarray
    noise: float


def _albedo(rng: np.random.Generator, kind: str) -> np.ndarray:
    if kind == "white":
        return np.full(3, rng.uniform(0.8, 0.95))
    if kind == "grey":
        return np.full(3, rng.uniform(0.15, 0.7))
    if kind == "near-grey":  # a grey with a tint of up to 0.08 between channels
        return np.clip(rng.uniform(0.3, 0.85) + rng.uniform(-0.04, 0.04, 3), 0.0, 1.0)
    return rng.uniform(0.05, 0.9, 3)


def achromatic_scene(seed: int, height: int = 240, width: int = 320, *, coloured: bool = False) -> Scene:
    """A seeded dichromatic scene I = m_d D + m_s (white light), mostly achromatic: a white, grey
    or near-grey plane with smooth shading and 0-2 broad specular lobes, in front of it 4-8
    spheres, each white, grey, near-grey or coloured (a quarter each), Lambertian under one
    light with a Blinn-Phong lobe (peak 0.2-1.0, exponent 20-200, so the strong ones clip at
    255); Gaussian sensor noise of sd 0.004-0.015 in both the image and its diffuse part, then
    8-bit rounding. `coloured` makes the plane and every sphere coloured (a scene the filter
    should improve)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    noise = float(rng.uniform(0.004, 0.015))
    plane = str(rng.choice(["grey", "near-grey", "white"]))
    albedo = np.broadcast_to(_albedo(rng, "coloured" if coloured else plane), (height, width, 3)).astype(np.float32)
    light = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), 1.0])
    light /= np.linalg.norm(light)
    half = (light + [0.0, 0.0, 1.0]) / np.linalg.norm(light + [0.0, 0.0, 1.0])
    fx, fy = rng.uniform(0.0, 1.0, 2)
    m_d = (0.5 + 0.3 * np.cos((xx / width - fx) * np.pi) * np.cos((yy / height - fy) * np.pi * 0.7)).astype(np.float32)
    m_s = np.zeros((height, width), np.float32)
    for _ in range(rng.integers(0, 3)):
        cy, cx = rng.uniform(0, height), rng.uniform(0, width)
        sigma = rng.uniform(15, 50)
        m_s += rng.uniform(0.1, 0.6) * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * sigma * sigma))
    for _ in range(rng.integers(4, 9)):
        kind = "coloured" if coloured else _KINDS[rng.integers(0, 4)]
        if coloured:
            rng.integers(0, 4)  # the same draws as an achromatic scene of this seed
        radius = rng.uniform(15, 50)
        cy, cx = rng.uniform(radius, height - radius), rng.uniform(radius, width - radius)
        dy, dx = (yy - cy) / radius, (xx - cx) / radius
        r2 = dx * dx + dy * dy
        inside = r2 < 1
        normal = np.stack([dx, -dy, np.sqrt(np.clip(1 - r2, 0, 1))], -1)
        albedo[inside] = _albedo(rng, kind)
        m_d[inside] = (0.2 + 0.75 * np.clip(normal @ light, 0, 1))[inside]
        m_s[inside] = (rng.uniform(0.2, 1.0) * np.clip(normal @ half, 0, 1) ** rng.uniform(20, 200))[inside]
    diffuse = albedo * m_d[..., None] + rng.normal(0.0, noise, (height, width, 3)).astype(np.float32)

    def eight_bit(x: np.ndarray) -> np.ndarray:
        return np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)

    return Scene(eight_bit(diffuse + m_s[..., None]), eight_bit(diffuse), noise)


def _entry_points(rule: bool) -> tuple[Callable[[np.ndarray, np.ndarray | None], np.ndarray], ...]:
    """The entry points of ENTRY_POINTS, with the no-harm rule or without it."""
    plain, frame, basic = (Settings(), REMOVE_LIGHT, BASIC) if rule else (UNRULED, UNRULED_FRAME, UNRULED)
    return (
        lambda image, roi: specular_to_diffuse(image, settings=plain),
        lambda image, roi: specular_to_diffuse(image, light_weight(image), plain),
        lambda image, roi: remove_light(image, roi, settings=frame),
        lambda image, roi: specular_to_diffuse(image, settings=basic),
    )


@dataclass(frozen=True)
class HarmRow:
    """One image with ground truth: PSNR (dB) of the input and after each of ENTRY_POINTS, with
    the no-harm rule and without it (the filter as it was before)."""

    group: str  # "tune" / "test" / "coloured" (synthetic seeds), "standard" (the four images), "rendered"
    name: str
    before: float
    after: tuple[float, ...]
    unruled: tuple[float, ...]

    @property
    def change(self) -> tuple[float, ...]:
        return tuple(a - self.before for a in self.after)

    @property
    def unruled_change(self) -> tuple[float, ...]:
        return tuple(a - self.before for a in self.unruled)


@dataclass(frozen=True)
class NoHarmResult:
    rows: tuple[HarmRow, ...]  # tune seeds, test seeds, coloured test seeds, the standard images, rendered frames

    def group(self, name: str) -> tuple[HarmRow, ...]:
        return tuple(r for r in self.rows if r.group == name)

    def worst(self, group: str, entry: int, rule: bool = True) -> tuple[float, str]:
        """The lowest PSNR change (dB) of entry point `entry` over a group, and its image."""
        rows = self.group(group)
        changes = [(r.change if rule else r.unruled_change)[entry] for r in rows]
        k = int(np.argmin(changes))
        return float(changes[k]), rows[k].name


def _harm_row(group: str, name: str, image: np.ndarray, truth: np.ndarray, roi: np.ndarray | None) -> HarmRow:
    return HarmRow(group, name, psnr(image, truth),
                   tuple(psnr(run(image, roi), truth) for run in _entry_points(True)),
                   tuple(psnr(run(image, roi), truth) for run in _entry_points(False)))


def no_harm() -> NoHarmResult:
    """Every entry point, with and without the no-harm rule, on the synthetic tune, test and
    coloured test scenes, the four standard images and rendered frames (remove_light with the
    front-end's ROI there; elsewhere the whole image)."""
    rows = [_harm_row(group, f"seed {seed}", scene.image, scene.diffuse, None)
            for group, seeds, coloured in (("tune", TUNE_SEEDS, False), ("test", TEST_SEEDS, False),
                                           ("coloured", COLOURED_SEEDS, True))
            for seed in seeds for scene in (achromatic_scene(seed, coloured=coloured),)]
    rows += [_harm_row("standard", name, _load(name), _load(f"{name}_gt"), None) for name in NAMES]
    world, rng, roi = demo_world(seed=0), np.random.default_rng(7), floor_roi(DEFAULT_CAMERA)
    for light in NO_HARM_LIGHTS:
        for pose in FRAME_POSES:
            frame = render(world, pose, light, rng)
            rows.append(_harm_row("rendered", f"light {light:g}, x {pose[0]:g} m", frame.image, frame.diffuse, roi))
    return NoHarmResult(tuple(rows))


@dataclass(frozen=True)
class HighlightResult:
    images: tuple[ImageScore, ...]  # in the order of NAMES
    steps: tuple[StepRow, ...]  # in the order of STEPS
    frames: FrameScores
    no_harm: NoHarmResult | None = None

    @property
    def mean(self) -> float:
        return float(np.mean([i.ours[0] for i in self.images]))

    @property
    def mean_raw(self) -> float:
        return float(np.mean([i.raw[0] for i in self.images]))

    @property
    def mean_fast(self) -> float:
        return float(np.mean([i.fast_psnr for i in self.images]))


def _standard_images() -> tuple[ImageScore, ...]:
    images = {name: (_load(name), _load(f"{name}_gt")) for name in NAMES}
    raw = {n: (psnr(i, t), ssim(i, t)) for n, (i, t) in images.items()}
    outputs = {n: OURS.run(i) for n, (i, _) in images.items()}
    ours = {n: (psnr(outputs[n], t), ssim(outputs[n], t)) for n, (_, t) in images.items()}
    fast = {n: psnr(FAST.run(i), t) for n, (i, t) in images.items()}
    seconds = {
        n: _one_core(lambda i=i: median_seconds(lambda: OURS.run(i), 3)) for n, (i, _) in images.items()
    }
    fast_seconds = {
        n: _one_core(lambda i=i: median_seconds(lambda: FAST.run(i), 5)) for n, (i, _) in images.items()
    }
    return tuple(
        ImageScore(name, (image.shape[1], image.shape[0]), raw[name], ours[name], fast[name], seconds[name],
                   fast_seconds[name], (image, outputs[name], truth))
        for name, (image, truth) in images.items()
    )


def _steps() -> tuple[StepRow, ...]:
    images = [(_load(name), _load(f"{name}_gt")) for name in NAMES]
    return tuple(StepRow(method.label, tuple(psnr(method.run(image), truth) for image, truth in images))
                 for method in STEPS)


def _michelson(image: np.ndarray, black: list[tuple[int, int]], white: list[tuple[int, int]]) -> float:
    """(L_white - L_black) / (L_white + L_black) of the mean RGB at the given disc centres."""
    grey = image.astype(np.float64).mean(axis=2)
    low = np.mean([grey[r, c] for r, c in black])
    high = np.mean([grey[r, c] for r, c in white])
    return float((high - low) / (high + low))


def _frames() -> FrameScores:
    world = demo_world(seed=0)
    polarity = dict(zip(world.ids.tolist(), world.polarity.tolist()))
    rng = np.random.default_rng(7)
    frames = [render(world, pose, 1.0, rng) for pose in FRAME_POSES]
    full = dataclasses.replace(REMOVE_LIGHT, scale=1, sigma_space=0.25, guide_blur=5, max_iterations=10)
    roi = floor_roi(DEFAULT_CAMERA)
    rows, black, white, before, after, after_full = [], [], [], [], [], []
    for frame in frames:
        out, out_full = remove_light(frame.image, roi), remove_light(frame.image, roi, settings=full)
        rows.append((psnr(frame.image, frame.diffuse), psnr(out, frame.diffuse), psnr(out_full, frame.diffuse)))
        centres = [(int(round(v)), int(round(u))) for u, v in frame.landmark_px]
        for (r, c), landmark in zip(centres, frame.landmark_ids.tolist()):
            (white if polarity[landmark] else black).append((r, c, len(before)))
        before.append(frame.image)
        after.append(out)
        after_full.append(out_full)

    def contrast(images: list[np.ndarray]) -> float:
        stack = np.concatenate(images, axis=0)
        height = images[0].shape[0]
        return _michelson(stack, [(r + i * height, c) for r, c, i in black], [(r + i * height, c) for r, c, i in white])

    frame = frames[-1]
    def mask() -> np.ndarray:
        return frame_light_mask(frame.image, roi)

    seconds = _one_core(lambda: median_seconds(lambda: remove_light(frame.image, roi), FRAME_RUNS))
    seconds_full = _one_core(lambda: median_seconds(lambda: remove_light(frame.image, roi, settings=full), 20))
    mask_seconds = _one_core(lambda: median_seconds(mask, FRAME_RUNS))
    return FrameScores(tuple(rows), len(black), len(white), (contrast(before), contrast(after), contrast(after_full)),
                       seconds, seconds_full, mask_seconds, (frame.image, mask(), after[-1], frame.diffuse))


def evaluate_highlights() -> HighlightResult:
    """The light filter on the four standard images, step by step, on rendered frames, and
    whether it ever harms."""
    return HighlightResult(_standard_images(), _steps(), _frames(), no_harm())
