"""The calibration of the observation stream as a file a user keeps: results/calibration.md and
its QQ plot (figures/calibration_qq.png, or the report's own name). Presentation only: the numbers come from
`bench.experiments.calibration`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import stats

from bench.core.machine import machine_line
from bench.experiments.calibration import (BLOCK, CHI2_999, FIT_TOLERANCE, FRONTEND_7_CORRECT, FRONTEND_7_OBSERVATIONS,
                                           FRONTEND_8_PIXELS, LIGHTS, MAIN_LIGHT, OLD_GATE, Bin, Calibration,
                                           CUT_SHARE, THIN_BOUNDS, CalibrationResult, Doubt, PixelErrors, Repeatability,
                                           RicherNoise, Sorting, TailGroup, TrackCorrelation)
from bench.frontend.pipeline import FEATURES, MIN_CIRCLE_SCORE, UNREFINED_RANGE, Optics
from bench.experiments.consistency import REDRAW_SEED, ConsistencyResult
from bench.reports.consistency import side_by_side
from bench.reports.files import save_figure, write_report
from bench.reports.table2 import runs_text

# The targets the stream is held to (the observations issue): mean and median squared
# Mahalanobis error, the share beyond the 99.9 % point, every range bin's mean, radial bias.
TARGET_MEAN = (1.8, 2.2)
TARGET_MEDIAN = (1.2, 1.6)
TARGET_TAIL = 0.003
TARGET_BIN_MEAN = (1.5, 2.6)
TARGET_BIAS = 0.0005


def _f(value: float | None, fmt: str = ".2f") -> str:
    return "n/a" if value is None else format(value, fmt)


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f} %"


def _within(value: float | None, bounds: tuple[float, float]) -> bool:
    return value is not None and bounds[0] <= value <= bounds[1]


def _calibration_cells(c: Calibration) -> str:
    return f"{c.count} | {_f(c.mean)} | {_f(c.median)} | {_pct(c.beyond_999)}"


def _verdicts(c: Calibration, range_bins: tuple[Bin, ...], bias: float) -> str:
    """met / missed for each target on one stream."""
    means = [b.calibration.mean for b in range_bins if b.calibration.count]
    checks = [
        ("mean", _within(c.mean, TARGET_MEAN), f"{_f(c.mean)} in {TARGET_MEAN[0]}-{TARGET_MEAN[1]}"),
        ("median", _within(c.median, TARGET_MEDIAN), f"{_f(c.median)} in {TARGET_MEDIAN[0]}-{TARGET_MEDIAN[1]}"),
        ("tail", c.beyond_999 is not None and c.beyond_999 <= TARGET_TAIL,
         f"{_pct(c.beyond_999)} <= {100 * TARGET_TAIL:.1f} %"),
        ("range bins", all(_within(m, TARGET_BIN_MEAN) for m in means),
         f"means {', '.join(_f(m) for m in means)} each in {TARGET_BIN_MEAN[0]}-{TARGET_BIN_MEAN[1]}"),
        ("radial bias", abs(bias) < TARGET_BIAS, f"{100 * bias:+.3f} % of range, |.| < {100 * TARGET_BIAS:.2f} %"),
    ]
    return "; ".join(f"{name} {'met' if ok else 'MISSED'} ({text})" for name, ok, text in checks)


def _weights(name: str, weights: tuple[float, ...]) -> str:
    return f"| {name} | " + " | ".join(f"{w:+.3f}" for w in weights) + " |"


def _pixel_row(label: str, e: PixelErrors) -> str:
    return f"| {label} | {e.count} | {e.median_major:.3f} | {e.median_minor:.3f} | {e.p99:.2f} | {e.p999:.2f} |"


def _baked(what: str, constants: str, difference: float, optics: Optics | None) -> str:
    """Whether the weights baked into the front-end are this command's fit."""
    if optics is not None:
        return (f"With these optics {what[0].lower() + what[1:]} is the one fitted now, as it would be once baked; "
                f"the weights baked into `bench.frontend.pipeline` ({constants}) are the default camera's.")
    return (f"{what} is the one this command fitted when it was baked into `bench.frontend.pipeline` ({constants})"
            + (f"; the fit now is the same (no weight differs by more than {difference:.3f})."
               if difference <= FIT_TOLERANCE else
               f"; the fit now DIFFERS (by up to {difference:.3f}): bake the new weights."))


def _sorting_row(label: str, sortings: tuple[Sorting, ...]) -> str:
    first = sortings[0]
    cells = [f"{_pct(s.circles_kept)} / {_pct(s.clutter_kept)}" for s in sortings]
    return f"| {label} | {first.circles} | {first.clutter} | " + " | ".join(cells) + " |"


def _sorting_head(s: Sorting) -> str:
    return f"score >= {s.threshold:g}" + ("" if s.unrefined_range is None else
                                          f", unrefined beyond {s.unrefined_range:g} m aside (handed over)")


def _doubt_row(label: str, d: Doubt) -> str:
    return f"| {label} | " + " | ".join(f"{n} / {_pct(c)} / {_pct(m)}"
                                        for n, c, m in zip(d.counts, d.circles, d.mean_scores)) + " |"


def _score_section(result: CalibrationResult) -> list[str]:
    heads = [_sorting_head(s) for s in result.score_train]
    lines = ["## The circle score, fitted and held out", "",
             "Per detection with a floor point, the probability that it is the image of a circle: the logistic "
             "function of weights . features (the noise model's), fitted by maximum likelihood to the training "
             "frames' circles and clutter and checked on the held-out frames (the splits above). An association "
             "stage is handed only the sightings the front-end's score rates at least "
             f"{MIN_CIRCLE_SCORE:g}, the detections the ellipse fit could not refine only within {UNREFINED_RANGE:g} m "
             "(`CircleScore.passes`, `bench.frontend.stream.to_dataset`; why, below); the given ids never see it.", "",
             "| weights | " + " | ".join(FEATURES) + " |", "|---|" + "---|" * len(FEATURES),
             _weights("fitted now", result.score_fitted.weights), _weights("the front-end's", result.score_used.weights),
             "",
             _baked("The front-end's score", "CIRCLE_WEIGHTS", result.score_difference, result.optics), "",
             "What each threshold keeps: the share of the circles' detections / of the clutter's (the training "
             "frames scored by the score fitted now, the others by the front-end's).", "",
             "| frames | circles | clutter | " + " | ".join(heads) + " |",
             "|---|---|---|" + "---|" * len(heads), _sorting_row("training (all lights)", result.score_train)]
    lines += [_sorting_row(f"held out, light {light:g}", s) for light, s in result.score_held_out.items()]
    lines += [_sorting_row(f"the stream, light {light:g}", s) for light, s in result.score_streams.items()]
    doubts = [*result.doubt_held_out.values(), *result.doubt_streams.values()]
    if doubts:
        lines += ["", f"Why the unrefined detections beyond {UNREFINED_RANGE:g} m are set aside whatever their score: "
                  "fewer of them are circles than the score says. Of those the front-end's score rates "
                  "at least each threshold: how many, the share that are circles, their mean score (the two agree for "
                  "a calibrated score). Most of the rest are images of far circles whose centre falls outside the "
                  "circle's own image: an association stage pairs them with the circle they lie by, a wrong pair "
                  "that no other detection in the frame contradicts.", "",
                  "| frames | " + " | ".join(f"score >= {t:g}" for t in doubts[0].thresholds) + " |",
                  "|---|" + "---|" * len(doubts[0].thresholds)]
        lines += [_doubt_row(f"held out, light {light:g}", d) for light, d in result.doubt_held_out.items()]
        lines += [_doubt_row(f"the stream, light {light:g}", d) for light, d in result.doubt_streams.items()]
    return lines + [""]


def _tracks_section(t: TrackCorrelation | None) -> list[str]:
    """What the estimators are not told: a circle's errors repeat from one frame to the next."""
    if t is None:
        return []
    cells = [f"| {lag} | {n} | {_f(c[0])} | {_f(c[1])} |" for lag, n, c in zip(t.lags, t.pairs, t.correlation)]
    return ["", "## Do the errors repeat from frame to frame?", "",
            f"Along each circle's track on the main job's stream (light {MAIN_LIGHT:g}), the correlation of the "
            "floor errors of two sightings some frames apart, each error whitened by the covariance the stream "
            "states for it (robot frame x, y). Every estimator here takes a circle's sightings as independent; "
            "errors that repeat over many frames carry the information of far fewer sightings, which a "
            "per-sighting covariance cannot say, however well it covers each error.", "",
            "| frames apart | pairs | correlation x | correlation y |", "|---|---|---|---|", *cells]


def _estimators_section(e: ConsistencyResult | None, optics: Optics | None) -> list[str]:
    """What the calibration above carries into the estimates: the estimators on the stream these
    frames make, as built and redrawn from its stated covariances."""
    if e is None:
        return []
    seeds = e.built.seeds
    which = ("the main job's stream itself (the default camera)" if optics is None else
             "the stream the main job's route makes through these optics, stating the noise model fitted now")
    hashes = ", ".join(f"`{h}`" for h in e.built.stream_hashes)
    lines = ["", "## What the estimators make of this stream", "",
             f"The targets above judge one observation at a time. Here each estimator runs on {which}: light "
             f"{MAIN_LIGHT:g}, image seed 0, filter on, given ids, Monte Carlo seeds {seeds[0]}-{seeds[-1]} (stream "
             f"hashes with each seed's odometry: {hashes}); once as built and once with each observation's error "
             "redrawn from its stated covariance (independent Gaussian errors, the model every estimator assumes; "
             f"seed s draws with default_rng({REDRAW_SEED} + s), as `vslam-bench consistency` does). The gap "
             "between the two is what the built errors do that their covariances do not say: their tail, and how "
             "they repeat from frame to frame (the section above). Redrawn errors are as large as stated, so where "
             "the covariances over-cover the bulk of the errors (a median below 1.39) the stream as built can give "
             "the better RMSE and still the worse NEES.", "",
             f"Outlier policy: `{e.robust}`. " + runs_text(e.computed, e.cached, e.cache_notes), ""]
    return lines + side_by_side(e)[:-1]  # its closing blank line is the next section's opening one


def _median_and_tail(c: Calibration, whose: str) -> tuple[str, bool]:
    """'median reaches / still misses its target ... and `whose` share beyond the 99.9 % point
    reaches / still misses its (...)' for `c`, and whether both are reached."""
    median, tail = _within(c.median, TARGET_MEDIAN), (c.beyond_999 or 0.0) <= TARGET_TAIL
    text = (f"median {'reaches' if median else 'still misses'} its target ({TARGET_MEDIAN[0]}-{TARGET_MEDIAN[1]}) "
            f"and {whose} share beyond the 99.9 % point {'reaches' if tail else 'still misses'} its "
            f"({100 * TARGET_TAIL:.1f} %)")
    return text, median and tail


def _repeats_section(r: Repeatability) -> list[str]:
    """Why the median and the tail resist the noise model: the errors repeat under fresh noise."""
    verdict, reached = _median_and_tail(r.oracle, "the")
    return [
        "## Do the errors repeat under fresh image noise?", "",
        f"The same detections (frame and circle) under image seeds 0 and 1, every light ({r.pairs} pairs): "
        f"their signed pixel errors correlate {r.correlation[0]:.2f} along the major axis and "
        f"{r.correlation[1]:.2f} along the minor; the errors' robust sd is {r.total_sd[0]:.3f} / "
        f"{r.total_sd[1]:.3f} px, that of their noise part (e0 - e1) / sqrt 2 only {r.noise_sd[0]:.3f} / "
        f"{r.noise_sd[1]:.3f} px. Most of each error is a property of the scene, the same under any noise, "
        "which the detector's features see only in part.", "",
        f"A noise model fitted on the training blocks and scored on the held-out blocks ({BLOCK} frames each, "
        "image seed 0, pixel-space squared Mahalanobis, the floor's to first order), with the detector's "
        "features and with an oracle added that no detector has: log |error| of the same detection under "
        "the other image seed.", "",
        "| model | observations | mean | median | beyond 99.9 % |",
        "|---|---|---|---|---|",
        f"| the detector's features | {_calibration_cells(r.features)} |",
        f"| the features and the oracle | {_calibration_cells(r.oracle)} |",
        f"| the noise part alone, the features | {_calibration_cells(r.noise_part)} |", "",
        "With the oracle the " + verdict
        + (": a Gaussian covariance that knew each error's size would cover the errors." if reached else
           f". What the oracle cannot know is the part of each error that changes with the noise, and that "
           f"part is itself heavy-tailed ({_pct(r.noise_part.beyond_999)} beyond the 99.9 % point, median "
           f"{_f(r.noise_part.median)}, under a model fitted to it): the detector's decisions (which pixels "
           "the robust fit sets aside, whether a fit is kept) switch with the noise. Stating a better "
           "covariance cannot remove that tail; a detector whose errors change smoothly with the noise, "
           "or a heavy-tailed measurement model, can."),
    ]


def _anatomy_section(groups: tuple[TailGroup, ...], overall: Calibration, richer: RicherNoise | None) -> list[str]:
    """Where the tail the noise model leaves lies, and whether a model told those places covers it."""
    if not groups:
        return []
    rows = [f"| {g.name} | {_calibration_cells(g.calibration)} | {_pct(g.share)} | {_pct(g.tail_share)} |" for g in groups]
    heavy = [g for g in groups if (g.calibration.beyond_999 or 0.0) > TARGET_TAIL]
    share, tail_share = sum(g.share for g in heavy), sum(g.tail_share for g in heavy)
    others = (1.0 - tail_share) * (overall.beyond_999 or 0.0) / max(1.0 - share, 1e-12)
    lines = ["", "## Where the tail is", "",
             f"The main job's stream (light {MAIN_LIGHT:g}), each observation in the first group that holds it, "
             f"from the truth of its frame: its circle cut by a wall, the image border or the robot's body (over "
             f"{100 * CUT_SHARE:g} % of its image's edge out of view); a pixel the sensor clipped (a channel at "
             "255) in its ellipse fit's window; its centre not refined by the ellipse fit; the rest by the minor "
             "semi-axis b of the circle's true image (px).", "",
             "| group | observations | mean | median | beyond 99.9 % | share of the observations | share of the tail |",
             "|---|---|---|---|---|---|---|", *rows, "",
             f"The groups beyond the target ({', '.join(g.name for g in heavy) or 'none'}) hold {_pct(share)} of "
             f"the observations and {_pct(tail_share)} of the tail; the other {_pct(1.0 - share)} have "
             f"{_pct(others)} beyond the 99.9 % point (target {100 * TARGET_TAIL:.1f} %)."]
    if richer is not None:
        lines += ["",
                  f"A noise model told where the tail lies, fitted on the training blocks and scored on the held-out "
                  "blocks (as above; pixel-space squared Mahalanobis), with five inputs added to the detector's "
                  f"features: the minor semi-axis a circle at the detection's floor point images as (its log, and "
                  f"whether under {THIN_BOUNDS[0]:g} px), whether its window holds a clipped pixel and the share "
                  "clipped, and the share of its edge out of view (from the truth: a detector could only estimate "
                  "it).", "",
                  "| model | observations | mean | median | beyond 99.9 % |", "|---|---|---|---|---|",
                  f"| the detector's features | {_calibration_cells(richer.features)} |",
                  f"| the features and where the tail lies | {_calibration_cells(richer.with_view)} |"]
        if richer.with_view.count:
            verdict, reached = _median_and_tail(richer.with_view, "its")
            lines += ["", "Told where the tail lies, the model's " + verdict
                      + (": naming those places would calibrate the stream." if reached else
                         ": within those groups the errors' size varies in ways none of these inputs names, so no "
                         "Gaussian covariance per observation made from them covers the tail.")]
    return lines


def _optics_text(o: Optics) -> str:
    b = o.blobs
    return (f"every frame rendered through a lens whose point-spread function is a Gaussian of sd {o.psf:g} px, "
            f"the ellipse fit blurred alike, blobs kept from a peak hat of {o.min_contrast:g} grey levels, and "
            f"the small-blob seed stage on (a difference of Gaussians of sd {b.scales[0]:g} and {b.scales[1]:g} px "
            f"beyond {b.contrast:g} grey levels, its blobs from a peak hat of {b.min_contrast:g}, kept {b.apart:g} px "
            f"clear of the first stage's), the floor around each circle fitted as "
            f"{'a quadratic' if o.background == 2 else 'a plane'}"
            f"{', each fit bounded to its reach (its bounded optimum kept, not its start)' if o.bounded else ''}, "
            f"and a detection within {o.grow:g} px of a circle's image taken for its "
            "image (the ground truth's association, the lens spreading a far circle's thin image)")


def markdown(result: CalibrationResult, command: str, figure: str = "calibration_qq.png") -> str:
    main = result.streams[MAIN_LIGHT]
    lines = [
        "# Calibration of the observation stream", "",
        f"Command: `{command}`  ",
        f"Machine: {machine_line()}", "",
        "Every detection on the simulated building's frames (the main job's route, "
        f"{result.n_frames} frames, rendered exactly as the stream renders them: light filter on) is scored "
        "against the truth: the true pose and the true circle it is the image of. A squared "
        "Mahalanobis error is the floor centre's error under the covariance the stream states for it; "
        "for a calibrated 2-D Gaussian its mean is 2, its median 1.39 and 0.1 % lie beyond "
        f"{CHI2_999:.2f} (the chi-square 99.9 % point).", "",
    ]
    if result.optics is not None:
        o = result.optics
        lines += [f"Optics: {_optics_text(o)}. The stream states the noise model and the circle score this "
                  "command fits (below), as it will once they are baked into the front-end.", ""]
    lines += [
        "## Targets", "",
        "| light | stream | observations | mean | median | beyond 99.9 % | targets |",
        "|---|---|---|---|---|---|---|",
    ]
    for light in LIGHTS:
        c = result.streams[light]
        lines.append(f"| {light:g} | image seed 0{' (the main job)' if light == MAIN_LIGHT else ''} | "
                     f"{_calibration_cells(c)} | {_verdicts(c, result.stream_range_bins[light], result.radial_bias[light])} |")
    before = FRONTEND_8_PIXELS
    lines += ["", "## The detector's accuracy", "",
              "Pixel errors of the ellipse centres against the true circles' images (px): the median absolute "
              "error along each ellipse's major and minor axes, and the 99th and 99.9th percentiles of the "
              "error's length. frontend-8 (moment centroids, light 1) for comparison, measured by this "
              "command on its code.", "",
              "| light | observations | median major | median minor | 99 % | 99.9 % |",
              "|---|---|---|---|---|---|",
              _pixel_row("1 (frontend-8)", before)]
    lines += [_pixel_row(f"{light:g}", e) for light, e in result.pixel_errors.items()]
    lines += ["", "## The noise model, fitted and held out", "",
              "Per detection, along its ellipse's major and minor axes, log sigma (px) = weights . "
              "features, fitted by maximum likelihood of the ellipse centres' pixel errors on the training "
              f"frames (image seed 0, every other frame of alternate blocks of {BLOCK} frames along the route, "
              f"lights {', '.join(f'{v:g}' for v in LIGHTS)}: {result.train_count} detections) and checked on "
              "held-out frames (image seed 1, the other blocks: other image noise, other places).", "",
              "| axis | " + " | ".join(FEATURES) + " |",
              "|---|" + "---|" * len(FEATURES),
              _weights("major (fitted now)", result.fitted.major), _weights("minor (fitted now)", result.fitted.minor),
              _weights("major (the stream's)", result.used.major), _weights("minor (the stream's)", result.used.minor),
              "",
              _baked("The stream's model", "NOISE_MAJOR, NOISE_MINOR", result.largest_difference, result.optics), "",
              "| frames | observations | mean | median | beyond 99.9 % |",
              "|---|---|---|---|---|",
              f"| training (all lights) | {_calibration_cells(result.train)} |"]
    lines += [f"| held out, light {light:g} | {_calibration_cells(c)} |" for light, c in result.held_out.items()]
    lines += ["", *_score_section(result), *_repeats_section(result.repeats),
              *_anatomy_section(result.anatomy, main, result.richer), *_tracks_section(result.tracks),
              *_estimators_section(result.estimators, result.optics)]
    lines += ["", f"## The main job's stream (light {MAIN_LIGHT:g}) per range and quality bin", "",
              "Range from the camera's foot point (m); quality 0-1 as the detector rates it; radial bias: the "
              "mean error along the line of sight as a fraction of the range.", "",
              "| range m | quality | observations | mean | median | beyond 99.9 % | radial bias |",
              "|---|---|---|---|---|---|---|"]
    for b in result.main_bins:
        q = "all" if b.quality is None else f"{b.quality[0]:g}-{b.quality[1]:g}"
        lines.append(f"| {b.range[0]:g}-{b.range[1]:g} | {q} | {_calibration_cells(b.calibration)} | "
                     f"{'n/a' if b.radial_bias is None else f'{100 * b.radial_bias:+.3f} %'} |")
    for b in result.main_range_bins:
        lines.append(f"| {b.range[0]:g}-{b.range[1]:g} | all | {_calibration_cells(b.calibration)} | "
                     f"{'n/a' if b.radial_bias is None else f'{100 * b.radial_bias:+.3f} %'} |")
    lines += ["", f"![QQ plot](figures/{figure})", "",
              "## Ground-truth association", "",
              f"Up to frontend-7 the stream gave each detection the nearest true landmark within {OLD_GATE} m on "
              "the floor; now a detection has an id only when it is the image of that circle (its ellipse's "
              "centre inside the circle's image; one detection per circle, the nearest in the image). On each "
              "light's stream (image seed 0):", "",
              "| light | frontend-7 observations | of them right | given another circle's id | "
              "the image of no circle | clutter then, identified now | observations now |",
              "|---|---|---|---|---|---|---|"]
    for light, a in result.associations.items():
        lines.append(f"| {light:g} | {a.observations_before} | {a.correct_before} | {a.relabelled} | "
                     f"{a.now_clutter} | {a.now_identified} | {a.observations_now} |")
    a = result.associations[MAIN_LIGHT]
    lines += ["", f"On the main job's stream: {a.observations_now} observations now against the {FRONTEND_7_CORRECT} "
              f"right ones of frontend-7's own stream ({FRONTEND_7_OBSERVATIONS} observations, counted when the "
              "issue was filed) "
              f"({'at least as many: met' if a.observations_now >= FRONTEND_7_CORRECT else 'FEWER: missed'}); "
              f"frontend-7's association on today's detections would have made {a.observations_before}, "
              f"{a.correct_before} of them right.", ""]
    return "\n".join(lines)


def qq_figure(result: CalibrationResult, path: Path) -> Path:
    """Squared Mahalanobis errors against the chi-square (2 dof) quantiles, log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5.5))
    top = 0.0
    for (label, d2), colour in zip(result.qq.items(), ("tab:blue", "tab:orange")):
        if len(d2) == 0:
            continue
        p = (np.arange(len(d2)) + 0.5) / len(d2)
        theory = stats.chi2(2).ppf(p)
        ends = np.geomspace(1, len(d2), 300).astype(int)  # dense at both ends: the tail matters
        keep = np.unique(np.concatenate([ends - 1, len(d2) - ends]))
        ax.loglog(theory[keep], d2[keep], ".", ms=3, color=colour, label=f"{label} ({len(d2)})")
        top = max(top, float(theory[-1]), float(d2[-1]))
    ax.loglog([1e-3, top], [1e-3, top], "k-", lw=0.8, label="calibrated")
    ax.axhline(CHI2_999, color="0.6", ls=":", lw=0.8)
    ax.set_xlabel("chi-square (2 dof) quantile")
    ax.set_ylabel("squared Mahalanobis error")
    ax.set_title("Observation errors against their stated covariance")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def write_calibration(result: CalibrationResult, out: Path, command: str) -> list[Path]:
    """OUT (the markdown) and figures/<OUT's stem>_qq.png beside it."""
    figure = f"{out.stem}_qq.png"
    png = qq_figure(result, out.parent / "figures" / figure)
    return [write_report(out, markdown(result, command, figure)), png]
