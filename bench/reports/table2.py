"""Table 2 as files a user keeps: results/table2.{md,csv,json}, the paper's Figures 4-8
(`bench.reports.figures`) and seed 0's runs. Presentation only: the numbers come from
`bench.experiments.table2`."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from bench.core.association import GIVEN
from bench.core.machine import machine_line
from bench.core.metrics import Evaluation
from bench.core.style import mpl_colour
from bench.reports.figures import figures, legend_outside
from bench.reports.files import save_figure
from bench.reports.run import alignment_line, association_lines, rpe_line, write_outputs
from bench.experiments.seed_statistics import Paired
from bench.experiments.table2 import NeesCurve, Row, RpeSummary, Section, Table2, Table2Result

HEADINGS = ("estimator", "outlier policy", "runs", "RMSE m (mean ± std)", "RMSE 95% CI (bootstrap)", "paper RMSE m", "max \\|e_x\\| m", "max \\|e_y\\| m",
            "landmark RMSE m", "NEES (95% bounds)", "steps inside the seeds' NEES bounds", "online NEES (95% bounds)",
            "NIS per dof (95% bounds)", "seconds", "status")
NEES_FIGURE = "table2_nees.png"
RPE_AFTER = "landmark RMSE m"  # the RPE columns, when asked for, come after this heading


def _spread(mean: float | None, std: float | None, fmt: str) -> str:
    return "n/a" if mean is None else f"{mean:{fmt}} ± {std:{fmt}}"


def with_rpe_headings(headings: Sequence[str], rows: Sequence[Row]) -> list[str]:
    """`headings` with the RPE columns of a table's rows after RPE_AFTER (none without RPE
    distances)."""
    distances = [e.distance for e in rows[0].rpe] if rows else []
    at = headings.index(RPE_AFTER) + 1
    return [*headings[:at], *(h for d in distances for h in (f"RPE {d:g} m: trans. m (mean ± std)",
                                                              f"RPE {d:g} m: rot. deg (mean ± std)")), *headings[at:]]


def rpe_cells(rpe: Sequence[RpeSummary]) -> list[str]:
    """Per RPE distance, translation and rotation, mean ± std."""
    return [c for e in rpe for c in (_spread(e.translation_mean, e.translation_std, ".3f"),
                                     _spread(e.rotation_mean, e.rotation_std, ".3f"))]


def with_rpe_cells(cells: list[str], headings: Sequence[str], rpe: Sequence[RpeSummary]) -> list[str]:
    """A row's `cells` (under `headings`) with its RPE cells where `with_rpe_headings` puts them."""
    at = headings.index(RPE_AFTER) + 1
    return cells[:at] + rpe_cells(rpe) + cells[at:]


def _f(value: float | None, fmt: str = ".3f") -> str:
    return "n/a" if value is None else format(value, fmt)


def _bounded(value: float | None, bounds: tuple[float, float] | None, fmt: str = ".2f") -> str:
    """A number with its 95 % bounds, "n/a" without one."""
    return "n/a" if value is None else f"{value:{fmt}} [{bounds[0]:{fmt}}, {bounds[1]:{fmt}}]"


def _cells(row: Row) -> list[str]:
    rmse = "n/a" if row.rmse_mean is None else f"{row.rmse_mean:.3f} ± {row.rmse_std:.3f}"
    status = "ok" if row.ok else "failed: " + "; ".join(row.failures)
    inside = ("n/a" if row.nees_steps_inside is None else
              f"{100 * row.nees_steps_inside:.0f} % [{row.nees_step_bounds[0]:.2f}, {row.nees_step_bounds[1]:.2f}]")
    online = _bounded(row.online_nees, row.online_nees_bounds)
    if row.online_nees is not None and row.online_every not in (None, 1):
        online += f", every {row.online_every} steps"
    ci = "n/a" if row.rmse_ci is None else f"[{row.rmse_ci[0]:.3f}, {row.rmse_ci[1]:.3f}]"
    cells = [row.name, row.robust, str(row.runs), rmse, ci, _f(row.paper_rmse, ".2f"), _f(row.max_error_x),
             _f(row.max_error_y), _f(row.landmark_rmse), _bounded(row.nees, row.nees_bounds), inside, online,
             _bounded(row.nis, row.nis_bounds, ".3f"), _f(row.seconds, ".3g"), status]
    return with_rpe_cells(cells, HEADINGS, row.rpe)


def section_md(section: Section) -> list[str]:
    lines = [f"### {section.title}", "",
             f"Reference: {section.reference}. Stream hashes (one per seed, odometry included): "
             + ", ".join(f"`{h}`" for h in section.stream_hashes), ""]
    if section.note:
        lines += [section.note, ""]
    headings = with_rpe_headings(HEADINGS, section.rows)
    lines.append("| " + " | ".join(headings) + " |")
    lines.append("|" + "---|" * len(headings))
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in _cells(r)) + " |" for r in section.rows]
    lines += association_lines([(r.name, r.association) for r in section.rows if r.association is not None],
                               ", each averaged over the seeds")
    lines.append("")
    if section.against_paper:
        n = section.against_paper[0].seeds
        lines += [f"Each row against the paper's EKF, paired by seed ({n} seeds; Wilcoxon signed-rank, two-sided, "
                  "exact; Holm-corrected over the rows; effect: the matched-pairs rank-biserial correlation, -1 "
                  "when the row beats the EKF on every seed):", ""]
        lines += _paired_md(section.against_paper)
    return lines


def runs_text(computed: int, cached: int, notes: Sequence[str] = ()) -> str:
    """Where the runs came from: computed now, or read from the run cache (and why that is the
    same result); cache entries that could not be read are named."""
    text = f"Runs: {computed + cached}, {computed} computed by this command"
    if cached:
        text += (f", {cached} read from the run cache (made earlier by the same code, "
                 "same versions, on the same streams: identical numbers; their seconds are those "
                 "measured then; `--recompute` runs everything again)")
    text += "."
    for note in notes:
        text += f" Unreadable run-cache entry, re-run: {note}."
    return text


def markdown(table: Table2, command: str) -> str:
    totals = table.stream_totals
    lines = [
        "# Table 2, measured under identical conditions", "",
        f"Command: `{command}`  ",
        f"Machine: {machine_line()}", "",
        f"Observation stream `{table.observation_stream}` (light {table.light:g}, filter "
        f"{'on' if table.use_filter else 'off'}): {totals.get('matched', 0)} observations, "
        f"{totals.get('clutter', 0)} clutter detections (the image of no circle in view, kept from the estimators), "
        f"{totals.get('missed', 0)} visible circles missed. Every estimator and every seed saw it; "
        "a seed changes only the odometry noise.", "",
        "The paper's column is what the paper reports: its EKF on the real DLR data, and CKF/SRCKF "
        "numbers copied from another paper (an underwater robot), so those were never measured under "
        "one condition. Ours are.", "",
        f"Outlier policy: `{table.robust}` (`estimators.robust`), the same weight on each observation's "
        "whitened residual for every estimator that takes a policy; each row says what it ran under.", "",
        *([] if table.association == GIVEN else [
            f"Association: every estimator fed through `{table.association}` instead of the data sets' ids, the "
            "building's clutter detections included (`bench.core.association`).", ""]),
        *evaluation_lines(table.evaluation),
        runs_text(table.computed_runs, table.cached_runs, table.cache_notes), "",
    ]
    lines += section_md(table.simulated)
    for real in table.real.values():
        lines += section_md(real)
    lines += _comparisons_md(table.comparisons)
    lines += [footnote(f"figures/{NEES_FIGURE}"), ""]
    return "\n".join(lines)


def evaluation_lines(evaluation: Evaluation) -> list[str]:
    """What a table's numbers were measured under: its alignment and, if any, its RPE distances
    (each a paragraph)."""
    line = alignment_line(evaluation.alignment)
    lines = [line[0].upper() + line[1:] + ".", ""]
    if evaluation.rpe_distances:
        lines += [rpe_line(evaluation.rpe_distances) + "; each seed's, then their mean ± std over the seeds.", ""]
    return lines


def footnote(figure: str) -> str:
    """What the columns of a Table 2 section mean; `figure` is the NEES-over-time figure's path."""
    return ("RMSE is the paper's eq. 9 over all poses; max |e_x|, |e_y| the largest absolute error per "
            "axis (eq. 10/11; the paper shows 0.168 m and 0.494 m); NEES the average pose NEES "
            "(3 dof) of the estimate the row reports (a filter's poses as it went, a smoother's final marginals) "
            "with its 95% chi-square bounds, n/a without ground truth; steps inside the "
            "seeds' NEES bounds: Bar-Shalom's Monte Carlo test, the share of steps whose NEES averaged over the N "
            "seeds lies inside chi2(3 N) / N's 95% bounds (95 % for a consistent estimator; over time in "
            f"{figure}); online NEES: of pose() asked as the run went (a filter's equals its NEES; "
            "iSAM2's at every hand-over); NIS per dof: the filters' normalised innovation squared over every "
            "re-observation (before the outlier policy's weights), summed over the seeds' updates and divided by "
            "its degrees of freedom, with its 95% chi-square bounds (1 for a consistent filter).")


def _paired_md(tests: Sequence[Paired]) -> list[str]:
    lines = ["| first | second | median RMSE difference m (first - second) | seeds the first won | p | Holm p | effect |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {t.first} | {t.second} | {t.median_difference:+.4f} | {t.first_wins}/{t.seeds} | {t.p_value:.3g} | "
              f"{_f(t.p_holm, '.3g')} | {t.effect:+.2f} |" for t in tests]
    return lines + [""]


def _comparisons_md(comparisons: Sequence[Paired]) -> list[str]:
    if not comparisons:
        return []
    n = comparisons[0].seeds
    lines = [f"The filters paired by seed (the building, {n} seeds; Wilcoxon signed-rank, two-sided, exact, "
             f"Holm-corrected over the pairs: with {n} seeds no p-value falls below {2 / 2**n:.3g}, so an "
             "ordering needs more seeds to be significant):", ""]
    return lines + _paired_md(comparisons)


def rpe_csv(rpe: Sequence[RpeSummary]) -> list:
    return [v for e in rpe for v in (e.translation_mean, e.translation_std, e.rotation_mean, e.rotation_std, e.pairs)]


def csv_text(table: Table2) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    rpe = [f"rpe_{d:g}m_{v}" for d in table.evaluation.rpe_distances
           for v in ("translation_mean", "translation_std", "rotation_deg_mean", "rotation_deg_std", "pairs")]
    w.writerow(["section", "estimator", "robust", "runs", "rmse_mean", "rmse_std", "rmse_ci_low", "rmse_ci_high",
                "paper_rmse", "max_error_x",
                "max_error_y", "landmark_rmse", "nees", "nees_low", "nees_high", "nees_steps_inside", "online_nees",
                "online_every", "nis", "nis_low", "nis_high", "seconds", "failures", "alignment", *rpe])
    for key, section in (("simulated", table.simulated), *table.real.items()):
        for r in section.rows:
            low, high = r.nees_bounds or (None, None)
            nis_low, nis_high = r.nis_bounds or (None, None)
            ci_low, ci_high = r.rmse_ci or (None, None)
            w.writerow([key, r.name, r.robust, r.runs, r.rmse_mean, r.rmse_std, ci_low, ci_high, r.paper_rmse,
                        r.max_error_x,
                        r.max_error_y, r.landmark_rmse, r.nees, low, high, r.nees_steps_inside, r.online_nees,
                        r.online_every, r.nis, nis_low, nis_high, r.seconds, "; ".join(r.failures),
                        table.evaluation.alignment, *rpe_csv(r.rpe)])
    return buf.getvalue()


def json_data(table: Table2, command: str) -> dict:
    return {"command": command, "machine": machine_line(), **asdict(table)}


def write_table(table: Table2, out: Path, command: str) -> list[Path]:
    """OUT/table2.md, table2.csv and table2.json."""
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "table2.md": markdown(table, command),
        "table2.csv": csv_text(table),
        "table2.json": json.dumps(json_data(table, command), indent=2, default=float) + "\n",
    }
    for name, text in files.items():
        (out / name).write_text(text)
    return [out / n for n in files]


def nees_figure(curves: Sequence[NeesCurve], path: Path,
                title: str = "NEES over time on the building (3 dof; filters as they went, smoothers' final marginals)"
                ) -> Path:
    """The NEES over time of each estimator, a panel each (averaged over the seeds, log scale,
    from step 1: the start pose is known), with the 95 % bounds of that average drawn as a band
    and the share of steps inside it: a consistent estimator's line stays in the band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(curves), 1, figsize=(9, 1.5 * len(curves) + 1.0), sharex=True, sharey=True,
                             squeeze=False)
    top = max(30.0, *(float(np.percentile(c.average[1:], 99.5)) for c in curves if c.average.size > 1))
    for ax, curve in zip(axes[:, 0], curves):
        low, high = curve.bounds
        values = curve.average[1:]
        ax.axhspan(low, high, color="0.88", lw=0)
        for level in (low, high):
            ax.axhline(level, color="0.45", ls=":", lw=0.8)
        ax.axhline(3.0, color="0.6", lw=0.6)
        ax.plot(curve.steps[1:], values, color=mpl_colour(curve.name), lw=0.7, label=curve.name)
        ax.set_yscale("log")
        ax.set_ylim(0.1, top)
        ax.text(0.01, 0.92, f"{curve.name}: {100 * curve.inside:.0f} % of steps inside [{low:.2f}, {high:.2f}] "
                f"({curve.seeds} seeds)", transform=ax.transAxes, va="top", fontsize=8)
    axes[-1, 0].set_xlabel("step")
    fig.supylabel("pose NEES, averaged over the seeds")
    axes[0, 0].set_title(title)
    legend_outside(axes[0, 0], handles=[line for ax in axes[:, 0] for line in ax.get_lines()
                                        if not line.get_label().startswith("_")], fontsize=8)
    return save_figure(fig, path)


def write_table2(result: Table2Result, out: Path, command: str) -> list[Path]:
    """Everything Table 2 leaves under OUT: the table (md, csv, json), the paper's Figures 4-8 and
    the NEES over time in OUT/figures and seed 0's runs in OUT/runs/table2-seed0 (trajectories,
    metrics)."""
    written = write_table(result.table, out, command)
    curves = result.nees_curves()
    if curves:
        written.append(nees_figure(curves, out / "figures" / NEES_FIGURE))
    if result.seeds:
        seed0 = result.seeds[0][1]
        b = result.scenario.building
        written += figures(seed0, result.scenario.route.truth, b.landmarks, b.walls, out / "figures")
        written += write_outputs(seed0, out / "runs" / "table2-seed0", command, result.table.evaluation)
    return written
