"""The paper's Figures 4-8 from one benchmark: the map with true and estimated paths, X and Y
against truth over steps, and the squared error per axis over steps (eq. 10/11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.core.runner import Benchmark
from bench.core.style import LANDMARKS, WALLS, floats, line_style, mpl_colour
from bench.reports.files import save_figure


def _plot(ax, name: str, x: np.ndarray, y: np.ndarray, lw: float) -> None:
    """One estimator's (or the truth's) line in its shared colour and style (bench.core.style)."""
    ax.plot(x, y, color=mpl_colour(name), ls=line_style(name), lw=lw, label=name)


def _plot_paths(ax, names_paths: dict[str, np.ndarray], truth: np.ndarray) -> None:
    _plot(ax, "truth", truth[:, 0], truth[:, 1], 1.6)
    for name, path in names_paths.items():
        _plot(ax, name, path[:, 0], path[:, 1], 0.9)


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
            _plot(ax, "truth", steps, truth_series, 1.6)
        for estimator, values in series.items():
            _plot(ax, estimator, steps, values, lw)
        ax.set_xlabel("step")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(fontsize=8, ncol=3)
        save(fig, name)

    fig, ax = plt.subplots(figsize=(9, 7.5))
    if walls is not None:
        for seg in walls:
            ax.plot(seg[:, 0], seg[:, 1], color=floats(WALLS), lw=0.6)
    if landmarks is not None:
        ax.scatter(landmarks[:, 0], landmarks[:, 1], s=4, color=floats(LANDMARKS), label="landmarks (truth)")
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
