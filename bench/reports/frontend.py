"""The camera half of results/filters.md and results/figures/frontend_*.png: the light filter
and circle detection on rendered frames. Presentation only: the numbers come from
`bench.experiments.frontend_eval`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.core.machine import machine_line
from bench.experiments.frontend_eval import (
    FRAMES, PIXEL_GATE, RANGE_BINS, RECALL_RANGE, SEED, FigureRow, LevelResult, RenderedResult, Tally,
)
from bench.reports.files import save_figure


def _fmt(x: float, digits: int = 2) -> str:
    return "n/a" if x != x else f"{x:.{digits}f}"


def _scores(t: Tally) -> list[str]:
    return [_fmt(t.precision), _fmt(t.recall),
            f"{_fmt(t.px_median)} / {_fmt(t.px_p90)}" if t.px else "n/a",
            _fmt(t.floor_median * 100, 1) if t.metres else "n/a"]


def _verdict(ms: float, target: float) -> str:
    if ms <= target:
        return "met"
    return f"missed by {ms - target:.2f} ms ({ms / target:.1f}x)"


def _pyplot():
    """matplotlib.pyplot on the file-only Agg backend (imported when a figure is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_frames(rows: tuple[FigureRow, ...], path: Path) -> Path:
    """One row per light level: the frame with its detections, the true highlights, the light
    mask and the filtered frame with its detections (cyan white circles, magenta black)."""
    plt = _pyplot()
    from matplotlib.patches import Ellipse

    cols = len(rows[0].panels)
    fig, axes = plt.subplots(len(rows), cols, figsize=(3.2 * cols, 2.6 * len(rows)))
    for r, row in enumerate(rows):
        for c, panel in enumerate(row.panels):
            ax = axes[r, c]
            img = panel.image
            ax.imshow(img, cmap="gray" if img.ndim == 2 else None, interpolation="nearest")
            for d in panel.detections or ():
                ax.add_patch(Ellipse(
                    tuple(d.centre), 2 * d.axes[0] + 2, 2 * d.axes[1] + 2,
                    angle=np.degrees(d.angle), fill=False, lw=0.8,
                    color="cyan" if d.white else "magenta"))
            ax.set_title(f"light {row.light:g}: {panel.title}", fontsize=7)
            ax.axis("off")
    fig.tight_layout()
    return save_figure(fig, path)


def figure_range(levels: tuple[LevelResult, ...], path: Path) -> Path:
    """Recall against range per light level (raw and filtered), and the floor error of the
    found circles against range (raw)."""
    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    mids = [(lo + hi) / 2 for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:])]
    for res in levels:
        a.plot(mids, [row[3] for row in res.raw.by_range()], "o-", label=f"light {res.light:g}")
        a.plot(mids, [row[3] for row in res.filtered.by_range()], "x--", alpha=0.6)
    a.set_xlabel("range (m)")
    a.set_ylabel("recall")
    a.set_title("recall vs range (o raw, x filtered)", fontsize=9)
    a.legend(fontsize=7)
    for res in levels:
        if res.raw.metres:
            b.semilogy(res.raw.metres_range, res.raw.metres, ".", ms=2, label=f"light {res.light:g}")
    b.set_xlabel("range (m)")
    b.set_ylabel("floor error (m)")
    b.set_title("centre error on the floor (raw)", fontsize=9)
    b.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def frontend_figures(result: RenderedResult, folder: Path) -> list[Path]:
    """FOLDER/frontend_frames.png and FOLDER/frontend_range.png."""
    return [figure_frames(result.figure, folder / "frontend_frames.png"),
            figure_range(result.levels, folder / "frontend_range.png")]


def _mask_table(levels: tuple[LevelResult, ...]) -> list[str]:
    """IoU (floor / whole frame) and the share off the floor of each light mask, per level."""
    lines = [
        "Light masks against the true highlights, one addition at a time (IoU over the floor "
        "pixels / over the whole frame; in brackets the share of the mask's pixels off the "
        "floor: walls, ceiling, the robot):",
        "",
        "| mask | " + " | ".join(f"light {r.light:g}" for r in levels) + " |",
        "|---|" + "---|" * len(levels),
    ]
    for name in levels[0].iou_floor:
        lines.append(f"| {name} | " + " | ".join(
            f"{_fmt(r.iou_floor[name])} / {_fmt(r.iou_frame[name])} "
            f"({100 * r.mask_off_floor[name]:.0f} %)" for r in levels) + " |")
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


def _verdict_lines(levels: tuple[LevelResult, ...]) -> list[str]:
    """Whether the filter helps detection: filtered minus raw, per light level."""
    def delta(get) -> str:
        return ", ".join(f"{get(r.filtered) - get(r.raw):+.3f}" for r in levels)

    names = ", ".join(f"{r.light:g}" for r in levels)
    best = max(levels, key=lambda r: r.filtered.precision - r.raw.precision)
    return [
        f"Does the filter help detection? Filtered minus raw at light {names}: precision "
        f"{delta(lambda t: t.precision)}; recall {delta(lambda t: t.recall)}; median centre "
        f"error {delta(lambda t: t.px_median)} px. The largest precision "
        f"gain is {best.filtered.precision - best.raw.precision:+.3f} at light {best.light:g}. "
        "The mask now finds the highlights on the floor, but `remove_light` takes away only "
        "the share of their light given in the table above: the maximum diffuse "
        "chromaticity is estimated a little low at the highlights (their own, lower "
        "chromaticity enters the range-only average, and the specular part is very "
        "sensitive to it), and clipped pixels cannot be restored; that bounds what it can do "
        "for detection.",
    ]


def _building_rates(result: RenderedResult) -> list[str]:
    """Recall and precision per range and light on the building's route."""
    if not result.building_rates:
        return []
    first = result.building_rates[0]
    heads = [f"{lo:g}-{hi:g} m" for lo, hi in first.bins]
    lines = ["### Detection on the building, per range and light", "",
             "Every frame of the main job's route (image seed 0, light filter on), scored against the "
             "renderer's truth as the stream's ground truth is (`bench.frontend.pipeline.associate`): recall, the "
             "circles in view (centre in the image and in range, not hidden) that a detection is the image of; "
             "precision, the detections that are the image of a circle. Range from the camera's foot point: the "
             "circle's for recall, the detection's floor centre's for precision; n in brackets.", "",
             "| light | rate | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(heads)]
    for r in result.building_rates:
        lines.append(f"| {r.light:g} | recall | " + " | ".join(f"{_fmt(v)} ({n})" for v, n in zip(r.recall, r.in_view)) + " |")
        lines.append(f"| {r.light:g} | precision | "
                     + " | ".join(f"{_fmt(v)} ({n})" for v, n in zip(r.precision, r.detections)) + " |")
    return lines + [""]


def rendered_section(result: RenderedResult) -> str:
    """The markdown section on rendered frames (its figures: `frontend_figures`)."""
    camera, levels, speed = result.camera, result.levels, result.speeds
    base = result.base
    lines = [
        "## Rendered frames: light filter and circle detection",
        "",
        f"Camera: pinhole {camera.width} x {camera.height}, horizontal FOV {camera.hfov_deg:g} deg "
        f"(f = {camera.focal:.1f} px, vertical FOV {camera.vfov_deg:.1f} deg), "
        f"{camera.mount_height} m above the floor, {camera.mount_forward} m ahead of the robot "
        f"centre, tilted {camera.tilt_deg:g} deg down (horizon at row {result.horizon:.0f}; the bottom "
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
        "roi)` with the front-end's ROI (`bench.frontend.pipeline.floor_roi(camera)`: the floor ahead "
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
    chosen = next(k for k in levels[0].iou_floor if "front-end's mask" in k and "ROI" not in k)
    for res in levels:
        lines.append(
            f"| {res.light:g} | {100 * res.highlight_share:.1f} % "
            f"| {_fmt(res.iou_frame[chosen])} / {_fmt(res.iou_floor[chosen])} "
            f"| {_fmt(res.psnr_floor[0])} -> {_fmt(res.psnr_floor[1])} "
            f"| {_fmt(100 * res.removed_share, 0)} % | " + " | ".join(_scores(res.raw)) + " | "
            + " | ".join(_scores(res.filtered)) + " |"
        )
    lines += [
        "",
        "Light removed: of the true specular light on the floor's highlight pixels, the share "
        "`remove_light` takes away (summed over the frames).",
        "",
        *_mask_table(levels),
        "",
        *_verdict_lines(levels),
        "",
        f"Perspective correction (light 0, raw): median centre error {base.px_median:.3f} px with the "
        f"floor-conic centre against {base.px_ellipse_median:.3f} px for the imaged ellipse's own centre.",
        "",
        "### Range and pixel noise",
        "",
        "| range (m) | circles in view | recall | found | centre RMS u / v (px) "
        "| floor error median (cm) | mean squared Mahalanobis error |",
        "|---|---|---|---|---|---|---|",
    ]
    for (lo, hi, n, r), (found, rms_u, rms_v, _, floor_cm, nees) in zip(base.by_range(), base.noise_by_range()):
        lines.append(f"| {lo:g}-{hi:g} | {n} | {_fmt(r)} | {found} | {_fmt(rms_u, 3)} / "
                     f"{_fmt(rms_v, 3)} | {_fmt(floor_cm, 1)} | {_fmt(nees)} |")
    reach, size = result.reach, result.imaged_size
    lines += [
        "",
        f"Measured detection range (the farthest bin with recall >= 50 %): {reach:g} m of the "
        f"{camera.max_range:g} m sensor range: a circle {reach:g} m straight ahead images "
        f"as {size[1]:.1f} x {size[0]:.1f} px (rows x columns), and the few found beyond are "
        "poorly localised.",
        "",
        f"Light 0, no filter, {len(base.px)} found circles. The centre error grows with range (the "
        "circle's image shrinks). The front-end's covariance is the noise model fitted on the "
        "building's frames and checked there on held-out frames (results/calibration.md, "
        "`vslam-bench calibrate`); the last column is the mean squared Mahalanobis error of the "
        "floor positions under it on this corridor, which the model was not fitted on (2 for a "
        "consistent 2-D Gaussian).",
        "",
        "![frames](figures/frontend_frames.png)",
        "",
        "![range](figures/frontend_range.png)",
        "",
        *_building_rates(result),
        "### Detection method (measured, then chosen)",
        "",
        "| method | precision light 0 | recall light 0 | precision light 1 | recall light 1 "
        "| ms per frame |",
        "|---|---|---|---|---|---|",
    ]
    for method, (t0, t1) in result.methods.items():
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
        f"| render, simulated building ({result.building}) | {speed['render building']:.2f} "
        f"({1e3 / speed['render building']:.0f} frames/s) | >= 200 frames/s: "
        f"{_verdict(speed['render building'], 5.0)} |",
        f"| detect_circles | {speed['detect']:.2f} | <= 2 ms: {_verdict(speed['detect'], 2.0)} |",
        f"| detect_circles + refine_centres (bench.frontend.pipeline: the front-end's) | "
        f"{speed['detect + refine centres']:.2f} |  |",
        f"| light_mask (filters.light) | {speed['light_mask']:.2f} |  |",
        f"| remove_light (filters.light) | {speed['remove_light']:.2f} | "
        f"<= 2 ms: {_verdict(speed['remove_light'], 2.0)} |",
        "",
        "### The front-end stream (drive of 40 frames at light 1)",
        "",
        "| configuration | stream hash | detections | observations | clutter | missed |",
        "|---|---|---|---|---|---|",
        *(f"| {'with' if s.use_filter else 'without'} filter | `{s.config_hash[:16]}` | {s.totals['detections']} "
          f"| {s.totals['matched']} | {s.totals['clutter']} | {s.totals['missed']} |" for s in result.streams),
        "",
        "Missed counts every circle in view out to the 12 m range, most of them beyond the "
        "detection range above.",
        "",
        f"Machine: {machine_line()}.",
        "",
    ]
    return "\n".join(lines)
