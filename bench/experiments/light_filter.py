"""The light filter measured: specular-to-diffuse on the four standard highlight images with
ground truth (animals, cups, fruit, masks in ../shared/data/highlights), the PSNR/SSIM of each
step beyond plain Yang 2010, the speed of `remove_light` on a 320 x 240 frame and the contrast
of black and white landmarks before and after it.

`highlight_section()` returns the markdown section (results/filters.md takes it through
`bench.reports.filters`) and writes results/figures/highlights_*.png; `python -m
bench.experiments.light_filter` prints it. Parameters are the same for all four images; times are medians
on one core (cv2.setNumThreads(1)); every random draw is seeded.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from bench.sim.camera import DEFAULT_CAMERA
from bench.frontend.stream import floor_roi
from bench.core.machine import machine_line
from bench.sim.render import demo_world, render
from bench.core.timing import median_seconds
from filters.light import FRAME_MIN_CHROMA, FRAME_PATCH, REMOVE_LIGHT, frame_light_mask, light_weight, remove_light
from filters.quality import psnr, ssim
from filters.specular import YANG, Settings, specular_to_diffuse

HIGHLIGHTS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "highlights"
FIGURES = Path("results") / "figures"
COMMAND = "python -m bench.experiments.light_filter"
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


def _save(name: str, tiles: list[np.ndarray], height: int = 240) -> Path:
    """results/figures/highlights_<name>.png: the tiles side by side, `height` px high."""
    FIGURES.mkdir(parents=True, exist_ok=True)
    path = FIGURES / f"highlights_{name}.png"
    width = round(tiles[0].shape[1] * height / tiles[0].shape[0])
    row = np.hstack([cv2.resize(t, (width, height), interpolation=cv2.INTER_AREA) for t in tiles])
    cv2.imwrite(str(path), cv2.cvtColor(row, cv2.COLOR_RGB2BGR))
    return path


def _standard_images() -> list[str]:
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
    for name, (image, truth) in images.items():
        _save(name, [image, outputs[name], truth])

    lines = [
        "| image | size | raw PSNR / SSIM | ours PSNR / SSIM | Yang 2010 (SIHR) | best published "
        "| target: > Yang and >= raw | time ours (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, (image, _) in images.items():
        margin = min(ours[name][0] - SIHR_YANG[name], ours[name][0] - raw[name][0])
        verdict = f"met (+{margin:.2f} dB)" if margin > 0 else f"missed by {-margin:.2f} dB"
        lines.append(
            f"| {name} | {image.shape[1]}x{image.shape[0]} | {raw[name][0]:.2f} / {raw[name][1]:.4f} "
            f"| **{ours[name][0]:.2f}** / {ours[name][1]:.4f} | {SIHR_YANG[name]:.1f} "
            f"| {BEST_PUBLISHED[name]:.1f} | {verdict} | {seconds[name]:.3f} |"
        )
    mean = float(np.mean([v[0] for v in ours.values()]))
    mean_raw = float(np.mean([v[0] for v in raw.values()]))
    mean_fast = float(np.mean(list(fast.values())))
    lines += [
        f"| mean | | {mean_raw:.2f} | **{mean:.2f}** | {np.mean(list(SIHR_YANG.values())):.2f} "
        f"| {np.mean(list(BEST_PUBLISHED.values())):.2f} "
        f"| moonshot (mean >= {MOONSHOT}): {'met' if mean >= MOONSHOT else f'missed by {MOONSHOT - mean:.2f} dB'} | |",
        "",
        f"Fast path ({FAST.label}): PSNR "
        + ", ".join(f"{n} {fast[n]:.2f}" for n in NAMES)
        + f"; mean {mean_fast:.2f} dB, {mean - mean_fast:.2f} dB below the full scheme, at "
        + ", ".join(f"{fast_seconds[n] * 1e3:.0f}" for n in NAMES)
        + " ms per image (full: "
        + ", ".join(f"{seconds[n] * 1e3:.0f}" for n in NAMES)
        + " ms). SIHR's MATLAB Yang 2010 needs 0.16 s for a ~640x480 image.",
        "",
        "Figures: results/figures/highlights_<image>.png (input | ours | ground truth).",
    ]
    return lines


def _steps() -> list[str]:
    images = [(_load(name), _load(f"{name}_gt")) for name in NAMES]
    lines = ["| step | " + " | ".join(NAMES) + " | mean PSNR (dB) |", "|---|" + "---|" * (len(NAMES) + 1)]
    for method in STEPS:
        scores = [psnr(method.run(image), truth) for image, truth in images]
        lines.append(f"| {method.label} | " + " | ".join(f"{s:.2f}" for s in scores) + f" | {np.mean(scores):.2f} |")
    return lines


def _michelson(image: np.ndarray, black: list[tuple[int, int]], white: list[tuple[int, int]]) -> float:
    """(L_white - L_black) / (L_white + L_black) of the mean RGB at the given disc centres."""
    grey = image.astype(np.float64).mean(axis=2)
    low = np.mean([grey[r, c] for r, c in black])
    high = np.mean([grey[r, c] for r, c in white])
    return float((high - low) / (high + low))


def _frames() -> list[str]:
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
    _save("frame", [frame.image, np.repeat(mask()[..., None] * 255, 3, 2).astype(np.uint8),
                    after[-1], frame.diffuse])
    return [
        f"Rendered 320x240 frames (bench.sim.render, demo_world(0), light 1, poses {FRAME_POSES}, "
        f"rng seed 7), filtered on the front-end's ROI (bench.frontend.stream.floor_roi): "
        f"`remove_light(image, roi)`. PSNR against the renderer's true diffuse image, raw -> "
        f"remove_light (fast path, the default) / full iterative scheme: "
        + "; ".join(f"{a:.2f} -> {b:.2f} / {c:.2f}" for a, b, c in rows)
        + ".",
        "",
        f"Michelson contrast between the black and the white discs ({len(black)} black, {len(white)} "
        f"white disc centres in view over the {len(frames)} frames): {contrast(before):.4f} before, "
        f"{contrast(after):.4f} after remove_light, {contrast(after_full):.4f} after the full scheme. "
        "Black and white discs are achromatic: the guard leaves them as they are.",
        "",
        f"Speed per 320x240 frame on one core (median of {FRAME_RUNS} runs, the sun-lit frame): "
        f"remove_light **{seconds * 1e3:.2f} ms** (target 2 ms; light_mask alone {mask_seconds * 1e3:.2f} ms); "
        f"the full iterative scheme (scale 1, sigma_s 0.25, guide averaged over 5x5 px, up to 10 "
        f"iterations) {seconds_full * 1e3:.1f} ms "
        "(median of 20).",
        "",
        "Figure: results/figures/highlights_frame.png (frame | light_mask | remove_light | true diffuse).",
    ]


def highlight_section() -> str:
    """The markdown section on the light filter (see the module docstring)."""
    lines = [
        "## Light filter on the highlight images",
        "",
        f"Produced by `highlight_section()` in bench/filters_eval.py (`{COMMAND}`). Machine: "
        f"{machine_line()}. Images read with "
        "cv2.imread, BGR -> RGB, 8 bit; PSNR with peak 255; SSIM is Wang et al. 2004 (11x11 Gaussian "
        "window, sigma 1.5, K1 0.01, K2 0.03) averaged over the three RGB channels, equal to "
        "scikit-image's. The same parameters (`filters.specular.Settings()`, `light_weight` ramp 1) "
        "serve all four images: no per-image tuning.",
        "",
        *_standard_images(),
        "",
        "### Each step beyond plain Yang 2010 (PSNR, dB)",
        "",
        *_steps(),
        "",
        "The hue guide stops lambda_max from pairing a red with a green; the noise margin stops "
        "diffuse pixels darker than their neighbours' mean from being stripped of their noise; the "
        "achromatic guard and the spike suppression stop near-grey and mixed edge pixels from "
        "being read as highlights; the soft light mask spares the pixels the light does not reach. "
        "The front-end's remove_light runs settings made for the simulated camera (noise 0.01, "
        f"hard mask with a {FRAME_PATCH} px patch, chroma >= {FRAME_MIN_CHROMA * 255:.0f} levels, reopened, "
        "fast path), not for these images.",
        "",
        "### remove_light on rendered frames",
        "",
        *_frames(),
        "",
    ]
    return "\n".join(lines)


def main() -> int:
    print(highlight_section())
    return 0


if __name__ == "__main__":
    sys.exit(main())
