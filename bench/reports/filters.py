"""results/filters.md: the light filter on the highlight test images and on rendered frames,
and circle detection (`bench.reports.frontend`), with the machine and the command that produced
it; and their figures in results/figures. Presentation only: the numbers come from
`bench.experiments.light_filter` and `bench.experiments.frontend_eval`."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from bench.core.machine import machine_line
from bench.experiments.frontend_eval import RenderedResult
from bench.experiments.light_filter import (
    BEST_PUBLISHED, FAST, FRAME_POSES, FRAME_RUNS, MOONSHOT, NAMES, SIHR_YANG, HighlightResult,
)
from bench.reports.files import write_report
from bench.reports.frontend import frontend_figures, rendered_section
from filters.light import FRAME_MIN_CHROMA, FRAME_PATCH


def save_tiles(tiles: tuple[np.ndarray, ...], path: Path, height: int = 240) -> Path:
    """RGB images side by side, each scaled to `height` px high, as one PNG."""
    path.parent.mkdir(parents=True, exist_ok=True)
    width = round(tiles[0].shape[1] * height / tiles[0].shape[0])
    row = np.hstack([cv2.resize(t, (width, height), interpolation=cv2.INTER_AREA) for t in tiles])
    cv2.imwrite(str(path), cv2.cvtColor(row, cv2.COLOR_RGB2BGR))
    return path


def highlight_figures(result: HighlightResult, folder: Path) -> list[Path]:
    """FOLDER/highlights_<image>.png (input | ours | ground truth) and FOLDER/highlights_frame.png
    (frame | light mask | remove_light | true diffuse)."""
    written = [save_tiles(i.tiles, folder / f"highlights_{i.name}.png") for i in result.images]
    frame, mask, filtered, diffuse = result.frames.tiles
    mask_rgb = np.repeat(mask[..., None] * 255, 3, 2).astype(np.uint8)
    return written + [save_tiles((frame, mask_rgb, filtered, diffuse), folder / "highlights_frame.png")]


def _standard_images(result: HighlightResult) -> list[str]:
    lines = [
        "| image | size | raw PSNR / SSIM | ours PSNR / SSIM | Yang 2010 (SIHR) | best published "
        "| target: > Yang and >= raw | time ours (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i in result.images:
        verdict = f"met (+{i.margin:.2f} dB)" if i.margin > 0 else f"missed by {-i.margin:.2f} dB"
        lines.append(
            f"| {i.name} | {i.size[0]}x{i.size[1]} | {i.raw[0]:.2f} / {i.raw[1]:.4f} "
            f"| **{i.ours[0]:.2f}** / {i.ours[1]:.4f} | {SIHR_YANG[i.name]:.1f} "
            f"| {BEST_PUBLISHED[i.name]:.1f} | {verdict} | {i.seconds:.3f} |"
        )
    mean = result.mean
    moonshot = "met" if mean >= MOONSHOT else f"missed by {MOONSHOT - mean:.2f} dB"
    lines += [
        f"| mean | | {result.mean_raw:.2f} | **{mean:.2f}** | {np.mean(list(SIHR_YANG.values())):.2f} "
        f"| {np.mean(list(BEST_PUBLISHED.values())):.2f} "
        f"| moonshot (mean >= {MOONSHOT}): {moonshot} | |",
        "",
        f"Fast path ({FAST.label}): PSNR "
        + ", ".join(f"{i.name} {i.fast_psnr:.2f}" for i in result.images)
        + f"; mean {result.mean_fast:.2f} dB, {mean - result.mean_fast:.2f} dB below the full scheme, at "
        + ", ".join(f"{i.fast_seconds * 1e3:.0f}" for i in result.images)
        + " ms per image (full: "
        + ", ".join(f"{i.seconds * 1e3:.0f}" for i in result.images)
        + " ms). SIHR's MATLAB Yang 2010 needs 0.16 s for a ~640x480 image.",
        "",
        "Figures: results/figures/highlights_<image>.png (input | ours | ground truth).",
    ]
    return lines


def _steps(result: HighlightResult) -> list[str]:
    lines = ["| step | " + " | ".join(NAMES) + " | mean PSNR (dB) |", "|---|" + "---|" * (len(NAMES) + 1)]
    for step in result.steps:
        lines.append(f"| {step.label} | " + " | ".join(f"{s:.2f}" for s in step.psnr) + f" | {step.mean:.2f} |")
    return lines


def _frames(result: HighlightResult) -> list[str]:
    f = result.frames
    return [
        f"Rendered 320x240 frames (bench.sim.render, demo_world(0), light 1, poses {FRAME_POSES}, "
        f"rng seed 7), filtered on the front-end's ROI (bench.frontend.pipeline.floor_roi): "
        f"`remove_light(image, roi)`. PSNR against the renderer's true diffuse image, raw -> "
        f"remove_light (fast path, the default) / full iterative scheme: "
        + "; ".join(f"{a:.2f} -> {b:.2f} / {c:.2f}" for a, b, c in f.psnr)
        + ".",
        "",
        f"Michelson contrast between the black and the white discs ({f.black} black, {f.white} "
        f"white disc centres in view over the {len(f.psnr)} frames): {f.contrast[0]:.4f} before, "
        f"{f.contrast[1]:.4f} after remove_light, {f.contrast[2]:.4f} after the full scheme. "
        "Black and white discs are achromatic: the guard leaves them as they are.",
        "",
        f"Speed per 320x240 frame on one core (median of {FRAME_RUNS} runs, the sun-lit frame): "
        f"remove_light **{f.seconds * 1e3:.2f} ms** (target 2 ms; light_mask alone {f.mask_seconds * 1e3:.2f} ms); "
        f"the full iterative scheme (scale 1, sigma_s 0.25, guide averaged over 5x5 px, up to 10 "
        f"iterations) {f.seconds_full * 1e3:.1f} ms "
        "(median of 20).",
        "",
        "Figure: results/figures/highlights_frame.png (frame | light_mask | remove_light | true diffuse).",
    ]


def highlight_section(result: HighlightResult, command: str) -> str:
    """The markdown section on the light filter: the standard images, each step, rendered frames."""
    lines = [
        "## Light filter on the highlight images",
        "",
        f"Produced by `evaluate_highlights()` in bench/experiments/light_filter.py (`{command}`). Machine: "
        f"{machine_line()}. Images read with "
        "cv2.imread, BGR -> RGB, 8 bit; PSNR with peak 255; SSIM is Wang et al. 2004 (11x11 Gaussian "
        "window, sigma 1.5, K1 0.01, K2 0.03) averaged over the three RGB channels, equal to "
        "scikit-image's. The same parameters (`filters.specular.Settings()`, `light_weight` ramp 1) "
        "serve all four images: no per-image tuning.",
        "",
        *_standard_images(result),
        "",
        "### Each step beyond plain Yang 2010 (PSNR, dB)",
        "",
        *_steps(result),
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
        *_frames(result),
        "",
    ]
    return "\n".join(lines)


def markdown(highlights: HighlightResult, rendered: RenderedResult, command: str) -> str:
    return "\n".join([
        "# Light filter and circle detection",
        "",
        f"Produced by `{command}` (all seeds fixed).",
        "",
        highlight_section(highlights, command),
        "",
        rendered_section(rendered),
    ])


def write_filters(highlights: HighlightResult, rendered: RenderedResult, out: Path, command: str) -> list[Path]:
    """OUT (results/filters.md) and its figures in the folder figures/ beside it."""
    figures = out.parent / "figures"
    written = highlight_figures(highlights, figures) + frontend_figures(rendered, figures)
    return [write_report(out, markdown(highlights, rendered, command)), *written]
