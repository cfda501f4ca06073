"""The light ablation (or a grid's study) as files a user keeps: results/light_ablation.{md,json,png}
and the tidy table of its runs, light_ablation_runs.{csv,jsonl}. Presentation only: the numbers
come from `bench.experiments.sweep`."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from bench.core.association import GIVEN
from bench.core.jobs import EstimatorSpec, spec_name
from bench.core.machine import machine_line
from bench.experiments.sweep import Cell, Sweep
from bench.experiments.table2 import PAPER_ESTIMATOR
from bench.reports.figures import legend_outside, plot_estimators
from bench.reports.files import save_figure
from bench.reports.run import association_lines
from bench.reports.table2 import evaluation_lines, rpe_cells, runs_text, section_md

TITLE = "Light ablation: RMSE against light intensity, filter on and off"
STEM = "light_ablation"


def markdown(sweep: Sweep, specs: list[EstimatorSpec], command: str, title: str = TITLE, stem: str = STEM) -> str:
    """STEM.md: the cells' tables, then each data set read from a file, pointing at the tidy table."""
    names = [spec_name(s) for s in specs]
    lines = [f"# {title}", "", f"Command: `{command}`  ", f"Machine: {machine_line()}", "",
             runs_text(sweep.computed_runs, sweep.cached_runs, sweep.cache_notes), "",
             *evaluation_lines(sweep.evaluation),
             f"Every run is a row of `{stem}_runs.csv` and `{stem}_runs.jsonl` beside this file (a column per "
             "axis, then its metrics: ready for pandas).", ""]
    if sweep.association != GIVEN:
        lines += [f"Association: every row fed through `{sweep.association}` instead of the ids, the building's "
                  "clutter detections included (`bench.core.association`).", ""]
    if sweep.cells:
        lines += _cells_md(sweep, names)
        scored = association_lines([(f"{r.name} ({c.robust}, light {c.light:g}, filter {'on' if c.use_filter else 'off'})",
                                      r.association) for c in sweep.cells for r in c.rows if r.association is not None],
                                   ", each averaged over the cell's seeds")
        lines += scored + [""] if scored else []
    for dataset, policy, section in sweep.datasets:
        lines += [f"## {dataset}, policy `{policy}`", ""] + section_md(section)
    return "\n".join(lines) + "\n"


def _cells_md(sweep: Sweep, names: list[str]) -> list[str]:
    cells, seeds = sweep.cells, sweep.seeds
    policies = list(dict.fromkeys(c.robust for c in cells))
    lines = [f"Simulated building, {seeds} Monte Carlo seeds per cell (odometry noise), RMSE mean ± std "
             "[bootstrap 95% confidence interval of the mean] against ground truth (m), every estimator under the "
             f"cell's outlier policy ({', '.join(f'`{p}`' for p in policies)}). Each cell names its observation "
             "stream.", ""]
    lines.append("| policy | light | filter | stream | observations | clutter | " + " | ".join(names) + " |")
    lines.append("|" + "---|" * (6 + len(names)))
    for c in cells:
        by = {r.name: r for r in c.rows}
        vals = []
        for n in names:
            r = by.get(n)
            if r is None or r.rmse_mean is None:
                vals.append("failed" if r is not None and r.failures else "n/a")
            else:
                ci = "" if r.rmse_ci is None else f" [{r.rmse_ci[0]:.3f}, {r.rmse_ci[1]:.3f}]"
                vals.append(f"{r.rmse_mean:.3f} ± {r.rmse_std:.3f}{ci}")
        lines.append(f"| {c.robust} | {c.light:g} | {'on' if c.use_filter else 'off'} | `{c.stream}` | "
                     f"{c.totals.get('matched', 0)} | {c.totals.get('clutter', 0)} | " + " | ".join(vals) + " |")
    lines.append("")
    lines += _rpe_md(sweep, names)
    lines += _against_paper(cells, names)
    lines.append("Effect of the filter (RMSE off minus on, m; positive means the filter helped):")
    lines.append("")
    lines.append("| policy | light | " + " | ".join(names) + " |")
    lines.append("|" + "---|" * (2 + len(names)))
    for policy in policies:
        for light in sorted({c.light for c in cells}):
            on, off = ({r.name: r for c in cells if c.robust == policy and c.light == light and c.use_filter == f
                        for r in c.rows} for f in (True, False))
            diffs = []
            for n in names:
                a, b = on.get(n), off.get(n)
                ok = a is not None and b is not None and a.rmse_mean is not None and b.rmse_mean is not None
                diffs.append(f"{b.rmse_mean - a.rmse_mean:+.3f}" if ok else "n/a")
            lines.append(f"| {policy} | {light:g} | " + " | ".join(diffs) + " |")
    return lines + [""]


def _rpe_md(sweep: Sweep, names: Sequence[str]) -> list[str]:
    """Per RPE distance, each cell's translation (m) and rotation (deg) RPE of every estimator,
    mean ± std over the seeds."""
    lines = []
    for k, d in enumerate(sweep.evaluation.rpe_distances):
        lines += [f"RPE over {d:g} m, translation m; rotation deg (mean ± std over the seeds):", "",
                  "| policy | light | filter | " + " | ".join(names) + " |", "|" + "---|" * (3 + len(names))]
        for c in sweep.cells:
            by = {r.name: r for r in c.rows}
            vals = ["; ".join(rpe_cells(by[n].rpe[k:k + 1])) if n in by else "n/a" for n in names]
            lines.append(f"| {c.robust} | {c.light:g} | {'on' if c.use_filter else 'off'} | " + " | ".join(vals) + " |")
        lines.append("")
    return lines


def _against_paper(cells: Sequence[Cell], names: Sequence[str]) -> list[str]:
    """Per cell, each estimator against the paper's EKF paired by seed: the median RMSE
    difference, the Holm-corrected Wilcoxon p and the effect size (`bench.experiments.table2.against`)."""
    if not any(c.against_paper for c in cells):
        return []
    others = [n for n in names if any(t.first == n for c in cells for t in c.against_paper)]
    lines = [f"Against {PAPER_ESTIMATOR}, paired by seed in each cell (median RMSE difference m, Holm-corrected "
             "Wilcoxon p, rank-biserial effect; with n seeds no p falls below 2 / 2^n):", "",
             "| policy | light | filter | " + " | ".join(others) + " |", "|" + "---|" * (3 + len(others))]
    for c in cells:
        by = {t.first: t for t in c.against_paper}
        vals = [f"{by[n].median_difference:+.4f} (p {by[n].p_holm:.2g}, {by[n].effect:+.2f})" if n in by else "n/a"
                for n in others]
        lines.append(f"| {c.robust} | {c.light:g} | {'on' if c.use_filter else 'off'} | " + " | ".join(vals) + " |")
    return lines + [""]


def plot(cells: Sequence[Cell], specs: list[EstimatorSpec], path: Path) -> Path:
    """RMSE against light, filter on and off side by side on one scale, a row per outlier policy:
    each estimator in its shared look (`plot_estimators`), one legend for all beside them."""
    names = [spec_name(s) for s in specs]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = list(dict.fromkeys(c.robust for c in cells))
    fig, grid = plt.subplots(len(policies), 2, figsize=(10, 4.5 * len(policies)), sharey=True, squeeze=False)
    for policy, axes in zip(policies, grid):
        for ax, use_filter in zip(axes, (True, False)):
            series = {}
            for n in names:
                pts = sorted((c.light, r.rmse_mean) for c in cells if c.use_filter == use_filter and c.robust == policy
                             for r in c.rows if r.name == n and r.rmse_mean is not None)
                if pts:
                    series[n] = tuple(zip(*pts))
            plot_estimators(ax, series)
            ax.set_xlabel("light intensity (0 none, 1 strong office\nlighting, 2 glare)")
            ax.set_title(f"light filter {'on' if use_filter else 'off'}, policy {policy}")
        axes[0].set_ylabel("RMSE (m)")
    fig.suptitle("RMSE against light intensity")
    handles = {line.get_label(): line for ax in grid.ravel() for line in ax.get_lines()}  # an estimator once
    legend_outside(grid[0, -1], handles=list(handles.values()), fontsize=8)
    return save_figure(fig, path)


def write_sweep(sweep: Sweep, names: list[str], out: Path, command: str, stem: str = STEM,
                title: str = TITLE) -> list[Path]:
    """OUT/STEM.md, STEM.json, STEM_runs.csv and STEM_runs.jsonl (the tidy table: a row per run)
    and, with building cells, STEM.png."""
    out.mkdir(parents=True, exist_ok=True)
    runs = f"{stem}_runs"
    md = out / f"{stem}.md"
    md.write_text(markdown(sweep, names, command, title, stem))
    js = out / f"{stem}.json"
    js.write_text(json.dumps({"command": command, "machine": machine_line(), **asdict(sweep)},
                             indent=2, default=float) + "\n")
    rows = [r.flat() for r in sweep.records]
    table = out / f"{runs}.csv"
    with table.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [], lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: "" if v is None else v for k, v in row.items()} for row in rows)
    lines = out / f"{runs}.jsonl"
    lines.write_text("".join(json.dumps(row) + "\n" for row in rows))
    written = [md, js, table, lines]
    if sweep.cells:
        written.append(plot(sweep.cells, names, out / f"{stem}.png"))
    return written
