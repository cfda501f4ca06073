"""results/factor_graphs.md, .json and the figure of RMSE against seconds per run from a
`FactorGraphsResult`. Presentation only: the numbers, the Pareto fronts included, come from
`bench.experiments.factor_graphs`."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from bench.core.machine import machine_line, usable_cpus
from bench.core.style import marker, mpl_colour
from bench.experiments.factor_graphs import (BUILDING, DEFAULT_SEEDS, VICTORIA_STEP_SECONDS, FactorGraphsResult, Panel,
                                             Point)
from bench.reports.files import save_figure, write_report
from bench.reports.table2 import evaluation_lines, runs_text, with_rpe_cells, with_rpe_headings

STEM = "factor_graphs"
FIGURE = f"{STEM}.png"
LINEAR_BELOW = 1e-3  # m: the figure's RMSE axis is logarithmic above, linear below (an RMSE of 0 shows)
HEADINGS = ("configuration", "name", "on the front", "runs", "RMSE m (mean [95% CI])", "online RMSE m",
            "landmark RMSE m", "NEES", "online NEES", "seconds (mean [runs' range])", "status")


def _f(value: float | None, fmt: str = ".3f") -> str:
    return "n/a" if value is None else format(value, fmt)


def _style_key(point: Point) -> str:
    """The estimator whose look (bench.core.style) a point takes: its family, a filter its own."""
    return point.name if point.configuration.family == "filter" else point.configuration.family


def _said(point: Point) -> str:
    """A point in a sentence: its label, RMSE and seconds (or that it failed)."""
    row = point.row
    if row.rmse_mean is None or row.seconds is None:
        return f"{point.configuration.label} (failed)"
    return f"{point.configuration.label} ({row.rmse_mean:.3g} m, {row.seconds:.3g} s)"


def _cells(point: Point, front: Sequence[str]) -> list[str]:
    row = point.row
    rmse = _f(row.rmse_mean, ".4g")
    if row.rmse_ci is not None:
        rmse += f" [{row.rmse_ci[0]:.4g}, {row.rmse_ci[1]:.4g}]"
    seconds = _f(row.seconds, ".3g")
    if point.seconds_range is not None and row.runs > 1:
        seconds += f" [{point.seconds_range[0]:.3g}, {point.seconds_range[1]:.3g}]"
    status = "ok" if row.ok else "failed: " + "; ".join(row.failures)
    cells = [point.configuration.label, f"`{point.name}`", "yes" if point.name in front else "", str(row.runs), rmse,
             _f(point.online_rmse, ".4g"), _f(row.landmark_rmse, ".4g"), _f(row.nees, ".3g"),
             _f(row.online_nees, ".3g"), seconds, status]
    return with_rpe_cells(cells, HEADINGS, row.rpe)


def panel_md(panel: Panel) -> list[str]:
    """One data set's table."""
    headings = with_rpe_headings(HEADINGS, [p.row for p in panel.points])
    lines = [f"## {panel.title}", "",
             f"Reference: {panel.reference}. One step is {panel.step_seconds:.4g} s, so a lag of 1 s is "
             f"{1 / panel.step_seconds:.1f} steps. Stream hashes (one per seed): "
             + ", ".join(f"`{h}`" for h in panel.stream_hashes), "",
             "| " + " | ".join(headings) + " |", "|" + "---|" * len(headings)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in _cells(p, panel.front)) + " |" for p in panel.points]
    return lines + [""]


def _family(panel: Panel, family: str, prior: bool | None = None) -> list[Point]:
    return [p for p in panel.points if p.configuration.family == family
            and (prior is None or p.configuration.label.endswith(", prior") == prior)]


def _span(points: Sequence[Point], field: str, fmt: str) -> str:
    values = [getattr(p.row, field) for p in points if getattr(p.row, field) is not None]
    return "n/a" if not values else f"{min(values):{fmt}}-{max(values):{fmt}}"


def findings(panel: Panel) -> list[str]:
    """What the numbers of one data set show, in sentences made from them."""
    against = "the truth" if panel.dataset == BUILDING else "the batch optimum"
    front = [panel.point(name) for name in panel.front]
    isam2, batch = _family(panel, "isam2"), _family(panel, "batch")
    fresh, prior = _family(panel, "fixed-lag", prior=False), _family(panel, "fixed-lag", prior=True)
    filters = _family(panel, "filter")
    lines = [f"- **{panel.title}** (RMSE against {against}). The Pareto front: "
             + ", ".join(_said(p) for p in front) + "; every other configuration is beaten in both RMSE and seconds "
             f"by one of these. {_front_spread(front)}"]
    lines.append(f"- iSAM2's {len(isam2)} settings: RMSE {_span(isam2, 'rmse_mean', '.4g')} m in "
                 f"{_span(isam2, 'seconds', '.3g')} s; its online answers (every 50 steps, before the settle) "
                 + (_online_span(isam2) if panel.dataset == BUILDING else "are not measured without truth") + ".")
    lines.append("- The batch solvers: " + ", ".join(_said(p) for p in batch) + ".")
    if fresh:
        nees = (f" (NEES {_span(fresh, 'nees', '.4g')}, with the prior {_span(prior, 'nees', '.4g')})"
                if panel.dataset == BUILDING else "")
        lines.append("- The fixed-lag smoother, a landmark seen again after it left the window starting afresh: "
                     + ", ".join(_said(p) for p in fresh) + "; with the prior instead: "
                     + ", ".join(_said(p) for p in prior) + nees + ". " + _best_against(fresh + prior, isam2 if panel.dataset == BUILDING else (), filters))
    lines.append("- The filters: " + ", ".join(_said(p) for p in filters) + ".")
    return lines


def _front_spread(front: Sequence[Point]) -> str:
    """How far apart the front's members are in RMSE and seconds (a front decided by differences
    below the seeds' spread or the machine's noise should say so)."""
    rmse = [p.row.rmse_mean for p in front]
    if len(front) < 2:
        return ""
    low, high = min(rmse), max(rmse)
    return (f"Its members' RMSE span {low:.4g}-{high:.4g} m ({100 * (high / low - 1):.2g} % apart)" if low > 0 else
            f"Its members' RMSE span {low:.4g}-{high:.4g} m") + (
        f" and their seconds {front[0].row.seconds:.3g}-{front[-1].row.seconds:.3g} s.")


def _best(points: Sequence[Point]) -> Point | None:
    """The point of least RMSE (None without one that ran)."""
    ok = [p for p in points if p.row.rmse_mean is not None and p.row.seconds is not None]
    return min(ok, key=lambda p: p.row.rmse_mean) if ok else None


def _times(point: Point, other: Point, whose: str) -> str:
    return (f"{point.row.rmse_mean / other.row.rmse_mean:.3g} times the RMSE of {whose} ({other.configuration.label}) "
            f"in {point.row.seconds / other.row.seconds:.3g} times its seconds")


def _best_against(fixed_lag: Sequence[Point], isam2: Sequence[Point], filters: Sequence[Point]) -> str:
    """The best fixed-lag configuration against iSAM2's best (where given) and the best filter."""
    lag, smoother, kalman = _best(fixed_lag), _best(isam2), _best(filters)
    if lag is None or kalman is None:
        return ""
    against = [_times(lag, smoother, "iSAM2's best")] if smoother is not None and smoother.row.rmse_mean > 0 else []
    return f"Its best, {lag.configuration.label}, has " + " and ".join(against + [_times(lag, kalman, "the best filter")]) + "."


def _online_span(points: Sequence[Point]) -> str:
    known = sorted((p.online_rmse, p.configuration.label) for p in points if p.online_rmse is not None)
    if not known:
        return "have no RMSE"
    (low, best), (high, worst) = known[0], known[-1]
    return f"have an RMSE from {low:.4g} m ({best}) to {high:.4g} m ({worst})"


HOW_TO_READ = (
    "How to read it. Under the outlier policy iSAM2's answer is settled (relinearised at the end until no pose "
    "moves, `estimators.isam2`), so its relinearisation settings move its seconds more than its RMSE; they show in "
    "its online answers, which are not settled. The batch solvers all start from an incremental solution and differ "
    "in how they finish. The fixed-lag smoother keeps the last `lag` seconds: a pose that leaves the window keeps "
    "its last estimate, and a landmark unseen for the lag leaves with it. Started afresh when seen again (the "
    "consistent choice: nothing is counted twice), it closes only the loops shorter than its lag, and the "
    "building's loops and Victoria Park's take minutes, so a lag of 1-30 s buys smoothing over the last seconds "
    "only: it is then a visual odometry with a local map, where the filters keep the whole map and close every "
    "loop. Re-added with a prior from its last estimate, a landmark brings the loop closure back, but its old "
    "sightings are counted twice (once in the prior, once in the window's marginal), which its NEES shows.")


def markdown(result: FactorGraphsResult, command: str) -> str:
    panels = {p.dataset: p for p in result.panels}
    building = panels.get(BUILDING)
    seeds = len(building.seeds) if building is not None else 0
    lines = ["# Factor graphs: RMSE against seconds per run", "", f"Command: `{command}`  ",
             f"Machine: {machine_line([usable_cpus()])}", "",
             "Issue 13, item 5: iSAM2's relinearisation threshold and skip (threshold in {0.01, 0.05, 0.1, 0.5} x "
             "skip in {1, 10}), the batch solver with Gauss-Newton, Levenberg-Marquardt and Dogleg, the fixed-lag "
             "smoother (`fixed-lag[lag=...]`, gtsam_unstable's IncrementalFixedLagSmoother on the same factors) at "
             "lags of 1, 3, 10 and 30 s, each both ways of treating a landmark seen again after it left the window "
             "(`reobserved=new`, `prior`), and the EKF and the CKF as the filter end: each configuration's RMSE "
             "(eq. 9) against its seconds per run (the time inside the estimator, as Table 2 counts it), and the "
             "Pareto front of each data set: the configurations no other beats in both.", "",
             f"The building: {seeds} Monte Carlo seeds of odometry noise on one observation stream, against the "
             f"ground truth. The default is {DEFAULT_SEEDS} seeds, not Table 2's 5, so that the "
             f"{len(building.points) if building else 0} configurations on both data sets stay within 15 minutes on 2 "
             "cores even when another user's work shares them (five seeds would add two thirds to the building's "
             f"share); this run took {result.wall_seconds / 60:.1f} minutes. With {seeds} seeds the intervals are wide: "
             "read the RMSE differences against them. Victoria Park: gtsam's file, no ground "
             "truth, so its RMSE is against the batch optimum of the same problem (Levenberg-Marquardt, Table 2's "
             "reference): the batch rows there are near 0 by construction, and what the others show is how far each "
             "lands from the optimum. Its file keeps no times: one step is taken as "
             f"{VICTORIA_STEP_SECONDS:g} s (an assumption; its 6968 steps are then 23 minutes for 4.0 km), which is "
             "what the lags mean there.", "",
             f"Outlier policy: `{result.robust}`. " + runs_text(result.computed, result.cached, result.cache_notes), "",
             *evaluation_lines(result.evaluation),
             f"![RMSE against seconds per run, the Pareto front drawn](figures/{FIGURE})", "",
             "## What the numbers show", ""]
    for panel in result.panels:
        lines += findings(panel)
    lines += ["", HOW_TO_READ, ""]
    for panel in result.panels:
        lines += panel_md(panel)
    lines += ["Columns: RMSE over all poses with the bootstrap 95 % interval of its mean over the seeds; online RMSE "
              "that of pose() as the run went, as made whatever the alignment, where the runner recorded it against "
              "truth (every step for a filter, "
              "where it equals the RMSE; every 50 steps for iSAM2 and the fixed-lag smoother); NEES that of the "
              "estimate the row reports (a filter's poses as it went, a smoother's final marginals, the fixed-lag "
              "smoother's marginals as each pose left the window; 3 for a consistent estimator); seconds the mean "
              "time inside the estimator per run, its online answers included.", ""]
    return "\n".join(lines)


def json_data(result: FactorGraphsResult, command: str) -> dict:
    return {"command": command, "machine": machine_line([usable_cpus()]), **asdict(result)}


def figure(result: FactorGraphsResult, path: Path) -> Path:
    """RMSE against seconds per run, one panel per data set (both axes logarithmic, the RMSE linear
    below LINEAR_BELOW where an RMSE is that small, so that a zero shows): every configuration in
    its family's look (a fixed-lag one with the prior hollow), labelled with its short label, and
    the Pareto front as the edge of what its members beat, its members ringed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    fig, axes = plt.subplots(1, len(result.panels), figsize=(7.5 * len(result.panels), 6.0), squeeze=False)
    for ax, panel in zip(axes[0], result.panels):
        drawn = [p for p in panel.points if p.row.rmse_mean is not None and p.row.seconds is not None]
        shown: set[str] = set()
        for i, p in enumerate(drawn):
            key = _style_key(p)
            hollow = p.configuration.label.endswith(", prior")
            legend = key + (", prior" if hollow else "")
            ax.plot(p.row.seconds, p.row.rmse_mean, ls="none", marker=marker(key), ms=7, color=mpl_colour(key),
                    mfc="none" if hollow else mpl_colour(key), mew=1.4, label=legend if legend not in shown else None)
            shown.add(legend)
            ax.annotate(p.configuration.short, (p.row.seconds, p.row.rmse_mean), fontsize=6,
                        textcoords="offset points", xytext=(5, 4 if i % 2 else -9))
        front = [panel.point(n) for n in panel.front]
        if front:
            xs = [p.row.seconds for p in front]
            ys = [p.row.rmse_mean for p in front]
            right = max(p.row.seconds for p in drawn) * 1.5
            ax.step(xs + [right], ys + [ys[-1]], where="post", color="black", lw=1.0, label="Pareto front")
            ax.plot(xs, ys, ls="none", marker="o", ms=14, mfc="none", mec="black", mew=1.0,
                    label="on the front")
        failed = [p.configuration.label for p in panel.points if p not in drawn]
        if failed:
            ax.text(0.01, 0.01, "failed: " + ", ".join(failed), transform=ax.transAxes, fontsize=7, va="bottom")
        ax.set_xscale("log")
        if min(p.row.rmse_mean for p in drawn) > LINEAR_BELOW:
            ax.set_yscale("log")
        else:
            ax.set_yscale("symlog", linthresh=LINEAR_BELOW)
            ax.set_ylim(bottom=0.0)
        ax.set_ylim(top=2.0 * max(p.row.rmse_mean for p in drawn))  # room for the labels above the top point
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() == "log":
                axis.set_major_locator(ticker.LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(ticker.FormatStrFormatter("%g"))
            axis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel("seconds per run" + (" (mean over the seeds)" if len(panel.seeds) > 1 else ""))
        ax.set_ylabel("RMSE m, against " + ("the truth" if panel.dataset == BUILDING else "the batch optimum"))
        ax.set_title(panel.title, fontsize=9)
        ax.grid(True, which="both", color="0.9", lw=0.5)
    handles = {}
    for ax in axes[0]:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    fig.legend(handles.values(), handles.keys(), loc="upper left", bbox_to_anchor=(1.0, 0.95), fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def write_factor_graphs(result: FactorGraphsResult, out: Path, command: str) -> list[Path]:
    """OUT/factor_graphs.md, OUT/factor_graphs.json and OUT/figures/factor_graphs.png."""
    written = [write_report(out / f"{STEM}.md", markdown(result, command)),
               write_report(out / f"{STEM}.json", json.dumps(json_data(result, command), indent=2, default=float) + "\n")]
    if any(p.row.rmse_mean is not None for panel in result.panels for p in panel.points):
        written.append(figure(result, out / "figures" / FIGURE))
    return written
