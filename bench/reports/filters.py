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
    BEST_PUBLISHED, ENTRY_POINTS, FAST, FIRST_RULE, FRAME_POSES, FRAME_RUNS, MOONSHOT, NAMES, NO_HARM_DB, NO_HARM_LIGHTS,
    COLOURED_SEEDS, SIHR_YANG, TEST_SEEDS, TUNE_SEEDS, HighlightResult, NoHarmResult,
)
from bench.reports.files import write_report
from bench.reports.frontend import frontend_figures, rendered_section
from filters.light import FRAME_MIN_CHROMA, FRAME_PATCH, REMOVE_LIGHT
from filters.specular import Settings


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


def _seeds(seeds: tuple[int, ...]) -> str:
    """Runs of consecutive seeds, as "0-19, 100-139"."""
    runs, start = [], seeds[0]
    for previous, seed in zip(seeds, (*seeds[1:], None)):
        if seed != previous + 1:
            runs.append(f"{start}-{previous}" if previous > start else f"{start}")
            start = seed
    return ", ".join(runs)


def _harm_verdict(result: NoHarmResult, group: str, entry: int) -> str:
    """'met (worst +x.xx dB, image)' or 'missed by x.xx dB (n of N below, worst: image)'."""
    worst, name = result.worst(group, entry)
    rows = result.group(group)
    below = sum(r.change[entry] < -NO_HARM_DB for r in rows)
    if below == 0:
        return f"met (worst {worst:+.2f} dB, {name})"
    return f"missed by {-NO_HARM_DB - worst:.2f} dB ({below} of {len(rows)} below; worst {worst:+.2f} dB, {name})"


def _harm_rows(result: NoHarmResult, groups: tuple[str, ...]) -> list[str]:
    lines = [
        "| set | image | PSNR before | " + " | ".join(f"`{e}` after (change)" for e in ENTRY_POINTS)
        + " | change without the rule |",
        "|---|---|---|" + "---|" * (len(ENTRY_POINTS) + 1),
    ]
    for group in groups:
        for r in result.group(group):
            cells = " | ".join(f"{a:.2f} ({c:+.2f})" for a, c in zip(r.after, r.change))
            lines.append(f"| {group} | {r.name} | {r.before:.2f} | {cells} | "
                         + " / ".join(f"{c:+.2f}" for c in r.unruled_change) + " |")
    return lines


def _means(result: NoHarmResult, group: str, rule: bool) -> list[float]:
    """The mean PSNR change (dB) of each entry point over a group, with the rule or without."""
    rows = result.group(group)
    return [float(np.mean([(r.change if rule else r.unruled_change)[k] for r in rows]))
            for k in range(len(ENTRY_POINTS))]


def _above_yang(result: NoHarmResult) -> str:
    """The whole-image scheme (the first entry point, ours) against Yang 2010 on the four
    standard images, as "cups +0.05 dB, ..."; those at or below it flagged."""
    cells = []
    for r in result.group("standard"):
        margin = r.after[0] - SIHR_YANG[r.name]
        cells.append(f"{r.name} {margin:+.2f} dB" + ("" if margin > 0 else " (at or below it)"))
    return ", ".join(cells)


def no_harm_section(result: NoHarmResult) -> list[str]:
    """The markdown lines of the no-harm evaluation: the rule, one sentence per target, the
    tuning scenes summed up and every other image in a table."""
    tune, test, ours = result.group("tune"), result.group("test"), Settings()
    lines = [
        "### Does the filter ever harm? PSNR before and after, on every image with ground truth",
        "",
        "The dichromatic separation is ill-posed where the colour is grey, white or near grey (the "
        "chroma of grey is sensor noise, a white highlight leaves it so, and eq. 4 divides by "
        "3 Lambda - 1) and where a channel clips. The no-harm rule (`filters.specular`) keeps such "
        f"a pixel as it is: clipped (a channel >= {ours.saturated} of full scale) or chroma below "
        f"{ours.noise_chroma:g} sensor noise sds (`readable`; these lend nothing either), or the "
        f"Lambda it receives would leave less than {ours.share} sd / chroma of its light diffuse "
        "(`borrowed`). A pale or near-grey surface beside a more saturated one of its hue passes "
        "those tests, so the rule bounds more: Lambda is at most the largest max chromaticity of "
        f"a readable pixel within {ours.lift_patch} px (`nearby_chromaticity`); the noise margin is "
        f"{ours.noise_sds:g} sds; s is at most the lift of the weakest channel over its minimum in "
        f"a {ours.lift_patch} px patch plus {ours.noise_chroma:g} sds where the chroma is at least "
        f"{ours.opening_chroma:g} sds, and over its opening by that patch (the white top-hat, which "
        "bounds a pale surface beside a darker one right up to their edge) less "
        f"{ours.opening_margin:g} sds below (`lift`); and s is at most chroma^2 / "
        f"({ours.snr:g} sd) (`snr_cap`). `remove_light` takes the opening's bound everywhere, with "
        f"no margin, a noise margin of {REMOVE_LIGHT.noise_sds:g} sd and neither of the other two "
        "bounds. The sd is measured on the image (median absolute response of Immerkaer's "
        "high-pass), or given (`remove_light`: the simulated camera's "
        f"{REMOVE_LIGHT.sensor_noise}).",
        "",
        "Images: seeded synthetic scenes I = m_d D + m_s (white light) with their true diffuse "
        "image (`achromatic_scene(seed)` in bench/experiments/light_filter.py: a white, grey or "
        "near-grey plane, 4-8 white, grey, near-grey or coloured spheres, smooth shading, specular "
        "lobes that clip at 255, sensor noise sd 0.004-0.015, 320x240; with `coloured=True` the "
        "plane and every sphere coloured), the four standard images, "
        "and rendered frames (`demo_world(0)`, the poses above at light "
        + ", ".join(f"{x:g}" for x in NO_HARM_LIGHTS) + "; `remove_light` with the front-end's ROI). "
        f"Tuning scenes, seeds {_seeds(TUNE_SEEDS)}: everything looked at while the rule was made "
        "(see `TUNE_SEEDS`); held-out scenes, seeds "
        f"{_seeds(TEST_SEEDS)} (coloured: {_seeds(COLOURED_SEEDS)}): scored once the rule was fixed. "
        "Target: PSNR after >= PSNR before "
        f"- {NO_HARM_DB} dB on every image.",
        "",
    ]
    for label, group in (("held-out scenes", "test"), ("tuning scenes", "tune"),
                         ("held-out coloured scenes", "coloured"),
                         ("four standard images", "standard"), ("rendered frames", "rendered")):
        lines.append(f"- On the {label}: " + "; ".join(
            f"`{e}` {_harm_verdict(result, group, k)}" for k, e in enumerate(ENTRY_POINTS)) + ".")
    worst = [result.worst("test", k, rule=False)[0] for k in range(len(ENTRY_POINTS))]
    below = [sum(r.unruled_change[k] < -NO_HARM_DB for r in test) for k in range(len(ENTRY_POINTS))]
    failing = [f"{r.group} {r.name}" for g in ("test", "tune", "coloured") for r in result.group(g)
               if min(c for k, c in enumerate(r.change) if k != FIRST_RULE) < -NO_HARM_DB]
    lines += [
        "- Without the rule (the filter as designed on the four standard images) the worst "
        "changes on the held-out scenes are " + ", ".join(f"{w:+.2f}" for w in worst) + " dB ("
        + ", ".join(f"{b} of {len(test)}" for b in below) + " scenes below the target), in the "
        "order above: the failure the rule is for.",
        "- Its price, where the filter helps: the mean PSNR change on the held-out coloured scenes "
        "is " + ", ".join(f"{m:+.2f}" for m in _means(result, "coloured", True)) + " dB with the "
        "rule against " + ", ".join(f"{m:+.2f}" for m in _means(result, "coloured", False))
        + " dB without it (mostly the clipped highlights, now left white), on the four standard "
        "images " + ", ".join(f"{m:+.2f}" for m in _means(result, "standard", True)) + " against "
        + ", ".join(f"{m:+.2f}" for m in _means(result, "standard", False)) + " dB.",
        "",
        "What remains (" + (", ".join(failing) or "no synthetic scene below the target") + "): a "
        "pale surface on or beside a more saturated one of its hue over more than the lift patch "
        "(a pale sphere on a coloured plane of its hue), whose colour is still well measured: it "
        "takes its neighbour's Lambda and no bound above tells the two apart from a highlight; "
        "`remove_light` keeps it out with its mask (chroma >= 30 levels) and the opening's bound "
        "everywhere, which would cost the four standard images the margin over Yang 2010 that the "
        f"whole-image scheme keeps ({_above_yang(result)}). The first rule alone (the last column: "
        "`readable`, `borrowed`, the minimum's lift bound, a noise margin of one sd) is what the "
        "rest of the rule buys on the rendered frames' pale walls and white discs.",
        "",
        "Tuning scenes, summed up (worst PSNR change, dB, and scenes below the target):",
        "",
        "| seeds | scenes | " + " | ".join(f"`{e}`" for e in ENTRY_POINTS) + " |",
        "|---|---|" + "---|" * len(ENTRY_POINTS),
    ]
    blocks: dict[int, list] = {}
    for r in tune:
        blocks.setdefault(int(r.name.split()[-1]) // 100, []).append(r)
    for rows in blocks.values():
        seeds = tuple(int(r.name.split()[-1]) for r in rows)
        cells = []
        for k in range(len(ENTRY_POINTS)):
            changes = [r.change[k] for r in rows]
            cells.append(f"{min(changes):+.2f}, {sum(c < -NO_HARM_DB for c in changes)} below")
        lines.append(f"| {_seeds(seeds)} | {len(rows)} | " + " | ".join(cells) + " |")
    return lines + ["", *_harm_rows(result, ("test", "coloured", "standard", "rendered"))]


def highlight_section(result: HighlightResult, command: str) -> str:
    """The markdown section on the light filter: the standard images, each step, rendered frames."""
    lines = [
        "## Light filter on the highlight images",
        "",
        f"Produced by `evaluate_highlights()` in bench/experiments/light_filter.py (`{command}`). Machine: "
        f"{machine_line()}. Images read with "
        "cv2.imread, BGR -> RGB, 8 bit; PSNR with peak 255; SSIM is Wang et al. 2004 (11x11 Gaussian "
        "window, sigma 1.5, K1 0.01, K2 0.03) averaged over the three RGB channels, equal to "
        "scikit-image's. The same parameters (`filters.specular.Settings()`, the whole image) "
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
        "being read as highlights; the first no-harm rule keeps the pixels whose separation is "
        "ill-posed (clipped, grey, near grey: the last section), which costs these images little; "
        "the rest of the rule keeps a pale or near-grey surface beside a more saturated one of its "
        "hue, at a small price here (its nearby lenders, a pixel taking no Lambda from beyond the "
        "lift patch, make up for most of what its bounds cost). The soft light mask, which spares the pixels the "
        "light does not reach, gains on animals, fruit and masks but loses cups its margin over "
        "Yang 2010: it is not kept. "
        "The front-end's remove_light runs settings made for the simulated camera (noise 0.01, "
        f"hard mask with a {FRAME_PATCH} px patch, chroma >= {FRAME_MIN_CHROMA * 255:.0f} levels, reopened, "
        "fast path), not for these images.",
        "",
        "### remove_light on rendered frames",
        "",
        *_frames(result),
        "",
    ]
    if result.no_harm is not None:
        lines += [*no_harm_section(result.no_harm), ""]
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
