"""The light filter measured: specular-to-diffuse on the four standard highlight images with
ground truth (animals, cups, fruit, masks in ../shared/data/highlights), the PSNR/SSIM of each
step beyond plain Yang 2010, the speed of `remove_light` on a 320 x 240 frame and the contrast
of black and white landmarks before and after it.

`evaluate_highlights()` returns a `HighlightResult`; `bench.reports.filters` writes it into
results/filters.md and results/figures/highlights_*.png (`vslam-bench filters`). Parameters are
the same for all four images; times are medians on one core (cv2.setNumThreads(1)); every random
draw is seeded.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from bench.sim.camera import DEFAULT_CAMERA
from bench.frontend.pipeline import floor_roi
from bench.sim.render import demo_world, render
from bench.core.timing import median_seconds
from filters.light import REMOVE_LIGHT, frame_light_mask, light_weight, remove_light
from filters.quality import psnr, ssim
from filters.specular import YANG, Settings, specular_to_diffuse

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


OURS = Method("ours: specular_to_diffuse(image, light_weight(image))", _soft(Settings()))
FAST = Method("ours, fast path (scale=2, 3 iterations)", _soft(Settings(scale=2, max_iterations=3)))
STEPS = (  # each adds one change to the one before it
    Method("Yang 2010, our reproduction (lambda_max guide, sigma_r 0.04)", _plain(YANG)),
    Method("+ hue guide, sigma_r 0.02", _plain(dataclasses.replace(YANG, guide="hue", sigma_range=0.02))),
    Method("+ noise margin 0.003 / sum(I)", _plain(dataclasses.replace(Settings(), min_chroma=0.0, smooth=0.0))),
    Method("+ achromatic guard (chroma >= 2/255)", _plain(dataclasses.replace(Settings(), smooth=0.0))),
    Method("+ spike suppression (sigma 0.8 px): specular_to_diffuse(image)", _plain(Settings())),
    Method("+ soft light mask (light_weight, eq. 2-3 with a 1 px patch)", OURS.run),
    Method("the paper's pipeline as the front-end runs it: remove_light(image)", remove_light),
)


def _load(name: str) -> np.ndarray:
    path = HIGHLIGHTS / f"{name}.png"
    image = cv2.imread(str(path))
    if image is None:
        raise FileNotFoundError(f"{path}: missing or unreadable (the repository must sit beside shared/)")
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


@dataclass(frozen=True)
class HighlightResult:
    images: tuple[ImageScore, ...]  # in the order of NAMES
    steps: tuple[StepRow, ...]  # in the order of STEPS
    frames: FrameScores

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
    """The light filter on the four standard images, step by step, and on rendered frames."""
    return HighlightResult(_standard_images(), _steps(), _frames())
