"""Table 2 as files a user keeps: results/table2.{md,csv,json} and the paper's Figures 4-8
(map with paths; X and Y against truth over steps; squared error per axis over steps).
Presentation only: the numbers come from `bench.experiments.table2`."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from bench.core.machine import machine_line
from bench.reports.files import save_figure
from bench.core.runner import Benchmark
from bench.experiments.table2 import Row, Section, Table2

HEADINGS = ("estimator", "runs", "RMSE m (mean ± std)", "paper RMSE m", "max |e_x| m", "max |e_y| m",
            "landmark RMSE m", "NEES (95% bounds)", "seconds", "status")


def _f(value: float | None, fmt: str = ".3f") -> str:
    return "n/a" if value is None else format(value, fmt)


def _cells(row: Row) -> list[str]:
    rmse = "n/a" if row.rmse_mean is None else f"{row.rmse_mean:.3f} ± {row.rmse_std:.3f}"
    nees = "n/a" if row.nees is None else f"{row.nees:.2f} [{row.nees_bounds[0]:.2f}, {row.nees_bounds[1]:.2f}]"
    status = "ok" if row.ok else "failed: " + "; ".join(row.failures)
    return [row.name, str(row.runs), rmse, _f(row.paper_rmse, ".2f"), _f(row.max_error_x), _f(row.max_error_y),
            _f(row.landmark_rmse), nees, _f(row.seconds, ".3g"), status]


def _section_md(section: Section) -> list[str]:
    lines = [f"### {section.title}", "",
             f"Reference: {section.reference}. Stream hashes (one per seed, odometry included): "
             + ", ".join(f"`{h}`" for h in section.stream_hashes), ""]
    if section.note:
        lines += [section.note, ""]
    lines.append("| " + " | ".join(HEADINGS) + " |")
    lines.append("|" + "---|" * len(HEADINGS))
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in _cells(r)) + " |" for r in section.rows]
    return lines + [""]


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
        f"{totals.get('clutter', 0)} clutter detections rejected by the association gate, "
        f"{totals.get('missed', 0)} visible circles missed. Every estimator and every seed saw it; "
        "a seed changes only the odometry noise.", "",
        "The paper's column is what the paper reports: its EKF on the real DLR data, and CKF/SRCKF "
        "numbers copied from another paper (an underwater robot), so those were never measured under "
        "one condition. Ours are.", "",
        runs_text(table.computed_runs, table.cached_runs, table.cache_notes), "",
    ]
    lines += _section_md(table.simulated)
    if table.victoria_park is not None:
        lines += _section_md(table.victoria_park)
    lines += ["RMSE is the paper's eq. 9 over all poses; max |e_x|, |e_y| the largest absolute error per "
              "axis (eq. 10/11; the paper shows 0.168 m and 0.494 m); NEES the average pose NEES "
              "(3 dof) with its 95% chi-square bounds, n/a for smoothers and without ground truth.", ""]
    return "\n".join(lines)


def csv_text(table: Table2) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["section", "estimator", "runs", "rmse_mean", "rmse_std", "paper_rmse", "max_error_x",
                "max_error_y", "landmark_rmse", "nees", "nees_low", "nees_high", "seconds", "failures"])
    for key, section in (("simulated", table.simulated), ("victoria_park", table.victoria_park)):
        if section is None:
            continue
        for r in section.rows:
            low, high = r.nees_bounds or (None, None)
            w.writerow([key, r.name, r.runs, r.rmse_mean, r.rmse_std, r.paper_rmse, r.max_error_x,
                        r.max_error_y, r.landmark_rmse, r.nees, low, high, r.seconds, "; ".join(r.failures)])
    return buf.getvalue()


def json_data(table: Table2, command: str) -> dict:
    return {"command": command, "machine": machine_line(), **asdict(table)}


def _plot_paths(ax, names_paths: dict[str, np.ndarray], truth: np.ndarray) -> None:
    ax.plot(truth[:, 0], truth[:, 1], "k-", lw=1.6, label="truth")
    for name, path in names_paths.items():
        ax.plot(path[:, 0], path[:, 1], lw=0.9, label=name)


def figures(benchmark: Benchmark, truth: np.ndarray, landmarks: np.ndarray | None, walls: np.ndarray | None,
            out: Path) -> list[Path]:
    """The paper's Figures 4-8 from one seed's benchmark (PNG files in out)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = {r.name: r.trajectory for r in benchmark.results if r.ok}
    written = []
    steps = np.arange(len(truth))

    def save(fig, name: str) -> None:
        written.append(save_figure(fig, out / name))

    def step_figure(name: str, title: str, ylabel: str, series: dict[str, np.ndarray], lw: float,
                    truth_series: np.ndarray | None = None) -> None:
        """One of Figures 5-8: a value per step for each estimator (and the truth's, if given)."""
        fig, ax = plt.subplots(figsize=(9, 3.5))
        if truth_series is not None:
            ax.plot(steps, truth_series, "k-", lw=1.6, label="truth")
        for estimator, values in series.items():
            ax.plot(steps, values, lw=lw, label=estimator)
        ax.set_xlabel("step")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(fontsize=8, ncol=3)
        save(fig, name)

    fig, ax = plt.subplots(figsize=(9, 7.5))
    if walls is not None:
        for seg in walls:
            ax.plot(seg[:, 0], seg[:, 1], color="0.6", lw=0.6)
    if landmarks is not None:
        ax.scatter(landmarks[:, 0], landmarks[:, 1], s=4, c="tab:purple", label="landmarks (truth)")
    _plot_paths(ax, paths, truth)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Figure 4: map, true and estimated paths")
    ax.legend(loc="upper right", fontsize=8)
    save(fig, "fig4_map.png")

    for axis, label in enumerate("XY"):
        number = 5 + axis
        step_figure(f"fig{number}_{label.lower()}.png", f"Figure {number}: {label} position against truth",
                    f"{label} (m)", {name: path[:, axis] for name, path in paths.items()}, 0.9, truth[:, axis])
    for axis, label in enumerate("XY"):
        number = 7 + axis
        step_figure(f"fig{number}_sqerr_{label.lower()}.png",
                    f"Figure {number}: squared error in {label} (eq. {number + 3})", f"squared error in {label} (m²)",
                    {name: (path[:, axis] - truth[:, axis]) ** 2 for name, path in paths.items()}, 0.8)
    return written


def write_table2(table: Table2, out: Path, command: str) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "table2.md": markdown(table, command),
        "table2.csv": csv_text(table),
        "table2.json": json.dumps(json_data(table, command), indent=2, default=float) + "\n",
    }
    for name, text in files.items():
        (out / name).write_text(text)
    return [out / n for n in files]
